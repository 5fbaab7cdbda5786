"""The PSM twin's whole time step in one numba call: bonded film + rounded-box parcels +
kinematic convex effectors, velocity Verlet, many steps per call; on one thread (``psm_run``)
or as a team of two threads (dem/kernels/psm_team.py).

At the RL time steps of the twin (~1e-4 s) one Python call per step would cost more than
the physics, so the film, parcel and effector kernels are fused here. Film-film contact of
non-bonded spheres is not computed: the film is one layer that does not fold onto itself.

Work tuple ``w`` (built by dem.scenes.psm): cforce, ctorque (N, 3) contact forces; hist2
(2, nb, 9) bond history (layer 0 is the BondSet's, layer 1 the copies); slist, suse2 the
one-thread bond list; tlist, tuse2 (2, L), tlen (2,) the team's; bounds (3,); sync (SYNC_LEN,)
int64; red (16,) float64 per-thread results a cache line apart (red[8 t]: largest squared
speed, + 1: bonds broken, + 3: cycles waited at barriers; red[2] = 1 when it ran as a team);
inv_m, inv_i (N,): 1 / mass and 1 / moment of inertia, 0 for frozen spheres.
"""

from __future__ import annotations

import math

import numba as nb

from dem.kernels.bonds import bond_forces_owned
from dem.kernels.bonds_psm import SKIN_M, place_meshes, wheel_sphere_forces
from dem.kernels.rigid import bodies_drift, bodies_kick, body_omega
from dem.kernels.rigid_contact import box_sphere_forces, near_candidates


@nb.njit(cache=True, nogil=True)
def _zero_rows(cand, ncand, cforce, ctorque):
    for b in range(ncand.shape[0]):
        for ci in range(ncand[b]):
            a = cand[b, ci]
            for k in range(3):
                cforce[a, k] = 0.0
                ctorque[a, k] = 0.0


@nb.njit(cache=True, nogil=True)
def refresh_candidates(f, p, e, skin, w):
    """Rebuild the spheres-near-a-body lists of the parcels and the effectors (the contact
    forces of the spheres that leave them are zeroed)."""
    x, radius = f[0], f[3]
    _zero_rows(p[15], p[16], w[0], w[1])
    _zero_rows(e[11], e[12], w[0], w[1])
    near_candidates(x, radius, p[0], p[9], skin, p[15], p[16], p[14])
    near_candidates(x, radius, e[1], e[5], skin, e[11], e[12], e[10])


@nb.njit(cache=True, nogil=True)
def contacts(f, p, e, table, g, dt, counts, w):
    """Parcel and effector contacts: forces on the spheres into cforce/ctorque (only candidate
    rows are non-zero), on the bodies into pforce/ptorque (gravity included) and mforce."""
    x, v, omega, radius, mass, inertia, mtype, flags, force, torque = f
    ppos, pquat, pvel, pang, pomega, pmass, pinertia, pcore, pround, pbound, pmtype, pfixed, \
        pforce, ptorque, phist, pcand, pncand = p
    body, mpos, mvel, mangle, mspin, mbound, mmtype, tri, fnormal, mforce, mhist, mcand, mncand = e
    cforce, ctorque = w[0], w[1]
    _zero_rows(pcand, pncand, cforce, ctorque)
    _zero_rows(mcand, mncand, cforce, ctorque)
    for q in range(ppos.shape[0]):
        for k in range(3):
            pforce[q, k] = pmass[q] * g[k]
            ptorque[q, k] = 0.0
    for m in range(mpos.shape[0]):
        for k in range(3):
            mforce[m, k] = 0.0
    counts[1] = box_sphere_forces(x, v, omega, radius, mass, mtype, flags, ppos, pquat, pvel, pomega, pmass,
                                  pcore, pround, pbound, pmtype, table, phist, pcand, pncand, dt, cforce,
                                  ctorque, pforce, ptorque)
    counts[2] = wheel_sphere_forces(x, v, omega, radius, mass, mtype, body, mpos, mangle, mvel, mspin,
                                    mmtype, table, mhist, mcand, mncand, dt, cforce, ctorque, mforce)


@nb.njit(cache=True, nogil=True)
def film_bonds(lo, hi, f, b, blist, use2, dt, w):
    """Force and torque of the bonds (blist; None: all) on the spheres lo <= a < hi, from zero.
    Returns the number of bonds broken."""
    x, v, omega, radius, mass, inertia, mtype, flags, force, torque = f
    pairs, rest, coef, hist, broken, bp = b
    for a in range(lo, hi):
        for k in range(3):
            force[a, k] = 0.0
            torque[a, k] = 0.0
    return bond_forces_owned(x, v, omega, pairs, rest, coef, w[2], broken, bp, blist, use2, lo, hi, dt,
                             force, torque)


@nb.njit(cache=True, nogil=True)
def film_finish(lo, hi, f, g, damping_per_s, w):
    """Add the contact buffer, gravity and the viscous damping to the spheres lo <= a < hi."""
    v, omega, mass, inertia, force, torque = f[1], f[2], f[4], f[5], f[8], f[9]
    cforce, ctorque = w[0], w[1]
    for a in range(lo, hi):
        m_a = mass[a]
        for k in range(3):
            force[a, k] += cforce[a, k] + m_a * (g[k] - damping_per_s * v[a, k])
            torque[a, k] += ctorque[a, k] - damping_per_s * inertia[a] * omega[a, k]


