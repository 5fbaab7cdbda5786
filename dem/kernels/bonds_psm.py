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
from dem.kernels.rigid_contact import box_sphere_forces, mesh_sphere_forces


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
        pforce, ptorque, phist = p
    body_tri, body_normal, mpos, mvel, mangle, mspin, mbound, mmtype, tri, fnormal, mforce, mhist = e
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
                                  pcore, pround, pbound, pmtype, table, phist, dt, force, torque, pforce,
                                  ptorque)
    counts[2] = mesh_sphere_forces(x, v, omega, radius, mass, mtype, tri, fnormal, mpos, mvel, mspin,
                                   mbound, mmtype, table, mhist, dt, force, torque, mforce)
    for a in range(n):
        m_a = mass[a]
        for k in range(3):
            force[a, k] += m_a * (g[k] - damping_per_s * v[a, k])
            torque[a, k] -= damping_per_s * inertia[a] * omega[a, k]


@nb.njit(cache=True, nogil=True)
def psm_run(nsteps, f, b, p, e, table, g, damping_per_s, dt, counts):
    """Advance ``nsteps`` steps of dt (s). The effectors move at their set velocity (m/s) and
    tilt rate (rad/s about X); forces must hold those of the current state on entry."""
    x, v, omega, radius, mass, inertia, mtype, flags, force, torque = f
    ppos, pquat, pvel, pang, pomega, pmass, pinertia, pcore, pround, pbound, pmtype, pfixed, \
        pforce, ptorque, phist = p
    body_tri, body_normal, mpos, mvel, mangle, mspin, mbound, mmtype, tri, fnormal, mforce, mhist = e
    for _ in range(nsteps):
        half_kick(v, omega, mass, inertia, flags, force, torque, dt)
        bodies_kick(pvel, pang, pmass, pforce, ptorque, pfixed, 0.5 * dt)
        drift(x, v, flags, dt)
        bodies_drift(ppos, pquat, pvel, pang, pinertia, pomega, pfixed, dt)
        for m in range(mpos.shape[0]):
            for k in range(3):
                mpos[m, k] += mvel[m, k] * dt
            mangle[m] += mspin[m, 0] * dt
        place_meshes(body_tri, body_normal, mpos, mangle, tri, fnormal)
        psm_forces(f, b, p, e, table, g, damping_per_s, dt, counts)
        half_kick(v, omega, mass, inertia, flags, force, torque, dt)
        bodies_kick(pvel, pang, pmass, pforce, ptorque, pfixed, 0.5 * dt)
        body_omega(pquat, pang, pinertia, pomega)
