"""Numba kernel: contact forces between spheres and one rigid, moving triangle mesh.

For each particle (in parallel, fixed chunks so sums are bitwise reproducible):

1. its centre is taken into the mesh's body frame, the grid cell gives the candidate
   triangles (dem/kernels/mesh_geom.py); every triangle closer than the radius is a
   candidate, with the region of its closest point (face, edge, corner);
2. de-duplication by the Voronoi rule (``dedupe``): a face region is a contact; an edge or
   corner is one only if every triangle holding it finds its closest point there too, and
   then once. A sphere on the shared edge of two coplanar triangles, or pressed into a
   finely tessellated plane or convex shape, thus feels one contact, not several;
3. the history (tangential spring, rolling torque) is keyed by (particle, triangle) and
   kept in fixed slots per particle, double-buffered; a new contact without history takes
   over the released history of an adjacent triangle (sharing a corner, normals within 30
   degrees) of the previous step, so a sphere sliding across a tessellated plane or round a
   finely tessellated drum keeps its friction spring;
4. the shared contact law (dem/kernels/contact_law.py) gives the force with the wall's
   velocity at the contact point, v_mesh + omega_mesh x (c - origin), in damping and friction.

Per chunk the kernel also sums the force on the mesh and its torque about the mesh origin.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from dem.kernels.contact_law import contact_law
from dem.kernels.mesh_geom import EDGE_AB, FACE, VERTEX_C, closest_point_triangle
from dem.kernels.variants import serial_copy
from dem.materials import P_BETA, P_CED, P_ESTAR, P_GSTAR, P_MU, P_MUR

CHUNK = 256  # particles per parallel task (fixed: the mesh force sum does not depend on threads)
MAX_CANDIDATES = 64  # triangles closer than the radius, before de-duplication
TRANSFER_COS = 0.866  # cos 30 deg: how far apart two faces' normals may be for a history transfer
NHIST = 6  # history per contact: tangential spring (3, m), rolling torque (3, N m)
# overflow codes (bit flags per particle)
OVER_CANDIDATES, OVER_SLOTS = 1, 2


@nb.njit(inline="always", cache=True, nogil=True)
def _tri_has_edge(tri_edges, t, e):
    return tri_edges[t, 0] == e or tri_edges[t, 1] == e or tri_edges[t, 2] == e


@nb.njit(inline="always", cache=True, nogil=True)
def _tri_has_vertex(faces, t, v):
    return faces[t, 0] == v or faces[t, 1] == v or faces[t, 2] == v


@nb.njit(cache=True, nogil=True)
def dedupe(cand_tri, cand_reg, count, faces, tri_edges, edge_verts, keep):
    """Mark in ``keep`` which of ``count`` candidates are contacts (the Voronoi rule).

    A face region is always a contact. An edge (corner) is one only if every other candidate
    triangle holding it also finds its closest point on that very edge (corner): the centre
    then lies in the feature's Voronoi region and the feature is a local nearest point of the
    surface; it is counted once, from the first such triangle. Otherwise a closer face or
    edge of a neighbour is the contact (on a flat or convex patch, a far triangle's rim is
    never a second contact). Every triangle holding a touched edge or corner is itself
    closer than the radius, so it is a candidate: the test needs no mesh walk.
    """
    for k in range(count):
        t, reg = cand_tri[k], cand_reg[k]
        keep[k] = True
        if reg == FACE:
            continue
        if reg >= EDGE_AB:
            e = tri_edges[t, reg - EDGE_AB]
            for m in range(count):
                tm, rm = cand_tri[m], cand_reg[m]
                if m == k or not _tri_has_edge(tri_edges, tm, e):
                    continue
                same = rm >= EDGE_AB and tri_edges[tm, rm - EDGE_AB] == e
                if not same or m < k:  # a closer feature of the neighbour, or already counted
                    keep[k] = False
        else:
            gv = faces[t, reg - 1]
            for m in range(count):
                tm, rm = cand_tri[m], cand_reg[m]
                if m == k or not _tri_has_vertex(faces, tm, gv):
                    continue
                same = 1 <= rm <= VERTEX_C and faces[tm, rm - 1] == gv
                if not same or m < k:
                    keep[k] = False


@nb.njit(inline="always", cache=True, nogil=True)
def _find_cell(xb, yb, zb, grid_lo, h, dims):
    i = int(math.floor((xb - grid_lo[0]) / h))
    j = int(math.floor((yb - grid_lo[1]) / h))
    k = int(math.floor((zb - grid_lo[2]) / h))
    if i < 0 or j < 0 or k < 0 or i >= dims[0] or j >= dims[1] or k >= dims[2]:
        return -1
    return (i * dims[1] + j) * dims[2] + k


@nb.njit(inline="always", cache=True, nogil=True)
def _body_cell(i, x, pose, grid_lo, h, dims, cell_start):
    """Particle i's centre in the body frame, xb = R^T (x - o), and its grid cell (-1: outside or
    a cell without triangles). Inline: this is all most particles of a bed ever cost."""
    dx, dy, dz = x[i, 0] - pose[0], x[i, 1] - pose[1], x[i, 2] - pose[2]
    xb = pose[3] * dx + pose[6] * dy + pose[9] * dz  # R row-major in pose[3:12]
    yb = pose[4] * dx + pose[7] * dy + pose[10] * dz
    zb = pose[5] * dx + pose[8] * dy + pose[11] * dz
    cell = _find_cell(xb, yb, zb, grid_lo, h, dims)
    if cell >= 0 and cell_start[cell] == cell_start[cell + 1]:
        cell = -1
    return xb, yb, zb, cell


@nb.njit(cache=True, nogil=True)
def _gather(r, xb, yb, zb, cell, verts_b, faces, cell_start, cell_tris, cand_tri, cand_reg, cand_q, cand_d):
    """Candidates of a sphere (radius r, body-frame centre xb) in ``cell``: triangle, region,
    body-frame vector from the closest point to the centre (cand_q) and distance;
    returns (count, overflowed)."""
    count = 0
    over = False
    for s in range(cell_start[cell], cell_start[cell + 1]):
        t = cell_tris[s]
        a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
        qx, qy, qz, reg = closest_point_triangle(
            xb, yb, zb, verts_b[a, 0], verts_b[a, 1], verts_b[a, 2], verts_b[b, 0], verts_b[b, 1],
            verts_b[b, 2], verts_b[c, 0], verts_b[c, 1], verts_b[c, 2])
        ddx, ddy, ddz = xb - qx, yb - qy, zb - qz
        d2 = ddx * ddx + ddy * ddy + ddz * ddz
        if d2 < r * r:
            if count == cand_tri.shape[0]:
                over = True
                break
            cand_tri[count] = t
            cand_reg[count] = reg
            cand_q[count, 0] = ddx  # body frame, from the closest point to the centre
            cand_q[count, 1] = ddy
            cand_q[count, 2] = ddz
            cand_d[count] = math.sqrt(d2)
            count += 1
    return count, over


@nb.njit(cache=True, nogil=True)
def _adjacent(faces, normals_b, t, u):
    """Triangles t and u share a corner and are nearly coplanar (normals within ~30 degrees,
    either side): a contact may slide from one onto the other keeping its friction spring,
    but not round the corner of a box from a wall onto the floor."""
    dot = (normals_b[t, 0] * normals_b[u, 0] + normals_b[t, 1] * normals_b[u, 1]
           + normals_b[t, 2] * normals_b[u, 2])
    if abs(dot) < TRANSFER_COS:
        return False
    for a in range(3):
        for b in range(3):
            if faces[t, a] == faces[u, b]:
                return True
    return False


@nb.njit(cache=True, nogil=True)
def _history_slot(i, t, faces, normals_b, prev_n, prev_tri, claimed, exact):
    """Slot of the previous step's history of particle i to continue for triangle t, or -1."""
    for s in range(prev_n[i]):
        if not claimed[s] and prev_tri[i, s] == t:
            return s
    if exact:
        return -1
    for s in range(prev_n[i]):
        if not claimed[s] and _adjacent(faces, normals_b, t, prev_tri[i, s]):
            return s
    return -1


