"""Contact forces between spheres and rigid shapes: rounded-box bodies (parcels, dynamic) and
convex triangle meshes (the end-effector, kinematic). Hertz-Mindlin with tangential history
and EPSD2 rolling friction through the engine's shared scalar contact law.

History layout: hist[body, particle, 0:3] tangential spring (m), [3:6] rolling torque (N m);
a slot is zeroed as soon as the pair stops touching. Pair properties come from the
materials' (T, T, NPAIR) table.
"""

from __future__ import annotations

import math

import numba as nb

from dem.kernels.contact_law import contact_law
from dem.kernels.rigid import sphere_convex_mesh, sphere_rounded_box
from dem.materials import P_BETA, P_ESTAR, P_GSTAR, P_MU, P_MUR


@nb.njit(inline="always", cache=True)
def _apply(a, hist, b, nx, ny, nz, delta, reff, meff, tab, x, v, omega, radius,
           ux, uy, uz, wx, wy, wz, ox, oy, oz, dt, force, torque):
    """One sphere-body contact: the law, the sphere's force/torque, and the body's share.

    (ux, uy, uz): velocity of the body's surface point at the contact; (wx, wy, wz): the
    body's spin; (ox, oy, oz): the body's reference point (torques on the body about it).
    Returns the force on the body (N) and its torque about o (N m).
    """
    rs = radius[a]
    lever = rs - 0.5 * delta
    cx, cy, cz = x[a, 0] - lever * nx, x[a, 1] - lever * ny, x[a, 2] - lever * nz
    # sphere surface velocity at c: v + omega x (-lever n)
    svx = v[a, 0] - lever * (omega[a, 1] * nz - omega[a, 2] * ny)
    svy = v[a, 1] - lever * (omega[a, 2] * nx - omega[a, 0] * nz)
    svz = v[a, 2] - lever * (omega[a, 0] * ny - omega[a, 1] * nx)
    res = contact_law(nx, ny, nz, delta, svx - ux, svy - uy, svz - uz,
                      omega[a, 0] - wx, omega[a, 1] - wy, omega[a, 2] - wz, reff, meff,
                      tab[P_ESTAR], tab[P_GSTAR], tab[P_BETA], tab[P_MU], tab[P_MUR], 0.0, 0.0,
                      hist[b, a, 0], hist[b, a, 1], hist[b, a, 2], hist[b, a, 3], hist[b, a, 4],
                      hist[b, a, 5], dt, 1 if tab[P_MUR] > 0.0 else 0)
    fn, ftx, fty, ftz, mrx, mry, mrz = res[0], res[1], res[2], res[3], res[4], res[5], res[6]
    for k in range(6):
        hist[b, a, k] = res[7 + k]
    fx, fy, fz = fn * nx + ftx, fn * ny + fty, fn * nz + ftz
    force[a, 0] += fx
    force[a, 1] += fy
    force[a, 2] += fz
    # lever-arm torque (-lever n) x F_t plus rolling
    torque[a, 0] += -lever * (ny * ftz - nz * fty) + mrx
    torque[a, 1] += -lever * (nz * ftx - nx * ftz) + mry
    torque[a, 2] += -lever * (nx * fty - ny * ftx) + mrz
    rx, ry, rz = cx - ox, cy - oy, cz - oz
    return (-fx, -fy, -fz,
            -(ry * fz - rz * fy) - mrx, -(rz * fx - rx * fz) - mry, -(rx * fy - ry * fx) - mrz)


