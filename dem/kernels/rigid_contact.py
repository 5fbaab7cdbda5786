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
from dem.kernels.rigid import q_rot, sphere_convex_mesh, sphere_rounded_box
from dem.materials import P_BETA, P_ESTAR, P_GSTAR, P_MU, P_MUR


@nb.njit(cache=True, nogil=True)
def near_candidates(x, radius, centre, bound, skin, cand, ncand, hist):
    """For each body b: the spheres within bound[b] + r + skin of centre[b], ascending, into
    cand[b, :ncand[b]]; the contact history of the others is zeroed. With skin = 0 and a
    rebuild every step this is exact; the PSM stepper rebuilds every few steps with a skin
    larger than the relative motion in between."""
    for b in range(centre.shape[0]):
        k = 0
        for a in range(x.shape[0]):
            reach = bound[b] + radius[a] + skin
            dx, dy, dz = x[a, 0] - centre[b, 0], x[a, 1] - centre[b, 1], x[a, 2] - centre[b, 2]
            if dx * dx + dy * dy + dz * dz < reach * reach:
                cand[b, k] = a
                k += 1
            else:
                for m in range(6):
                    hist[b, a, m] = 0.0
        ncand[b] = k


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
                      bround, bbound, bmtype, table, hist, cand, ncand, dt, force, torque, bforce, btorque):
    """Every rounded-box body against its candidate spheres (a bounding-sphere test first).

    cand (B, N) int32, ncand (B,): the spheres near each body, ascending (``near_candidates``);
    a sphere leaves the list only when it is far away, so its history was zeroed already.
    bcore (B, 3): core half-extents (m); bround (B,): rounding radius (m); bbound (B,):
    bounding radius (m). Forces on the spheres go into force/torque, on the bodies into
    bforce/btorque (about the body centre). Returns the number of contacts.
    """
    ncontact = 0
    for b in range(bpos.shape[0]):
        X, Y, Z = bpos[b, 0], bpos[b, 1], bpos[b, 2]
        q0, q1, q2, q3 = bquat[b, 0], bquat[b, 1], bquat[b, 2], bquat[b, 3]
        for ci in range(ncand[b]):
            a = cand[b, ci]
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
                       mmtype, table, hist, cand, ncand, dt, force, torque, mforce):
    """Kinematic convex meshes (M of them, T triangles each) against their candidate spheres
    (cand, ncand as for ``box_sphere_forces``).

    tri (M, T, 3, 3) and fnormal (M, T, 3) in space coordinates; mcentre, mvel, momega (M, 3):
    reference point, its velocity and the mesh's spin; mbound (M,): bounding radius about the
    centre. The total force on each mesh goes into mforce (M, 3). Returns the contact count.
    """
    ncontact = 0
    for m in range(tri.shape[0]):
        X, Y, Z = mcentre[m, 0], mcentre[m, 1], mcentre[m, 2]
        for ci in range(ncand[m]):
            a = cand[m, ci]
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


@nb.njit(inline="always", cache=True)
def _body_body(a, b, cx, cy, cz, nx, ny, nz, delta, reff, meff, tab, pos, vel, omega, hist_row, dt,
               force, torque, b_is_wall, wvx, wvy, wvz):
    """A contact at c between body a and body b (or a wall moving at wv when b_is_wall), normal n
    from b to a: forces and torques on both (about their centres); hist_row (6,) in place."""
    rax, ray, raz = cx - pos[a, 0], cy - pos[a, 1], cz - pos[a, 2]
    wa0, wa1, wa2 = omega[a, 0], omega[a, 1], omega[a, 2]
    ux = vel[a, 0] + wa1 * raz - wa2 * ray
    uy = vel[a, 1] + wa2 * rax - wa0 * raz
    uz = vel[a, 2] + wa0 * ray - wa1 * rax
    wb0 = wb1 = wb2 = 0.0
    if b_is_wall:
        ux, uy, uz = ux - wvx, uy - wvy, uz - wvz
        rbx = rby = rbz = 0.0
    else:
        rbx, rby, rbz = cx - pos[b, 0], cy - pos[b, 1], cz - pos[b, 2]
        wb0, wb1, wb2 = omega[b, 0], omega[b, 1], omega[b, 2]
        ux -= vel[b, 0] + wb1 * rbz - wb2 * rby
        uy -= vel[b, 1] + wb2 * rbx - wb0 * rbz
        uz -= vel[b, 2] + wb0 * rby - wb1 * rbx
    res = contact_law(nx, ny, nz, delta, ux, uy, uz, wa0 - wb0, wa1 - wb1, wa2 - wb2, reff, meff,
                      tab[P_ESTAR], tab[P_GSTAR], tab[P_BETA], tab[P_MU], tab[P_MUR], 0.0, 0.0,
                      hist_row[0], hist_row[1], hist_row[2], hist_row[3], hist_row[4], hist_row[5], dt,
                      1 if tab[P_MUR] > 0.0 else 0)
    for k in range(6):
        hist_row[k] = res[7 + k]
    fx, fy, fz = res[0] * nx + res[1], res[0] * ny + res[2], res[0] * nz + res[3]
    force[a, 0] += fx
    force[a, 1] += fy
    force[a, 2] += fz
    torque[a, 0] += ray * fz - raz * fy + res[4]
    torque[a, 1] += raz * fx - rax * fz + res[5]
    torque[a, 2] += rax * fy - ray * fx + res[6]
    if not b_is_wall:
        force[b, 0] -= fx
        force[b, 1] -= fy
        force[b, 2] -= fz
        torque[b, 0] -= rby * fz - rbz * fy + res[4]
        torque[b, 1] -= rbz * fx - rbx * fz + res[5]
        torque[b, 2] -= rbx * fy - rby * fx + res[6]


