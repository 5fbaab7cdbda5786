"""The PSM twin's whole time step in one numba call: bonded film + rounded-box parcels +
kinematic convex effectors, velocity Verlet, many steps per call.

At the RL time steps of the twin (~1e-4 s) one Python call per step would cost more than
the physics, so the film, parcel and effector kernels are fused here. Film-film contact of
non-bonded spheres is not computed: the film is one layer that does not fold onto itself.
"""

from __future__ import annotations

import math

import numba as nb

from dem.kernels.bonds import bond_forces
from dem.kernels.bonds_stepper import drift, half_kick
from dem.kernels.rigid import bodies_drift, bodies_kick, body_omega, q_rot
from dem.kernels.rigid_contact import box_sphere_forces, mesh_sphere_forces, near_candidates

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
    counts[2] = mesh_sphere_forces(x, v, omega, radius, mass, mtype, tri, fnormal, mpos, mvel, mspin,
                                   mbound, mmtype, table, mhist, mcand, mncand, dt, force, torque, mforce)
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
