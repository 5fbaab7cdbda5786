"""The PSM twin's effector kernels: the convex effector mesh placed, its look-up tables, and its
contact with the film spheres as free-wheeling wheels. The stepper is dem/kernels/psm_stepper.py.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from dem.kernels.contact_law import contact_law_pre
from dem.kernels.rigid import _closest_on_triangle, q_rot
from dem.materials import P_BETA, P_ESTAR, P_GSTAR, P_MU, P_SQRT_2E, P_SQRT_8G

SKIN_M = 0.02  # candidate-list skin: rebuilt before anything can have moved 20 mm closer


@nb.njit(cache=True, nogil=True)
def place_meshes(body_tri, body_normal, mpos, mangle_x, tri, fnormal):
    """Space-frame triangles of each effector: rotate the body-frame mesh by its tilt angle
    about the X axis (rad), then translate it to its position."""
    for m in range(tri.shape[0]):
        h = 0.5 * mangle_x[m]
        c, s = math.cos(h), math.sin(h)
        for t in range(tri.shape[1]):
            for k in range(3):
                rx, ry, rz = q_rot(c, s, 0.0, 0.0, body_tri[t, k, 0], body_tri[t, k, 1], body_tri[t, k, 2])
                tri[m, t, k, 0] = rx + mpos[m, 0]
                tri[m, t, k, 1] = ry + mpos[m, 1]
                tri[m, t, k, 2] = rz + mpos[m, 2]
            fnormal[m, t, 0], fnormal[m, t, 1], fnormal[m, t, 2] = q_rot(
                c, s, 0.0, 0.0, body_normal[t, 0], body_normal[t, 1], body_normal[t, 2])


def mesh_planes(tri: np.ndarray, normals: np.ndarray, rs_max_m: float, cell_m: float = 0.025,
                tol_m: float = 1e-6) -> tuple:
    """Look-up tables of a convex triangle mesh for ``convex_mesh_contact`` with spheres of radius
    at most ``rs_max_m``: its face planes (coplanar triangles, such as the two halves of a quad of a
    latitude-longitude ellipsoid, share one; ``tol_m`` allows for an STL file's float32 vertices)
    and a grid of cells of ``cell_m`` listing the triangles a sphere centred in the cell can touch.

    Returns (normal (P, 3), offset (P,) = n . vertex, start (P + 1,), tris (T,) int32: the
    triangles of plane p are ``tris[start[p]:start[p + 1]]``; grid_lo (3,), grid_dims (3,),
    cell_start (C + 1,), cell_tris int32: the triangles of cell c; cell_m; each triangle's vertex
    mean (T, 3) and the radius (T,) about it that holds the triangle)."""
    offset = np.einsum("ij,ij->i", tri[:, 0], normals)
    group = np.full(len(tri), -1)
    planes: list[int] = []
    for t in range(len(tri)):
        for p, t0 in enumerate(planes):
            if np.abs(normals[t] - normals[t0]).max() < tol_m and abs(offset[t] - offset[t0]) < tol_m:
                group[t] = p
                break
        else:
            group[t] = len(planes)
            planes.append(t)
    order = np.argsort(group, kind="stable").astype(np.int32)
    start = np.searchsorted(group[order], np.arange(len(planes) + 1)).astype(np.int64)
    first = np.array(planes)
    # the grid: a triangle is listed in a cell when its bounding sphere comes within rs_max of the
    # cell (a superset of the triangles a sphere centred in the cell can touch)
    centre = tri.mean(axis=1)
    reach = np.linalg.norm(tri - centre[:, None, :], axis=2).max(axis=1)
    lo = tri.reshape(-1, 3).min(0) - rs_max_m
    dims = np.ceil((tri.reshape(-1, 3).max(0) + rs_max_m - lo) / cell_m).astype(np.int64)
    idx = np.stack(np.meshgrid(*(np.arange(k) for k in dims), indexing="ij"), -1).reshape(-1, 3)
    cc = lo + (idx + 0.5) * cell_m
    gap = np.linalg.norm(cc[:, None, :] - centre[None, :, :], axis=2) - reach[None, :]
    near = gap < rs_max_m + 0.5 * np.sqrt(3.0) * cell_m
    cell_start = np.concatenate([[0], np.cumsum(near.sum(1))]).astype(np.int64)
    cell_tris = np.nonzero(near)[1].astype(np.int32)
    return (np.ascontiguousarray(normals[first]), np.ascontiguousarray(offset[first]), start, order,
            lo.astype(np.float64), dims, cell_start, cell_tris, float(cell_m), np.ascontiguousarray(centre),
            reach)


@nb.njit(inline="always", cache=True, nogil=True)
def _projects_inside(qx, qy, qz, nx, ny, nz, tri, t):
    """Whether the point q on triangle t's plane lies inside the triangle (edges included)."""
    sgn = 0.0
    for e in range(3):
        ax, ay, az = tri[t, e, 0], tri[t, e, 1], tri[t, e, 2]
        f = (e + 1) % 3
        ex, ey, ez = tri[t, f, 0] - ax, tri[t, f, 1] - ay, tri[t, f, 2] - az
        wx, wy, wz = qx - ax, qy - ay, qz - az
        side = (ey * wz - ez * wy) * nx + (ez * wx - ex * wz) * ny + (ex * wy - ey * wx) * nz
        if sgn == 0.0:
            sgn = side
        elif side * sgn < 0.0:
            return False
    return True


@nb.njit(cache=True, nogil=True)
def convex_mesh_contact(px, py, pz, rs, tri, fnormal, planes):
    """``rigid.sphere_convex_mesh`` for a touching sphere, faster: when the sphere's centre projects
    inside the face (one plane: one or more coplanar triangles) whose plane is farthest from it,
    that projection is the closest point of the convex mesh (no point of it is farther out than
    that plane), so the search over all triangles is skipped. Otherwise (edges, vertices) the
    search runs over the triangles within reach only. ``planes`` from ``mesh_planes``. Returns
    (delta, nx, ny, nz); delta <= 0 when apart (then not the distance)."""
    best, kb, _ = farthest_plane(px, py, pz, planes)
    return contact_from_plane(px, py, pz, rs, best, kb, tri, fnormal, planes)


@nb.njit(inline="always", cache=True, nogil=True)
def farthest_plane(px, py, pz, planes):
    """(signed distance, index) of the face plane farthest from p, and the lead of that distance
    over the next plane's (m): p may move by less than half the lead before another plane is
    the farthest."""
    pnormal, poff = planes[0], planes[1]
    best = second = -math.inf
    kb = 0
    for q in range(pnormal.shape[0]):
        dpl = px * pnormal[q, 0] + py * pnormal[q, 1] + pz * pnormal[q, 2] - poff[q]
        if dpl > best:
            second = best
            best = dpl
            kb = q
        elif dpl > second:
            second = dpl
    return best, kb, best - second


@nb.njit(inline="always", cache=True, nogil=True)
def contact_from_plane(px, py, pz, rs, best, kb, tri, fnormal, planes):
    """The contact of a sphere (centre p, radius rs) with the convex mesh, given the farthest face
    plane kb at signed distance ``best``. Returns (delta, nx, ny, nz); delta <= 0: apart."""
    pnormal, pstart, ptris = planes[0], planes[2], planes[3]
    nx, ny, nz = pnormal[kb, 0], pnormal[kb, 1], pnormal[kb, 2]
    if best >= rs:
        return rs - best, 0.0, 0.0, 1.0
    if best <= 0.0:
        return rs - best, nx, ny, nz
    qx, qy, qz = px - best * nx, py - best * ny, pz - best * nz
    for k in range(pstart[kb], pstart[kb + 1]):
        if _projects_inside(qx, qy, qz, nx, ny, nz, tri, ptris[k]):
            return rs - best, nx, ny, nz
    # an edge or a vertex: the nearest point over the triangles listed in the centre's grid cell
    # (those a sphere there can touch; none: apart)
    glo, gdims, gstart, gtris, cell_m = planes[4], planes[5], planes[6], planes[7], planes[8]
    i0 = int(math.floor((px - glo[0]) / cell_m))
    i1 = int(math.floor((py - glo[1]) / cell_m))
    i2 = int(math.floor((pz - glo[2]) / cell_m))
    if i0 < 0 or i1 < 0 or i2 < 0 or i0 >= gdims[0] or i1 >= gdims[1] or i2 >= gdims[2]:
        return -1.0, 0.0, 0.0, 1.0
    cell = (i0 * gdims[1] + i1) * gdims[2] + i2
    dmin = math.inf
    cx = cy = cz = 0.0
    tcentre, treach = planes[9], planes[10]
    for k in range(gstart[cell], gstart[cell + 1]):
        t = gtris[k]
        ox, oy, oz = px - tcentre[t, 0], py - tcentre[t, 1], pz - tcentre[t, 2]
        lim = rs + treach[t]
        if ox * ox + oy * oy + oz * oz >= lim * lim:
            continue  # farther than rs: cannot hold the contact
        if (px - tri[t, 0, 0]) * fnormal[t, 0] + (py - tri[t, 0, 1]) * fnormal[t, 1] \
                + (pz - tri[t, 0, 2]) * fnormal[t, 2] <= 0.0:
            continue  # the closest point of a convex body lies on a face that sees the centre
        qx, qy, qz = _closest_on_triangle(px, py, pz, tri[t, 0, 0], tri[t, 0, 1], tri[t, 0, 2],
                                          tri[t, 1, 0], tri[t, 1, 1], tri[t, 1, 2],
                                          tri[t, 2, 0], tri[t, 2, 1], tri[t, 2, 2])
        d2 = (px - qx) ** 2 + (py - qy) ** 2 + (pz - qz) ** 2
        if d2 < dmin:
            dmin = d2
            cx, cy, cz = qx, qy, qz
    if dmin >= rs * rs:
        return -1.0, 0.0, 0.0, 1.0
    d = math.sqrt(dmin)
    return rs - d, (px - cx) / d, (py - cy) / d, (pz - cz) / d


@nb.njit(cache=True, nogil=True)
def mesh_half_extents(body_tri):
    """Half-extents (3,) of the body-frame mesh's bounding box about its reference point (m)."""
    h = np.zeros(3)
    for t in range(body_tri.shape[0]):
        for v in range(3):
            for k in range(3):
                h[k] = max(h[k], abs(body_tri[t, v, k]))
    return h


@nb.njit(inline="always", cache=True, nogil=True)
def _without_rolling(nx, ny, nz, svx, svy, svz, sx, sy, sz):
    """Sliding velocity and tangential spring without their components along the rolling
    direction (X projected onto the tangent plane of normal n): the wheels roll along X."""
    ex, ey, ez = 1.0 - nx * nx, -nx * ny, -nx * nz
    en = math.sqrt(ex * ex + ey * ey + ez * ez)
    if en > 1e-9:
        ex, ey, ez = ex / en, ey / en, ez / en
        p = svx * ex + svy * ey + svz * ez
        svx, svy, svz = svx - p * ex, svy - p * ey, svz - p * ez
        p = sx * ex + sy * ey + sz * ez
        sx, sy, sz = sx - p * ex, sy - p * ey, sz - p * ez
    return svx, svy, svz, sx, sy, sz


@nb.njit(cache=True, nogil=True)
def _wheel_overlap(dx, ly, lz, rs, m, a, hx, hy, hz, planes, face, seen, body_tri, body_normal):
    """Overlap and body-frame normal of sphere ``a`` (centre ``dx, ly, lz`` in wheel ``m``'s
    frame) with the convex wheel; overlap 0 when apart. Updates the farthest-plane caches."""
    pnormal, poff = planes[0], planes[1]
    t0 = face[m, a]
    if abs(dx) >= hx + rs or abs(ly) >= hy + rs or abs(lz) >= hz + rs:
        return 0.0, 0.0, 0.0, 1.0
    if (dx * pnormal[t0, 0] + ly * pnormal[t0, 1] + lz * pnormal[t0, 2] - poff[t0]) >= rs:
        return 0.0, 0.0, 0.0, 1.0
    ox, oy, oz = dx - seen[m, a, 0], ly - seen[m, a, 1], lz - seen[m, a, 2]
    lead = 0.5 * seen[m, a, 3] - 1e-12
    if lead > 0.0 and ox * ox + oy * oy + oz * oz < lead * lead:
        best = dx * pnormal[t0, 0] + ly * pnormal[t0, 1] + lz * pnormal[t0, 2] - poff[t0]
    else:
        best, t0, lead = farthest_plane(dx, ly, lz, planes)
        face[m, a] = t0
        seen[m, a, 0], seen[m, a, 1], seen[m, a, 2], seen[m, a, 3] = dx, ly, lz, lead
    return contact_from_plane(dx, ly, lz, rs, best, t0, body_tri, body_normal, planes)


@nb.njit(cache=True, nogil=True)
def wheel_sphere_forces(x, v, omega, radius, mass, mtype, body, mcentre, mangle, mvel, momega, mmtype,
                        table, hist, cand, ncand, dt, force, torque, mforce):
    """The end-effectors (kinematic convex meshes) against their candidate film spheres, as
    free-wheeling, auto-aligning wheels (4.1): along the travel direction X the wheels roll, so
    the film feels no tangential force that way; across it they grip with the pair's COF.

    Done by removing, at each contact, the component of the sliding velocity (and of the
    tangential spring) along X projected onto the tangent plane before the Hertz-Mindlin law.
    The geometry is done in the body frame (the mesh only translates and tilts about X):
    ``body`` = (body_tri (T, 3, 3), body_normal (T, 3), planes (``mesh_planes``), half-extents
    (3,), face (M, N) int32 and seen (M, N, 4): per sphere the farthest plane of the last full
    search, the body-frame centre then and that plane's lead over the next). A sphere that the
    cached plane still separates from the convex mesh is apart (one plane test instead of all:
    most candidates never touch); one that moved less than half the lead since has the same
    farthest plane. The caches change no result, only how soon it is found. No rolling friction
    (CORF 0).
    """
    body_tri, body_normal, planes, half, face, seen = body
    hx, hy, hz = half[0], half[1], half[2]
    ncontact = 0
    for m in range(mcentre.shape[0]):
        X, Y, Z = mcentre[m, 0], mcentre[m, 1], mcentre[m, 2]
        wx, wy, wz = momega[m, 0], momega[m, 1], momega[m, 2]
        c, sn = math.cos(mangle[m]), math.sin(mangle[m])
        for ci in range(ncand[m]):
            a = cand[m, ci]
            rs = radius[a]
            dx, dy, dz = x[a, 0] - X, x[a, 1] - Y, x[a, 2] - Z
            ly, lz = c * dy + sn * dz, -sn * dy + c * dz  # body frame: undo the tilt about X
            delta, bnx, bny, bnz = _wheel_overlap(dx, ly, lz, rs, m, a, hx, hy, hz, planes, face, seen,
                                                  body_tri, body_normal)
            apart = delta <= 0.0
            if apart:
                for k in range(6):
                    hist[m, a, k] = 0.0
                continue
            nx, ny, nz = bnx, c * bny - sn * bnz, sn * bny + c * bnz  # back to the space frame
            ncontact += 1
            tab = table[mtype[a], mmtype[m]]
            lever = rs - 0.5 * delta
            rx, ry, rz = dx - lever * nx, dy - lever * ny, dz - lever * nz  # contact point - centre
            ux = mvel[m, 0] + wy * rz - wz * ry
            uy = mvel[m, 1] + wz * rx - wx * rz
            uz = mvel[m, 2] + wx * ry - wy * rx
            svx = v[a, 0] - lever * (omega[a, 1] * nz - omega[a, 2] * ny) - ux
            svy = v[a, 1] - lever * (omega[a, 2] * nx - omega[a, 0] * nz) - uy
            svz = v[a, 2] - lever * (omega[a, 0] * ny - omega[a, 1] * nx) - uz
            svx, svy, svz, sx, sy, sz = _without_rolling(nx, ny, nz, svx, svy, svz, hist[m, a, 0],
                                                         hist[m, a, 1], hist[m, a, 2])
            res = contact_law_pre(nx, ny, nz, delta, svx, svy, svz, omega[a, 0] - wx, omega[a, 1] - wy,
                                  omega[a, 2] - wz, rs, mass[a], tab[P_ESTAR], tab[P_GSTAR], tab[P_SQRT_2E],
                                  tab[P_SQRT_8G], tab[P_BETA], tab[P_MU], 0.0, 0.0, 0.0, sx, sy, sz,
                                  0.0, 0.0, 0.0, dt, 0)
            fn, ftx, fty, ftz = res[0], res[1], res[2], res[3]
            hist[m, a, 0], hist[m, a, 1], hist[m, a, 2] = res[7], res[8], res[9]
            fx, fy, fz = fn * nx + ftx, fn * ny + fty, fn * nz + ftz
            force[a, 0] += fx
            force[a, 1] += fy
            force[a, 2] += fz
            torque[a, 0] += -lever * (ny * ftz - nz * fty)
            torque[a, 1] += -lever * (nz * ftx - nx * ftz)
            torque[a, 2] += -lever * (nx * fty - ny * ftx)
            mforce[m, 0] -= fx
            mforce[m, 1] -= fy
            mforce[m, 2] -= fz
    return ncontact