@nb.njit(cache=True, nogil=True)
def _match_histories(i, count, keep, cand_tri, faces, normals_b, prev_n, prev_tri, claimed, slot_of):
    """slot_of[k]: the previous-step history slot each kept candidate continues (-1: a new contact)."""
    for s in range(claimed.shape[0]):
        claimed[s] = False
    # exact continuations first, then transfers from adjacent triangles
    for exact in (True, False):
        for k in range(count):
            if exact:
                slot_of[k] = -1
            if keep[k] and slot_of[k] < 0:
                slot_of[k] = _history_slot(i, cand_tri[k], faces, normals_b, prev_n, prev_tri, claimed, exact)
                if slot_of[k] >= 0:
                    claimed[slot_of[k]] = True


@nb.njit(inline="always", cache=True, nogil=True)
def _one_contact(i, k, x, v, omega, radius, mass, cand_tri, cand_q, cand_d, normals_b, pose, motion,
                 par, dt, rolling, hist):
    """Force and torque on particle i of kept candidate k, the torque on the mesh, new history.

    Returns (fx, fy, fz, tx, ty, tz, mx, my, mz, h0..h5): force (N) and torque (N m) on the
    particle, torque on the mesh about its origin (N m), the history after this step.
    """
    ri = radius[i]
    d = cand_d[k]
    if d > 1e-14 * ri:  # normal from the wall to the particle, body frame
        nbx, nby, nbz = cand_q[k, 0] / d, cand_q[k, 1] / d, cand_q[k, 2] / d
    else:  # centre on the triangle: take the face normal
        t = cand_tri[k]
        nbx, nby, nbz = normals_b[t, 0], normals_b[t, 1], normals_b[t, 2]
    nx = pose[3] * nbx + pose[4] * nby + pose[5] * nbz
    ny = pose[6] * nbx + pose[7] * nby + pose[8] * nbz
    nz = pose[9] * nbx + pose[10] * nby + pose[11] * nbz
    # contact point c = x - r n (as the analytic walls) relative to the origin, and the wall's
    # velocity there: v_mesh + omega_mesh x c
    cx = x[i, 0] - ri * nx - pose[0]
    cy = x[i, 1] - ri * ny - pose[1]
    cz = x[i, 2] - ri * nz - pose[2]
    wvx = motion[0] + motion[4] * cz - motion[5] * cy
    wvy = motion[1] + motion[5] * cx - motion[3] * cz
    wvz = motion[2] + motion[3] * cy - motion[4] * cx
    # particle surface velocity at the contact, v + omega x (-r n), relative to the wall
    wix, wiy, wiz = omega[i, 0], omega[i, 1], omega[i, 2]
    rvx = v[i, 0] - ri * (wiy * nz - wiz * ny) - wvx
    rvy = v[i, 1] - ri * (wiz * nx - wix * nz) - wvy
    rvz = v[i, 2] - ri * (wix * ny - wiy * nx) - wvz
    delta = ri - d
    area = math.pi * (2.0 * ri * delta - delta * delta)
    fn, ftx, fty, ftz, mrx, mry, mrz, h0, h1, h2, h3, h4, h5 = contact_law(
        nx, ny, nz, delta, rvx, rvy, rvz, wix - motion[3], wiy - motion[4], wiz - motion[5],
        ri, mass[i], par[P_ESTAR], par[P_GSTAR], par[P_BETA], par[P_MU], par[P_MUR], par[P_CED],
        area, hist[0], hist[1], hist[2], hist[3], hist[4], hist[5], dt, rolling)
    fx, fy, fz = fn * nx + ftx, fn * ny + fty, fn * nz + ftz
    # on the particle: lever-arm torque -r n x F_t plus the rolling torque
    tx = -ri * (ny * ftz - nz * fty) + mrx
    ty = -ri * (nz * ftx - nx * ftz) + mry
    tz = -ri * (nx * fty - ny * ftx) + mrz
    # on the mesh: -F at c and -M_r
    mx = -(cy * fz - cz * fy + mrx)
    my = -(cz * fx - cx * fz + mry)
    mz = -(cx * fy - cy * fx + mrz)
    return fx, fy, fz, tx, ty, tz, mx, my, mz, h0, h1, h2, h3, h4, h5


