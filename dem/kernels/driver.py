"""The step loop in compiled code, for simulations without Python-side geometries or interactions.

Control array ``ctl`` (int64): [parity of the double buffers, rebuild count, longest row of the
last build, rebuild requested]. Status returned with the number of steps done: 0 done,
1 a neighbour row overflowed (the caller grows K, rebuilds and finishes that step).
"""

from __future__ import annotations

from numba import njit, prange

from dem.kernels.forces import (
    W_P,
    W_R,
    finish_forces,
    finish_forces_serial,
    finish_range,
    pair_chunk,
    pair_forces,
    pair_forces_serial,
    wall_candidates,
    wall_candidates_serial,
    wall_shift,
)
from dem.kernels.integrate import kick_drift, kick_drift_serial, move_walls
from dem.kernels.neighbours import bin_particles, build_rows, build_rows_serial, chunk_bounds
from dem.kernels.sync import RESULT, WAITED, barrier, cycles, join
from dem.kernels.variants import serial_copy

C_PARITY, C_NBUILD, C_LONGEST, C_REQUEST = 0, 1, 2, 3


@njit(cache=True, nogil=True)
def rebuild(x, radius, flags, body_id, nbr2, cnt2, ht2, hr2, x0, ctl, skin, walls, wref, wmask, hwt,
            hwr, bounds):  # pragma: no cover - compiled
    """Bin, fill the other buffer's rows carrying history over, swap, mark the walls near each
    particle, cut the chunks (bounds); returns the longest row."""
    n = x.shape[0]
    rmax = 0.0
    for i in range(n):
        rmax = max(rmax, radius[i])
    _, _, dims, start, order, cell_of = bin_particles(x, 2.0 * rmax + skin, 8 * n + 1000)
    old = ctl[C_PARITY]
    new = 1 - old
    longest = build_rows(x, radius, flags, body_id, skin, dims, start, order, cell_of,
                         nbr2[old, :n], cnt2[old, :n], ht2[old, :n], hr2[old, :n],
                         nbr2[new, :n], cnt2[new, :n], ht2[new, :n], hr2[new, :n])
    ctl[C_LONGEST] = longest
    if longest > nbr2.shape[2]:
        return longest  # the new rows are truncated: keep the old buffer current
    ctl[C_PARITY] = new
    ctl[C_NBUILD] += 1
    ctl[C_REQUEST] = 0
    x0[:n] = x
    chunk_bounds(x0[:n], radius, nbr2[new, :n], cnt2[new, :n], bounds)
    wall_candidates(x, radius, walls, skin, wmask[:n], hwt[:n], hwr[:n])
    for w in range(walls.shape[0]):
        for d in range(3):
            wref[w, d] = walls[w, W_P + d]
        wref[w, 3] = walls[w, W_R]
    return longest


@njit(cache=True, nogil=True)
def advance(nsteps, x, v, omega, force, torque, radius, mass, inertia, mtype, flags, body_id,
            nbr2, cnt2, ht2, hr2, x0, ctl, walls, wref, wmask, hwt, hwr, bounds, pp, gravity, dt, skin,
            rolling, cohesion, fbuf, tbuf):  # pragma: no cover - compiled
    """Run up to nsteps velocity-Verlet steps; returns (steps completed, status)."""
    n = x.shape[0]
    half2 = 0.25 * skin * skin
    d2 = kick_drift(x, v, omega, force, torque, mass, inertia, flags, x0[:n], dt)
    for s in range(nsteps):
        move_walls(walls, dt)  # walls at t + dt too, before the forces
        moved = d2 > half2 or wall_shift(walls, wref) > 0.5 * skin
        if (moved or ctl[C_REQUEST]) and rebuild(x, radius, flags, body_id, nbr2, cnt2, ht2, hr2, x0, ctl,
                                                 skin, walls, wref, wmask, hwt, hwr, bounds) > nbr2.shape[2]:
            return s, 1
        p = ctl[C_PARITY]
        pair_forces(x, v, omega, radius, mass, mtype, flags, nbr2[p, :n], cnt2[p, :n], ht2[p, :n], hr2[p, :n],
                    bounds, pp, dt, rolling, cohesion, walls, wmask[:n], hwt[:n], hwr[:n], force, torque,
                    fbuf, tbuf)
        # the closing half kick, and (but after the last step) the next step's kick and drift
        d2 = finish_forces(x, v, omega, force, torque, mass, inertia, flags, fbuf, tbuf, bounds, gravity, dt,
                           True, s + 1 < nsteps, x0[:n])
    return nsteps, 0


rebuild_serial = serial_copy(rebuild, {"build_rows": build_rows_serial,
                                       "wall_candidates": wall_candidates_serial})
advance_serial = serial_copy(advance, {"kick_drift": kick_drift_serial, "rebuild": rebuild_serial,
                                       "pair_forces": pair_forces_serial,
                                       "finish_forces": finish_forces_serial})