@nb.njit(cache=True, nogil=True)
def box_plane_forces(pos, quat, vel, omega, mass, core, rround, mtype, planes, table, hist, dt, force,
                     torque):
    """Rounded boxes against planes: the exact contact is at the core corners (spheres of the
    rounding radius). planes (W, 10): point (3), unit normal (3), velocity (3), material type.
    hist (B, W, 8, 6). m* = body mass / 4: a box resting flat touches with four corners."""
    nc = 0
    for b in range(pos.shape[0]):
        q0, q1, q2, q3 = quat[b, 0], quat[b, 1], quat[b, 2], quat[b, 3]
        for w in range(planes.shape[0]):
            tab = table[mtype[b], int(planes[w, 9])]
            for k in range(8):
                sx = core[b, 0] if k & 1 else -core[b, 0]
                sy = core[b, 1] if k & 2 else -core[b, 1]
                sz = core[b, 2] if k & 4 else -core[b, 2]
                ox, oy, oz = q_rot(q0, q1, q2, q3, sx, sy, sz)
                px, py, pz = pos[b, 0] + ox, pos[b, 1] + oy, pos[b, 2] + oz
                nx, ny, nz = planes[w, 3], planes[w, 4], planes[w, 5]
                gap = (px - planes[w, 0]) * nx + (py - planes[w, 1]) * ny + (pz - planes[w, 2]) * nz
                delta = rround[b] - gap
                if delta <= 0.0:
                    for m in range(6):
                        hist[b, w, k, m] = 0.0
                    continue
                nc += 1
                lever = rround[b] - 0.5 * delta
                _body_body(b, 0, px - lever * nx, py - lever * ny, pz - lever * nz, nx, ny, nz, delta,
                           rround[b], 0.25 * mass[b], tab, pos, vel, omega, hist[b, w, k], dt, force, torque,
                           True, planes[w, 6], planes[w, 7], planes[w, 8])
    return nc


@nb.njit(cache=True, nogil=True)
def box_box_forces(pos, quat, vel, omega, mass, core, rround, bound, mtype, samples, sample_start, table,
                   hist, partner, dt, force, torque):
    """Rounded box a against rounded box b > a: points sampled on a's core surface (body frame,
    ``samples[sample_start[a]:sample_start[a+1]]``, spacing <= the rounding radius), each a
    sphere of a's rounding radius, against b's exact rounded box; each pair once. b is smooth,
    so nothing interlocks; a's face is represented within 13 % of its rounding radius. hist
    (S, 6) and partner (S,) per sample (a sample touches one other box at a time)."""
    nbody = pos.shape[0]
    nc = 0
    for a in range(nbody):
        q0, q1, q2, q3 = quat[a, 0], quat[a, 1], quat[a, 2], quat[a, 3]
        for b in range(a + 1, nbody):
            dx, dy, dz = pos[a, 0] - pos[b, 0], pos[a, 1] - pos[b, 1], pos[a, 2] - pos[b, 2]
            reach = bound[a] + bound[b]
            if dx * dx + dy * dy + dz * dz >= reach * reach:
                continue
            tab = table[mtype[a], mtype[b]]
            meff = mass[a] * mass[b] / (mass[a] + mass[b])
            for s in range(sample_start[a], sample_start[a + 1]):
                ox, oy, oz = q_rot(q0, q1, q2, q3, samples[s, 0], samples[s, 1], samples[s, 2])
                px, py, pz = pos[a, 0] + ox, pos[a, 1] + oy, pos[a, 2] + oz
                delta, nx, ny, nz, rc = sphere_rounded_box(px, py, pz, rround[a], pos[b, 0], pos[b, 1],
                                                           pos[b, 2], quat[b, 0], quat[b, 1], quat[b, 2],
                                                           quat[b, 3], core[b, 0], core[b, 1], core[b, 2],
                                                           rround[b])
                if delta <= 0.0:
                    if partner[s] == b:
                        partner[s] = -1
                        for m in range(6):
                            hist[s, m] = 0.0
                    continue
                if partner[s] != b:
                    partner[s] = b
                    for m in range(6):
                        hist[s, m] = 0.0
                nc += 1
                reff = rround[a] if rc == math.inf else rround[a] * rc / (rround[a] + rc)
                lever = rround[a] - 0.5 * delta
                _body_body(a, b, px - lever * nx, py - lever * ny, pz - lever * nz, nx, ny, nz, delta, reff,
                           meff, tab, pos, vel, omega, hist[s], dt, force, torque, False, 0.0, 0.0, 0.0)
    return nc