@nb.njit(parallel=True, cache=True, nogil=True)
def mesh_forces(n, x, v, omega, radius, mass, mtype, force, torque,
                verts_b, faces, tri_edges, edge_verts, normals_b,
                grid_lo, h, dims, cell_start, cell_tris,
                pose, motion, wall_type, table, dt, rolling,
                prev_n, prev_tri, prev_hist, new_n, new_tri, new_hist, chunk_sums, overflow):
    """Add the mesh contact forces of particles 0..n-1 into force/torque; see the module docstring.

    pose: origin (3) then R (9, row-major, body to world); motion: v (3), omega (3) of the mesh.
    chunk_sums (n_chunks, 7): per chunk, force (N) and torque about the origin (N m) on the mesh,
    and the number of particles with an overflow (flags in ``overflow``).
    """
    n_chunks = (n + CHUNK - 1) // CHUNK
    kslots = prev_tri.shape[1]
    zero = np.zeros(NHIST)
    for ch in nb.prange(n_chunks):
        cand_tri = np.empty(MAX_CANDIDATES, dtype=np.int32)
        cand_reg = np.empty(MAX_CANDIDATES, dtype=np.int32)
        cand_q = np.empty((MAX_CANDIDATES, 3))
        cand_d = np.empty(MAX_CANDIDATES)
        keep = np.empty(MAX_CANDIDATES, dtype=np.bool_)
        slot_of = np.empty(MAX_CANDIDATES, dtype=np.int32)
        claimed = np.empty(kslots, dtype=np.bool_)
        sums = np.zeros(7)
        for i in range(ch * CHUNK, min(n, (ch + 1) * CHUNK)):
            new_n[i] = 0
            overflow[i] = 0
            xb, yb, zb, cell = _body_cell(i, x, pose, grid_lo, h, dims, cell_start)
            if cell < 0:
                continue
            count, over = _gather(radius[i], xb, yb, zb, cell, verts_b, faces, cell_start, cell_tris,
                                  cand_tri, cand_reg, cand_q, cand_d)
            if over:
                overflow[i] |= OVER_CANDIDATES
            if count == 0:
                continue
            dedupe(cand_tri, cand_reg, count, faces, tri_edges, edge_verts, keep)
            _match_histories(i, count, keep, cand_tri, faces, normals_b, prev_n, prev_tri, claimed, slot_of)
            par = table[mtype[i], wall_type]
            for k in range(count):
                if not keep[k]:
                    continue
                hist = prev_hist[i, slot_of[k]] if slot_of[k] >= 0 else zero
                out = _one_contact(i, k, x, v, omega, radius, mass, cand_tri, cand_q, cand_d, normals_b,
                                   pose, motion, par, dt, rolling, hist)
                m = new_n[i]
                if m < kslots:
                    new_tri[i, m] = cand_tri[k]
                    for e in range(NHIST):
                        new_hist[i, m, e] = out[9 + e]
                    new_n[i] = m + 1
                else:
                    overflow[i] |= OVER_SLOTS
                for e in range(3):
                    force[i, e] += out[e]
                    torque[i, e] += out[3 + e]
                    sums[e] -= out[e]  # reaction on the mesh
                    sums[3 + e] += out[6 + e]
            if overflow[i]:
                sums[6] += 1.0
        for e in range(7):
            chunk_sums[ch, e] = sums[e]