@njit(parallel=True, cache=True, nogil=True)
def advance_team(nsteps, x, v, omega, force, torque, radius, mass, inertia, mtype, flags, body_id,
                 nbr2, cnt2, ht2, hr2, x0, ctl, walls, wref, wmask, hwt, hwr, bounds, pp, gravity, dt, skin,
                 rolling, cohesion, fbuf, tbuf, sync, red):  # pragma: no cover - compiled
    """advance in ONE parallel region: chunk t of the prange runs every step on its particles and
    the chunks meet at spin-then-sleep barriers (kernels/sync.py), two per step (four with a
    rebuild) instead of two OpenMP fork/joins. The same arithmetic, chunks and summation order
    as advance, so the results are bitwise equal. sync: int64[SYNC_LEN], red: float64[8 nchunks]."""
    for q in range(sync.shape[0]):
        sync[q] = 0
    for t in prange(fbuf.shape[0]):
        team_steps(t, nsteps, x, v, omega, force, torque, radius, mass, inertia, mtype, flags, body_id,
                   nbr2, cnt2, ht2, hr2, x0, ctl, walls, wref, wmask, hwt, hwr, bounds, pp, gravity, dt, skin,
                   rolling, cohesion, fbuf, tbuf, sync, red)
    return sync[RESULT], sync[RESULT + 1]


@njit(cache=True, nogil=True)
def team_steps(t, nsteps, x, v, omega, force, torque, radius, mass, inertia, mtype, flags, body_id,
               nbr2, cnt2, ht2, hr2, x0, ctl, walls, wref, wmask, hwt, hwr, bounds, pp, gravity, dt, skin,
               rolling, cohesion, fbuf, tbuf, sync, red):  # pragma: no cover - compiled
    """Chunk t's share of advance_team. Chunk 0 alone moves the walls (after its finish pass,
    which does not read them) and rebuilds; both take the rebuild decision from the same data."""
    nt = fbuf.shape[0]
    if not join(sync, t, nt):
        if t == 0:  # the partners never started (fewer threads than chunks): run it all here
            k, status = advance_serial(nsteps, x, v, omega, force, torque, radius, mass, inertia, mtype,
                                       flags, body_id, nbr2, cnt2, ht2, hr2, x0, ctl, walls, wref, wmask, hwt,
                                       hwr, bounds, pp, gravity, dt, skin, rolling, cohesion, fbuf, tbuf)
            sync[RESULT], sync[RESULT + 1] = k, status
        return
    n = x.shape[0]
    half2 = 0.25 * skin * skin
    start = cycles()
    waited = 0
    red[8 * t] = 0.0
    if t == 0:
        red[0] = kick_drift_serial(x, v, omega, force, torque, mass, inertia, flags, x0[:n], dt)
        move_walls(walls, dt)
    b = 0
    for s in range(nsteps):
        b += 1
        waited += barrier(sync, t, nt, b)  # every drift and the walls' move done
        d2 = 0.0
        for u in range(nt):
            d2 = max(d2, red[8 * u])
        if d2 > half2 or wall_shift(walls, wref) > 0.5 * skin or ctl[C_REQUEST]:
            b += 1
            waited += barrier(sync, t, nt, b)  # both decided before the rebuild changes ctl and wref
            if t == 0:
                longest = rebuild_serial(x, radius, flags, body_id, nbr2, cnt2, ht2, hr2, x0, ctl, skin,
                                         walls, wref, wmask, hwt, hwr, bounds)
                sync[RESULT + 1] = 1 if longest > nbr2.shape[2] else 0
            b += 1
            waited += barrier(sync, t, nt, b)
            if sync[RESULT + 1] == 1:
                if t == 0:
                    sync[RESULT] = s
                sync[WAITED + 8 * t], sync[WAITED + 8 * t + 1] = waited, cycles() - start
                return
        p = ctl[C_PARITY]
        pair_chunk(t, x, v, omega, radius, mass, mtype, flags, nbr2[p, :n], cnt2[p, :n], ht2[p, :n],
                   hr2[p, :n], bounds, pp, dt, rolling, cohesion, walls, wmask[:n], hwt[:n], hwr[:n], force,
                   torque, fbuf, tbuf)
        b += 1
        waited += barrier(sync, t, nt, b)  # every force written
        more = s + 1 < nsteps
        red[8 * t] = finish_range(bounds[t], bounds[t + 1], x, v, omega, force, torque, mass, inertia, flags,
                                  fbuf, tbuf, bounds, gravity, dt, True, more, x0[:n])
        if t == 0 and more:
            move_walls(walls, dt)
    if t == 0:
        sync[RESULT] = nsteps
    sync[WAITED + 8 * t], sync[WAITED + 8 * t + 1] = waited, cycles() - start