@nb.njit(cache=True, nogil=True)
def kick_drift(lo, hi, f, dt, w):
    """The first half kick and the drift of the spheres lo <= a < hi in one pass (frozen ones,
    whose inverse mass in w is 0, drift at their prescribed velocity); returns their largest
    squared speed (m^2/s^2)."""
    x, v, omega, force, torque = f[0], f[1], f[2], f[8], f[9]
    inv_m, inv_i = w[11], w[12]
    h = 0.5 * dt
    v2 = 0.0
    for a in range(lo, hi):
        for k in range(3):
            v[a, k] += h * inv_m[a] * force[a, k]
            omega[a, k] += h * inv_i[a] * torque[a, k]
            x[a, k] += v[a, k] * dt
        v2 = max(v2, v[a, 0] ** 2 + v[a, 1] ** 2 + v[a, 2] ** 2)
    return v2


@nb.njit(cache=True, nogil=True)
def finish_kick(lo, hi, f, g, damping_per_s, dt, w):
    """``film_finish`` and the second half kick of the spheres lo <= a < hi in one pass."""
    v, omega, mass, inertia, force, torque = f[1], f[2], f[4], f[5], f[8], f[9]
    cforce, ctorque, inv_m, inv_i = w[0], w[1], w[11], w[12]
    h = 0.5 * dt
    for a in range(lo, hi):
        m_a = mass[a]
        for k in range(3):
            force[a, k] += cforce[a, k] + m_a * (g[k] - damping_per_s * v[a, k])
            torque[a, k] += ctorque[a, k] - damping_per_s * inertia[a] * omega[a, k]
            v[a, k] += h * inv_m[a] * force[a, k]
            omega[a, k] += h * inv_i[a] * torque[a, k]


@nb.njit(cache=True, nogil=True)
def psm_forces(f, b, p, e, table, g, damping_per_s, dt, counts, w):
    """Forces of the current state (f: film tuple, b: bonds, p: parcels, e: effectors)."""
    n = f[0].shape[0]
    contacts(f, p, e, table, g, dt, counts, w)
    counts[0] += film_bonds(0, n, f, b, None, None, dt, w)
    film_finish(0, n, f, g, damping_per_s, w)


@nb.njit(cache=True, nogil=True)
def _body_speed(pvel, pomega, pbound, mvel, mspin, mbound):
    """Fastest surface point of any parcel or effector (m/s)."""
    body = 0.0
    for q in range(pvel.shape[0]):
        w = math.sqrt(pomega[q, 0] ** 2 + pomega[q, 1] ** 2 + pomega[q, 2] ** 2)
        body = max(body, math.sqrt(pvel[q, 0] ** 2 + pvel[q, 1] ** 2 + pvel[q, 2] ** 2) + w * pbound[q])
    for m in range(mvel.shape[0]):
        w = math.sqrt(mspin[m, 0] ** 2 + mspin[m, 1] ** 2 + mspin[m, 2] ** 2)
        body = max(body, math.sqrt(mvel[m, 0] ** 2 + mvel[m, 1] ** 2 + mvel[m, 2] ** 2) + w * mbound[m])
    return body


@nb.njit(cache=True, nogil=True)
def bodies_first_half(p, e, dt):
    """Parcels: half kick and drift; effectors: move at their velocity and tilt rate."""
    ppos, pquat, pvel, pang, pomega, pmass, pinertia, pcore, pround, pbound, pmtype, pfixed, \
        pforce, ptorque, phist, pcand, pncand = p
    mpos, mvel, mangle, mspin = e[1], e[2], e[3], e[4]
    bodies_kick(pvel, pang, pmass, pforce, ptorque, pfixed, 0.5 * dt)
    bodies_drift(ppos, pquat, pvel, pang, pinertia, pomega, pfixed, dt)
    for m in range(mpos.shape[0]):
        for k in range(3):
            mpos[m, k] += mvel[m, k] * dt
        mangle[m] += mspin[m, 0] * dt


@nb.njit(cache=True, nogil=True)
def bodies_second_half(p, dt):
    bodies_kick(p[2], p[3], p[5], p[12], p[13], p[11], 0.5 * dt)
    body_omega(p[1], p[3], p[6], p[4])


@nb.njit(cache=True, nogil=True)
def step_travel(v2, p, e, dt):
    """How much closer a sphere and a body can get in one step (m)."""
    return (math.sqrt(v2) + _body_speed(p[2], p[4], p[9], e[2], e[4], e[5])) * dt


@nb.njit(cache=True, nogil=True)
def psm_run(nsteps, f, b, p, e, table, g, damping_per_s, dt, counts, w):
    """Advance ``nsteps`` steps of dt (s) on one thread. The effectors move at their set velocity
    (m/s) and tilt rate (rad/s about X); forces must hold those of the current state on entry."""
    x, v, omega, radius, mass, inertia, mtype, flags, force, torque = f
    n = x.shape[0]
    travel = 0.0  # bound on how much closer a sphere and a body got since the last rebuild (m)
    for step in range(nsteps):
        v2 = kick_drift(0, n, f, dt, w)
        bodies_first_half(p, e, dt)
        travel += step_travel(v2, p, e, dt)
        if step == 0 or travel > SKIN_M:
            refresh_candidates(f, p, e, SKIN_M, w)
            travel = 0.0
        contacts(f, p, e, table, g, dt, counts, w)
        counts[0] += film_bonds(0, n, f, b, None, None, dt, w)
        finish_kick(0, n, f, g, damping_per_s, dt, w)
        bodies_second_half(p, dt)
    # the contacts are computed in the body frame; the space-frame mesh is for observers
    place_meshes(e[0][0], e[0][1], e[1], e[3], e[7], e[8])