@nb.njit(cache=True, nogil=True)
def kept_contacts(n, x, radius, verts_b, faces, tri_edges, edge_verts, pose, grid_lo, h, dims,
                  cell_start, cell_tris, out):
    """The contacts that survive de-duplication: rows (particle, triangle, region) into ``out``.

    Returns the number of rows (for tests and inspection; the force kernel does the same inline).
    """
    cand_tri = np.empty(MAX_CANDIDATES, dtype=np.int32)
    cand_reg = np.empty(MAX_CANDIDATES, dtype=np.int32)
    cand_q = np.empty((MAX_CANDIDATES, 3))
    cand_d = np.empty(MAX_CANDIDATES)
    keep = np.empty(MAX_CANDIDATES, dtype=np.bool_)
    rows = 0
    for i in range(n):
        xb, yb, zb, cell = _body_cell(i, x, pose, grid_lo, h, dims, cell_start)
        if cell < 0:
            continue
        count, _ = _gather(radius[i], xb, yb, zb, cell, verts_b, faces, cell_start, cell_tris,
                           cand_tri, cand_reg, cand_q, cand_d)
        dedupe(cand_tri, cand_reg, count, faces, tri_edges, edge_verts, keep)
        for k in range(count):
            if keep[k] and rows < out.shape[0]:
                out[rows, 0] = i
                out[rows, 1] = cand_tri[k]
                out[rows, 2] = cand_reg[k]
                rows += 1
    return rows


# Below ~1000 particles waking the worker threads costs more than the work (dem.simulation).
mesh_forces_serial = serial_copy(mesh_forces)