@nb.njit(cache=True, nogil=True)
def box_sphere_forces(x, v, omega, radius, mass, mtype, flags, bpos, bquat, bvel, bomega, bmass, bcore,
                      bround, bbound, bmtype, table, hist, dt, force, torque, bforce, btorque):
    """Every rounded-box body against every sphere (a bounding-sphere test first).

    bcore (B, 3): core half-extents (m); bround (B,): rounding radius (m); bbound (B,):
    bounding radius (m). Forces on the spheres go into force/torque, on the bodies into
    bforce/btorque (about the body centre). Returns the number of contacts.
    """
    ncontact = 0
    for b in range(bpos.shape[0]):
        X, Y, Z = bpos[b, 0], bpos[b, 1], bpos[b, 2]
        q0, q1, q2, q3 = bquat[b, 0], bquat[b, 1], bquat[b, 2], bquat[b, 3]
        for a in range(x.shape[0]):
            rs = radius[a]
            dx, dy, dz = x[a, 0] - X, x[a, 1] - Y, x[a, 2] - Z
            reach = bbound[b] + rs
            delta, nx, ny, nz, rc = -1.0, 0.0, 0.0, 1.0, math.inf
            if dx * dx + dy * dy + dz * dz < reach * reach:
                delta, nx, ny, nz, rc = sphere_rounded_box(x[a, 0], x[a, 1], x[a, 2], rs, X, Y, Z,
                                                           q0, q1, q2, q3, bcore[b, 0], bcore[b, 1],
                                                           bcore[b, 2], bround[b])
            if delta <= 0.0:
                for k in range(6):
                    hist[b, a, k] = 0.0
                continue
            ncontact += 1
            reff = rs if rc == math.inf else rs * rc / (rs + rc)
            # m* from the sphere's own mass even when it is frozen: a body rests on many spheres at
            # once, and m* = body mass per contact would over-damp it by the number of contacts
            meff = mass[a] * bmass[b] / (mass[a] + bmass[b])
            lever = rs - 0.5 * delta
            rx = x[a, 0] - lever * nx - X
            ry = x[a, 1] - lever * ny - Y
            rz = x[a, 2] - lever * nz - Z
            wx, wy, wz = bomega[b, 0], bomega[b, 1], bomega[b, 2]
            ux = bvel[b, 0] + wy * rz - wz * ry
            uy = bvel[b, 1] + wz * rx - wx * rz
            uz = bvel[b, 2] + wx * ry - wy * rx
            f = _apply(a, hist, b, nx, ny, nz, delta, reff, meff, table[mtype[a], bmtype[b]], x, v, omega,
                       radius, ux, uy, uz, wx, wy, wz, X, Y, Z, dt, force, torque)
            for k in range(3):
                bforce[b, k] += f[k]
                btorque[b, k] += f[3 + k]
    return ncontact


@nb.njit(cache=True, nogil=True)
def mesh_sphere_forces(x, v, omega, radius, mass, mtype, tri, fnormal, mcentre, mvel, momega, mbound,
                       mmtype, table, hist, dt, force, torque, mforce):
    """Kinematic convex meshes (M of them, T triangles each) against every sphere.

    tri (M, T, 3, 3) and fnormal (M, T, 3) in space coordinates; mcentre, mvel, momega (M, 3):
    reference point, its velocity and the mesh's spin; mbound (M,): bounding radius about the
    centre. The total force on each mesh goes into mforce (M, 3). Returns the contact count.
    """
    ncontact = 0
    for m in range(tri.shape[0]):
        X, Y, Z = mcentre[m, 0], mcentre[m, 1], mcentre[m, 2]
        for a in range(x.shape[0]):
            rs = radius[a]
            dx, dy, dz = x[a, 0] - X, x[a, 1] - Y, x[a, 2] - Z
            reach = mbound[m] + rs
            delta, nx, ny, nz = -1.0, 0.0, 0.0, 1.0
            if dx * dx + dy * dy + dz * dz < reach * reach:
                delta, nx, ny, nz = sphere_convex_mesh(x[a, 0], x[a, 1], x[a, 2], rs, tri[m], fnormal[m])
            if delta <= 0.0:
                for k in range(6):
                    hist[m, a, k] = 0.0
                continue
            ncontact += 1
            lever = rs - 0.5 * delta
            rx = x[a, 0] - lever * nx - X
            ry = x[a, 1] - lever * ny - Y
            rz = x[a, 2] - lever * nz - Z
            wx, wy, wz = momega[m, 0], momega[m, 1], momega[m, 2]
            ux = mvel[m, 0] + wy * rz - wz * ry
            uy = mvel[m, 1] + wz * rx - wx * rz
            uz = mvel[m, 2] + wx * ry - wy * rx
            # a flat triangle: R* = the sphere's radius; the mesh is kinematic: m* = the sphere's mass
            f = _apply(a, hist, m, nx, ny, nz, delta, rs, mass[a], table[mtype[a], mmtype[m]], x, v, omega,
                       radius, ux, uy, uz, wx, wy, wz, X, Y, Z, dt, force, torque)
            for k in range(3):
                mforce[m, k] += f[k]
    return ncontact
