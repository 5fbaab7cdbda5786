"""The PSM twin's whole time step in one numba call: bonded film + rounded-box parcels +
kinematic convex effectors, velocity Verlet, many steps per call.

At the RL time steps of the twin (~1e-4 s) one Python call per step would cost more than
the physics, so the film, parcel and effector kernels are fused here. Film-film contact of
non-bonded spheres is not computed: the film is one layer that does not fold onto itself.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from dem.kernels.bonds import bond_forces
from dem.kernels.bonds_stepper import drift, half_kick
from dem.kernels.contact_law import contact_law_pre
from dem.kernels.rigid import bodies_drift, bodies_kick, body_omega, q_rot, sphere_convex_mesh
from dem.kernels.rigid_contact import box_sphere_forces, near_candidates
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


@nb.njit(cache=True, nogil=True)
def convex_mesh_contact(px, py, pz, rs, tri, fnormal, offset):
    """``rigid.sphere_convex_mesh`` with a fast path: when the sphere's centre projects inside the
    triangle whose plane is farthest from it, that projection is the closest point of the convex
    mesh (no point of it is farther out than that plane), so the search over all triangles is
    skipped. Otherwise (edges, vertices) the full search. ``offset[t]`` = n_t . (a vertex of t).
    Returns (delta, nx, ny, nz)."""
    best = -math.inf
    kb = 0
    for t in range(tri.shape[0]):
        dpl = px * fnormal[t, 0] + py * fnormal[t, 1] + pz * fnormal[t, 2] - offset[t]
        if dpl > best:
            best = dpl
            kb = t
    nx, ny, nz = fnormal[kb, 0], fnormal[kb, 1], fnormal[kb, 2]
    if best >= rs:
        return rs - best, 0.0, 0.0, 1.0
    if best <= 0.0:
        return rs - best, nx, ny, nz
    qx, qy, qz = px - best * nx, py - best * ny, pz - best * nz
    sgn = 0.0
    inside = True
    for e in range(3):
        ax, ay, az = tri[kb, e, 0], tri[kb, e, 1], tri[kb, e, 2]
        f = (e + 1) % 3
        ex, ey, ez = tri[kb, f, 0] - ax, tri[kb, f, 1] - ay, tri[kb, f, 2] - az
        wx, wy, wz = qx - ax, qy - ay, qz - az
        side = (ey * wz - ez * wy) * nx + (ez * wx - ex * wz) * ny + (ex * wy - ey * wx) * nz
        if sgn == 0.0:
            sgn = side
        elif side * sgn < 0.0:
            inside = False
            break
    if inside:
        return rs - best, nx, ny, nz
    return sphere_convex_mesh(px, py, pz, rs, tri, fnormal)


@nb.njit(cache=True, nogil=True)
def wheel_sphere_forces(x, v, omega, radius, mass, mtype, body_tri, tri, fnormal, mcentre, mangle, mvel,
                        momega, mbound, mmtype, table, hist, cand, ncand, dt, force, torque, mforce):
    """The end-effectors (kinematic convex meshes) against their candidate film spheres, as
    free-wheeling, auto-aligning wheels (4.1): along the travel direction X the wheels roll, so
    the film feels no tangential force that way; across it they grip with the pair's COF.

    Done by removing, at each contact, the component of the sliding velocity (and of the
    tangential spring) along X projected onto the tangent plane before the Hertz-Mindlin law.
    Arguments as for ``rigid_contact.mesh_sphere_forces``, plus the body-frame mesh ``body_tri``
    (its bounding box is a cheap first test: a wide, flat effector has many spheres inside its
    bounding sphere) and the tilt angles ``mangle`` (rad about X); no rolling friction (CORF 0).
    """
    ncontact = 0
    hx = hy = hz = 0.0
    for t in range(body_tri.shape[0]):
        for k in range(3):
            hx = max(hx, abs(body_tri[t, k, 0]))
            hy = max(hy, abs(body_tri[t, k, 1]))
            hz = max(hz, abs(body_tri[t, k, 2]))
    for m in range(tri.shape[0]):
        X, Y, Z = mcentre[m, 0], mcentre[m, 1], mcentre[m, 2]
        wx, wy, wz = momega[m, 0], momega[m, 1], momega[m, 2]
        c, sn = math.cos(mangle[m]), math.sin(mangle[m])
        offset = np.empty(tri.shape[1])
        for t in range(tri.shape[1]):
            offset[t] = (tri[m, t, 0, 0] * fnormal[m, t, 0] + tri[m, t, 0, 1] * fnormal[m, t, 1]
                         + tri[m, t, 0, 2] * fnormal[m, t, 2])
        for ci in range(ncand[m]):
            a = cand[m, ci]
            rs = radius[a]
            dx, dy, dz = x[a, 0] - X, x[a, 1] - Y, x[a, 2] - Z
            ly, lz = c * dy + sn * dz, -sn * dy + c * dz  # body frame: undo the tilt about X
            if abs(dx) >= hx + rs or abs(ly) >= hy + rs or abs(lz) >= hz + rs:
                for k in range(6):
                    hist[m, a, k] = 0.0
                continue
            delta, nx, ny, nz = convex_mesh_contact(x[a, 0], x[a, 1], x[a, 2], rs, tri[m], fnormal[m], offset)
            if delta <= 0.0:
                for k in range(6):
                    hist[m, a, k] = 0.0
                continue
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
            # rolling direction: X on the tangent plane
            ex, ey, ez = 1.0 - nx * nx, -nx * ny, -nx * nz
            en = math.sqrt(ex * ex + ey * ey + ez * ez)
            sx, sy, sz = hist[m, a, 0], hist[m, a, 1], hist[m, a, 2]
            if en > 1e-9:
                ex, ey, ez = ex / en, ey / en, ez / en
                p = svx * ex + svy * ey + svz * ez
                svx, svy, svz = svx - p * ex, svy - p * ey, svz - p * ez
                p = sx * ex + sy * ey + sz * ez
                sx, sy, sz = sx - p * ex, sy - p * ey, sz - p * ez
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


@nb.njit(cache=True, nogil=True)
def psm_forces(f, b, p, e, table, g, damping_per_s, dt, counts):
    """Forces of the current state (f: film tuple, b: bonds, p: parcels, e: effectors)."""
    x, v, omega, radius, mass, inertia, mtype, flags, force, torque = f
    pairs, rest, coef, hist, broken, bp = b
    ppos, pquat, pvel, pang, pomega, pmass, pinertia, pcore, pround, pbound, pmtype, pfixed, \
        pforce, ptorque, phist, pcand, pncand = p
    body_tri, body_normal, mpos, mvel, mangle, mspin, mbound, mmtype, tri, fnormal, mforce, mhist, \
        mcand, mncand = e
    n = x.shape[0]
    for a in range(n):
        for k in range(3):
            force[a, k] = 0.0
            torque[a, k] = 0.0
    for q in range(ppos.shape[0]):
        for k in range(3):
            pforce[q, k] = pmass[q] * g[k]
            ptorque[q, k] = 0.0
    for m in range(mpos.shape[0]):
        for k in range(3):
            mforce[m, k] = 0.0
    counts[0] += bond_forces(x, v, omega, pairs, rest, coef, hist, broken, bp, dt, force, torque)
    counts[1] = box_sphere_forces(x, v, omega, radius, mass, mtype, flags, ppos, pquat, pvel, pomega, pmass,
                                  pcore, pround, pbound, pmtype, table, phist, pcand, pncand, dt, force,
                                  torque, pforce, ptorque)
    counts[2] = wheel_sphere_forces(x, v, omega, radius, mass, mtype, body_tri, tri, fnormal, mpos,
                                    mangle, mvel, mspin, mbound, mmtype, table, mhist, mcand, mncand, dt,
                                    force, torque, mforce)
    for a in range(n):
        m_a = mass[a]
        for k in range(3):
            force[a, k] += m_a * (g[k] - damping_per_s * v[a, k])
            torque[a, k] -= damping_per_s * inertia[a] * omega[a, k]


@nb.njit(cache=True, nogil=True)
def _max_speed(v, pvel, pomega, pbound, mvel, mspin, mbound):
    """Fastest sphere plus fastest body surface point (m/s): a bound on how fast they close."""
    v2 = 0.0
    for a in range(v.shape[0]):
        v2 = max(v2, v[a, 0] ** 2 + v[a, 1] ** 2 + v[a, 2] ** 2)
    body = 0.0
    for q in range(pvel.shape[0]):
        w = math.sqrt(pomega[q, 0] ** 2 + pomega[q, 1] ** 2 + pomega[q, 2] ** 2)
        body = max(body, math.sqrt(pvel[q, 0] ** 2 + pvel[q, 1] ** 2 + pvel[q, 2] ** 2) + w * pbound[q])
    for m in range(mvel.shape[0]):
        w = math.sqrt(mspin[m, 0] ** 2 + mspin[m, 1] ** 2 + mspin[m, 2] ** 2)
        body = max(body, math.sqrt(mvel[m, 0] ** 2 + mvel[m, 1] ** 2 + mvel[m, 2] ** 2) + w * mbound[m])
    return math.sqrt(v2) + body


@nb.njit(cache=True, nogil=True)
def refresh_candidates(f, p, e, skin):
    """Rebuild the spheres-near-a-body lists of the parcels and the effectors."""
    x, radius = f[0], f[3]
    near_candidates(x, radius, p[0], p[9], skin, p[15], p[16], p[14])
    near_candidates(x, radius, e[2], e[6], skin, e[12], e[13], e[11])


@nb.njit(cache=True, nogil=True)
def psm_run(nsteps, f, b, p, e, table, g, damping_per_s, dt, counts):
    """Advance ``nsteps`` steps of dt (s). The effectors move at their set velocity (m/s) and
    tilt rate (rad/s about X); forces must hold those of the current state on entry."""
    x, v, omega, radius, mass, inertia, mtype, flags, force, torque = f
    ppos, pquat, pvel, pang, pomega, pmass, pinertia, pcore, pround, pbound, pmtype, pfixed, \
        pforce, ptorque, phist, pcand, pncand = p
    body_tri, body_normal, mpos, mvel, mangle, mspin, mbound, mmtype, tri, fnormal, mforce, mhist, \
        mcand, mncand = e
    travel = 0.0  # bound on how much closer a sphere and a body got since the last rebuild (m)
    for step in range(nsteps):
        half_kick(v, omega, mass, inertia, flags, force, torque, dt)
        bodies_kick(pvel, pang, pmass, pforce, ptorque, pfixed, 0.5 * dt)
        drift(x, v, flags, dt)
        bodies_drift(ppos, pquat, pvel, pang, pinertia, pomega, pfixed, dt)
        for m in range(mpos.shape[0]):
            for k in range(3):
                mpos[m, k] += mvel[m, k] * dt
            mangle[m] += mspin[m, 0] * dt
        place_meshes(body_tri, body_normal, mpos, mangle, tri, fnormal)
        travel += _max_speed(v, pvel, pomega, pbound, mvel, mspin, mbound) * dt
        if step == 0 or travel > SKIN_M:
            refresh_candidates(f, p, e, SKIN_M)
            travel = 0.0
        psm_forces(f, b, p, e, table, g, damping_per_s, dt, counts)
        half_kick(v, omega, mass, inertia, flags, force, torque, dt)
        bodies_kick(pvel, pang, pmass, pforce, ptorque, pfixed, 0.5 * dt)
        body_omega(pquat, pang, pinertia, pomega)
