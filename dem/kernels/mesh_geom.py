"""Numba kernels for triangle-mesh geometry: closest point on a triangle, triangle binning.

The closest-point test is Ericson's Voronoi-region test (Real-Time Collision Detection,
5.1.5), which also says which feature of the triangle is closest: its face, one of its
three edges or one of its three corners. That region decides how contacts with shared
edges and corners are de-duplicated (dem/kernels/mesh_contact.py).

Triangles are binned once, in the mesh's own body frame, on a uniform grid: a triangle is
listed in every cell whose centre lies within ``margin + half the cell diagonal`` of it, so a
sphere of radius <= margin centred in a cell can only touch triangles listed in that cell.
A rigid motion of the mesh then needs no re-binning: particle centres are taken into the
body frame instead.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

# Region codes returned by closest_point_triangle.
FACE = 0
VERTEX_A, VERTEX_B, VERTEX_C = 1, 2, 3
EDGE_AB, EDGE_BC, EDGE_CA = 4, 5, 6


@nb.njit(inline="always", cache=True, nogil=True)
def closest_point_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Closest point (qx, qy, qz) of triangle ABC to P, and its region code (FACE, VERTEX_*, EDGE_*)."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az, VERTEX_A
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz, VERTEX_B
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return ax + v * abx, ay + v * aby, az + v * abz, EDGE_AB
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz, VERTEX_C
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return ax + w * acx, ay + w * acy, az + w * acz, EDGE_CA
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + w * (cx - bx), by + w * (cy - by), bz + w * (cz - bz), EDGE_BC
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return (ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, FACE)


@nb.njit(cache=True, nogil=True)
def closest_points(points, verts, faces, out_q, out_region):
    """Closest point of every triangle to every point: out_q (P, F, 3), out_region (P, F) (for tests)."""
    for p in range(points.shape[0]):
        for t in range(faces.shape[0]):
            a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
            qx, qy, qz, reg = closest_point_triangle(
                points[p, 0], points[p, 1], points[p, 2],
                verts[a, 0], verts[a, 1], verts[a, 2], verts[b, 0], verts[b, 1], verts[b, 2],
                verts[c, 0], verts[c, 1], verts[c, 2])
            out_q[p, t, 0] = qx
            out_q[p, t, 1] = qy
            out_q[p, t, 2] = qz
            out_region[p, t] = reg


@nb.njit(inline="always", cache=True, nogil=True)
def _cell_range(lo, hi, grid_lo, h, n):
    i0 = int(math.floor((lo - grid_lo) / h))
    i1 = int(math.floor((hi - grid_lo) / h))
    return max(i0, 0), min(i1, n - 1)


@nb.njit(cache=True, nogil=True)
def _bin_pass(verts, faces, grid_lo, h, dims, reach, cell_start, cell_tris, fill):
    """Count (fill=False) or list (fill=True) the triangles of each cell; returns the total."""
    ny, nz = dims[1], dims[2]
    total = 0
    for t in range(faces.shape[0]):
        a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
        rng = np.empty((3, 2), dtype=np.int64)
        for k in range(3):
            mn = min(verts[a, k], verts[b, k], verts[c, k]) - reach
            mx = max(verts[a, k], verts[b, k], verts[c, k]) + reach
            lo_i, hi_i = _cell_range(mn, mx, grid_lo[k], h, dims[k])
            rng[k, 0] = lo_i
            rng[k, 1] = hi_i
        for i in range(rng[0, 0], rng[0, 1] + 1):
            cx = grid_lo[0] + (i + 0.5) * h
            for j in range(rng[1, 0], rng[1, 1] + 1):
                cy = grid_lo[1] + (j + 0.5) * h
                for k in range(rng[2, 0], rng[2, 1] + 1):
                    cz = grid_lo[2] + (k + 0.5) * h
                    qx, qy, qz, _ = closest_point_triangle(
                        cx, cy, cz, verts[a, 0], verts[a, 1], verts[a, 2], verts[b, 0],
                        verts[b, 1], verts[b, 2], verts[c, 0], verts[c, 1], verts[c, 2])
                    d2 = (qx - cx) ** 2 + (qy - cy) ** 2 + (qz - cz) ** 2
                    if d2 <= reach * reach:
                        cell = (i * ny + j) * nz + k
                        if fill:
                            cell_tris[cell_start[cell + 1]] = t
                            cell_start[cell + 1] += 1
                        else:
                            cell_start[cell + 1] += 1
                        total += 1
    return total


def bin_triangles(verts: np.ndarray, faces: np.ndarray, grid_lo: np.ndarray, h: float,
                  dims: np.ndarray, margin: float) -> tuple[np.ndarray, np.ndarray]:
    """CSR lists of the triangles near each cell: (cell_start (C+1,) int64, cell_tris int32).

    Cell (i, j, k) is number (i * ny + j) * nz + k; its triangles are
    cell_tris[cell_start[c]:cell_start[c + 1]].
    """
    n_cells = int(np.prod(dims))
    reach = margin + 0.5 * math.sqrt(3.0) * h
    counts = np.zeros(n_cells + 1, dtype=np.int64)
    dummy = np.zeros(1, dtype=np.int32)
    total = _bin_pass(verts, faces, grid_lo, h, dims, reach, counts, dummy, False)
    cell_start = np.cumsum(counts)
    cell_tris = np.empty(total, dtype=np.int32)
    # The fill pass advances a cursor per cell; start the cursors at each cell's offset.
    cursor = np.empty(n_cells + 1, dtype=np.int64)
    cursor[1:] = cell_start[:-1]
    cursor[0] = 0
    _bin_pass(verts, faces, grid_lo, h, dims, reach, cursor, cell_tris, True)
    return cell_start, cell_tris
