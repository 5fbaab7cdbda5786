"""The step loop in compiled code, for simulations without Python-side geometries or interactions
other than compiled clumps (kernels/clumps.py: their ``pack``; an empty pack has no bodies).

Control array ``ctl`` (int64): [parity of the double buffers, rebuild count, longest row of the
last build, rebuild requested]. Status returned with the number of steps done: 0 done,
1 a neighbour row overflowed (the caller grows K, rebuilds and finishes that step).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from dem.kernels.balance import MODEL, learn, load_model, plan, save_model, stamp
from dem.kernels.clumps import bodies_range, clumps_step, clumps_step_serial
from dem.kernels.forces import (
    W_P,
    W_R,
    finish_forces,
    finish_forces_serial,
    finish_range,
    half_kicks,
    pair_chunk,
    pair_forces,
    pair_forces_serial,
    wall_candidates,
    wall_candidates_range,
    wall_candidates_serial,
    wall_shift,
)
from dem.kernels.integrate import kick_drift, kick_drift_range, kick_drift_serial, move_walls
from dem.kernels.neighbours import (
    bin_into,
    bin_particles,
    build_range,
    build_rows,
    build_rows_serial,
    chunk_bounds,
)
from dem.kernels.sync import PIN_AT, RESULT, SPIN_AT, WAITED, affinity, barrier, cycles, join, pin
from dem.kernels.variants import serial_copy

C_PARITY, C_NBUILD, C_LONGEST, C_REQUEST = 0, 1, 2, 3
# advance_team's trace columns: TSC stamps of a step (arrival at / leaving the barrier after the
# drift, start of the pair pass (after a rebuild), arrival at / leaving the barrier after the
# forces, end of the finish pass) and the futex sleeps of the step
T_ARRIVE1, T_LEAVE1, T_PAIR, T_ARRIVE2, T_LEAVE2, T_END, T_SLEEPS = 0, 1, 2, 3, 4, 5, 6
TRACE_WIDTH = 8
NO_TRACE = np.zeros((0, 0, TRACE_WIDTH), dtype=np.int64)


@njit(cache=True, nogil=True)
def rebuild(x, radius, flags, body_id, nbr2, cnt2, ht2, hr2, tm2, x0, ctl, skin, walls, wref, wmask,
            hwt, hwr, bounds):  # pragma: no cover - compiled
    """Bin, fill the other buffer's rows carrying history over, swap, mark the walls near each
    particle, cut the chunks (bounds); returns the longest row."""
    n = x.shape[0]
    _, _, dims, start, order, cell_of = bin_particles(x, cell_size(radius, skin), 8 * n + 1000)
    old = ctl[C_PARITY]
    new = 1 - old
    longest = build_rows(x, radius, flags, body_id, skin, dims, start, order, cell_of,
                         nbr2[old, :n], cnt2[old, :n], ht2[old, :n], hr2[old, :n], tm2[old, :n],
                         nbr2[new, :n], cnt2[new, :n], ht2[new, :n], hr2[new, :n], tm2[new, :n])
    wall_candidates(x, radius, walls, skin, wmask[:n], hwt[:n], hwr[:n])
    x0[:n] = x
    return swap_lists(longest, x0, radius, nbr2, cnt2, ctl, walls, wref, bounds)


@njit(cache=True, nogil=True)
def cell_size(radius, skin):  # pragma: no cover - compiled
    """The linked cells' size: the largest pair cut-off (m)."""
    rmax = 0.0
    for i in range(radius.shape[0]):
        rmax = max(rmax, radius[i])
    return 2.0 * rmax + skin


@njit(cache=True, nogil=True)
def swap_lists(longest, x0, radius, nbr2, cnt2, ctl, walls, wref, bounds):  # pragma: no cover - compiled
    """After the rows are built: make the new buffer current (unless a row overflowed: then the
    old stays), cut the chunks and note the walls' positions; returns longest."""
    n = radius.shape[0]
    ctl[C_LONGEST] = longest
    if longest > nbr2.shape[2]:
        return longest  # the new rows are truncated: keep the old buffer current
    new = 1 - ctl[C_PARITY]
    ctl[C_PARITY] = new
    ctl[C_NBUILD] += 1
    ctl[C_REQUEST] = 0
    chunk_bounds(x0[:n], radius, nbr2[new, :n], cnt2[new, :n], bounds)
    for w in range(walls.shape[0]):
        for d in range(3):
            wref[w, d] = walls[w, W_P + d]
        wref[w, 3] = walls[w, W_R]
    return longest


@njit(cache=True, nogil=True)
def advance(nsteps, x, v, omega, force, torque, radius, mass, inertia, mtype, flags, body_id,
            nbr2, cnt2, ht2, hr2, tm2, x0, ctl, walls, wref, wmask, hwt, hwr, bounds, pp, gravity, dt,
            skin, rolling, cohesion, fbuf, tbuf, pack):  # pragma: no cover - compiled
    """Run up to nsteps velocity-Verlet steps; returns (steps completed, status). pack: the
    compiled clumps (kernels/clumps.py), updated after each closing half kick."""
    n = x.shape[0]
    half2 = 0.25 * skin * skin
    bodies = pack[0].shape[0] > 0
    hm, hw = half_kicks(mass, inertia, dt)
    d2 = kick_drift(x, v, omega, force, torque, mass, inertia, flags, x0[:n], dt)
    for s in range(nsteps):
        move_walls(walls, dt)  # walls at t + dt too, before the forces
        moved = d2 > half2 or wall_shift(walls, wref) > 0.5 * skin
        if (moved or ctl[C_REQUEST]) and rebuild(x, radius, flags, body_id, nbr2, cnt2, ht2, hr2, tm2, x0,
                                                 ctl, skin, walls, wref, wmask, hwt, hwr,
                                                 bounds) > nbr2.shape[2]:
            return s, 1
        p = ctl[C_PARITY]
        pair_forces(x, v, omega, radius, mass, mtype, flags, nbr2[p, :n], cnt2[p, :n], ht2[p, :n],
                    hr2[p, :n], tm2[p, :n], bounds, pp, dt, rolling, cohesion, walls, wmask[:n], hwt[:n],
                    hwr[:n], force, torque, fbuf, tbuf)
        more = s + 1 < nsteps
        # the closing half kick, and (but after the last step) the next step's kick and drift
        d2 = finish_forces(x, v, omega, force, torque, mass, hm, hw, flags, fbuf, tbuf, bounds, gravity, dt,
                           True, more and not bodies, x0[:n])
        if bodies:
            clumps_step(pack, x, v, omega, force, torque, mass, gravity, dt)
            if more:
                d2 = kick_drift(x, v, omega, force, torque, mass, inertia, flags, x0[:n], dt)
    return nsteps, 0


rebuild_serial = serial_copy(rebuild, {"build_rows": build_rows_serial,
                                       "wall_candidates": wall_candidates_serial})
advance_serial = serial_copy(advance, {"kick_drift": kick_drift_serial, "rebuild": rebuild_serial,
                                       "pair_forces": pair_forces_serial,
                                       "finish_forces": finish_forces_serial,
                                       "clumps_step": clumps_step_serial})


@njit(parallel=True, cache=True, nogil=True)
def advance_team(nsteps, x, v, omega, force, torque, radius, mass, inertia, mtype, flags, body_id,
                 nbr2, cnt2, ht2, hr2, tm2, x0, ctl, walls, wref, wmask, hwt, hwr, bounds, pp, gravity,
                 dt, skin, rolling, cohesion, fbuf, tbuf, pack, sync, red, trace):  # pragma: no cover
    """advance in ONE parallel region: chunk t of the prange runs every step on its particles and
    the chunks meet at spin-then-sleep barriers (kernels/sync.py), two per step (two more with
    clumps, four more on a rebuild step) instead of two OpenMP fork/joins. The same arithmetic,
    chunks and summation order as advance, so the results are bitwise equal.
    sync: int64[SYNC_LEN] (its spin budget sync[SPIN_AT] is kept), red: float64[8 nchunks],
    trace: int64[nchunks, steps, TRACE_WIDTH] TSC stamps of the first steps (team_steps), or a
    zero-length array (no stamps)."""
    for q in range(sync.shape[0]):
        if q != SPIN_AT and q != PIN_AT:
            sync[q] = 0
    n = x.shape[0]
    # the rebuild's shared cell grid: chunk 0 bins, every chunk builds its own rows from it
    grid = (np.empty(8 * n + 1001, dtype=np.int64), np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64),
            np.empty(3, dtype=np.int64))
    hm, hw = half_kicks(mass, inertia, dt)
    for t in prange(fbuf.shape[0]):
        team_steps(t, nsteps, x, v, omega, force, torque, radius, mass, inertia, mtype, flags, body_id,
                   nbr2, cnt2, ht2, hr2, tm2, x0, ctl, walls, wref, wmask, hwt, hwr, bounds, pp, gravity, dt,
                   skin, rolling, cohesion, fbuf, tbuf, pack, sync, red, grid, hm, hw, trace)
    return sync[RESULT], sync[RESULT + 1]


@njit(cache=True, nogil=True)
def team_steps(t, nsteps, x, v, omega, force, torque, radius, mass, inertia, mtype, flags, body_id,
               nbr2, cnt2, ht2, hr2, tm2, x0, ctl, walls, wref, wmask, hwt, hwr, bounds, pp, gravity, dt,
               skin, rolling, cohesion, fbuf, tbuf, pack, sync, red, grid, hm, hw, trace):  # pragma: no cover
    """Chunk t's share of advance_team. Chunk 0 alone moves the walls (after its finish pass,
    which does not read them); the chunks take the rebuild decision from the same data.
    trace[t, s] (while s < trace.shape[1]): TSC stamps T_* of step s and its futex sleeps."""
    nt = fbuf.shape[0]
    nb = pack[0].shape[0]
    started = pack[11][0]  # read before the first barrier: chunk 0 sets it after its first update
    if not join(sync, t, nt):
        if t == 0:  # the partners never started (fewer threads than chunks): run it all here
            k, status = advance_serial(nsteps, x, v, omega, force, torque, radius, mass, inertia, mtype,
                                       flags, body_id, nbr2, cnt2, ht2, hr2, tm2, x0, ctl, walls, wref, wmask,
                                       hwt, hwr, bounds, pp, gravity, dt, skin, rolling, cohesion, fbuf, tbuf,
                                       pack)
            sync[RESULT], sync[RESULT + 1] = k, status
        return
    saved = np.zeros(16, dtype=np.int64)
    pinned = sync[PIN_AT] >= 0 and pin(t, nt, saved)  # < 0: the caller asked for no pinning
    n = x.shape[0]
    half2 = 0.25 * skin * skin
    start = cycles()
    waited = 0
    red[8 * t] = 0.0
    if t == 0:
        red[0] = kick_drift_serial(x, v, omega, force, torque, mass, inertia, flags, x0[:n], dt)
        move_walls(walls, dt)
    b = 0
    ntr = trace.shape[1] if trace.shape[0] > t else 0
    bal = nt == 2 and nb == 0  # the finish pass split by measured cost (kernels/balance.py)
    model = np.empty(MODEL)
    load_model(red, model)
    e, f, b1 = 0, bounds[1], bounds[1]
    for s in range(nsteps):
        tr = s < ntr
        if bal and s > 0:
            stamp(red, t, (s - 1) & 1, 2, cycles())
        if tr:
            trace[t, s, T_ARRIVE1] = cycles()
            trace[t, s, T_SLEEPS] = sync[WAITED + 8 * t + 2]
        b += 1
        waited += barrier(sync, t, nt, b)  # every drift and the walls' move done
        if tr:
            trace[t, s, T_LEAVE1] = cycles()
        if bal and s > 0:
            learn(model, red, (s - 1) & 1, e, f, b1, n)
        d2 = 0.0
        for u in range(nt):
            d2 = max(d2, red[8 * u])
        if d2 > half2 or wall_shift(walls, wref) > 0.5 * skin or ctl[C_REQUEST]:
            b, w = team_rebuild(t, nt, b, x, radius, flags, body_id, nbr2, cnt2, ht2, hr2, tm2, x0, ctl, skin,
                                walls, wref, wmask, hwt, hwr, bounds, sync, red, grid)
            waited += w
            if sync[RESULT + 1] == 1:
                if t == 0:
                    sync[RESULT] = s
                sync[WAITED + 8 * t], sync[WAITED + 8 * t + 1] = waited, cycles() - start
                if pinned:
                    affinity(203, saved)
                return
        if bal:
            b1 = bounds[1]
            e, f = plan(model, b1, n)
        more = s + 1 < nsteps
        b, w = team_forces(t, nt, b, s, more, bal, e, f, tr, nb, x, v, omega, force, torque, radius, mass,
                           mtype, flags, nbr2, cnt2, ht2, hr2, tm2, x0, ctl, walls, wmask, hwt, hwr, bounds,
                           pp, gravity, dt, rolling, cohesion, fbuf, tbuf, sync, red, hm, hw, trace)
        waited += w
        if nb > 0:
            b, w = team_clumps(t, nt, b, s, more, started, pack, x, v, omega, force, torque, mass, inertia,
                               flags, x0, gravity, dt, bounds, sync, red)
            waited += w
        if t == 0 and more:
            move_walls(walls, dt)
        if tr:
            trace[t, s, T_END] = cycles()
            trace[t, s, T_SLEEPS] = sync[WAITED + 8 * t + 2] - trace[t, s, T_SLEEPS]
    if bal and t == 0 and nsteps > 0:
        save_model(red, model)
    if t == 0:
        sync[RESULT] = nsteps
    sync[WAITED + 8 * t], sync[WAITED + 8 * t + 1] = waited, cycles() - start
    if pinned:
        affinity(203, saved)


@njit(cache=True, nogil=True)
def team_forces(t, nt, b, s, more, bal, e, f, tr, nb, x, v, omega, force, torque, radius, mass, mtype, flags,
                nbr2, cnt2, ht2, hr2, tm2, x0, ctl, walls, wmask, hwt, hwr, bounds, pp, gravity, dt, rolling,
                cohesion, fbuf, tbuf, sync, red, hm, hw, trace):  # pragma: no cover - compiled
    """Step s of chunk t in team_steps: its pair pass, the barrier after the forces and its part
    of the finish pass (bal: chunk 0 pre-finishes 0..e-1 before the barrier, then e..f-1, chunk
    1 f..n-1; else each its own chunk). Returns the barrier count and the cycles waited."""
    n = x.shape[0]
    p = ctl[C_PARITY]
    c0 = cycles()
    if tr:
        trace[t, s, T_PAIR] = c0
    pair_chunk(t, x, v, omega, radius, mass, mtype, flags, nbr2[p, :n], cnt2[p, :n], ht2[p, :n],
               hr2[p, :n], tm2[p, :n], bounds, pp, dt, rolling, cohesion, walls, wmask[:n], hwt[:n],
               hwr[:n], force, torque, fbuf, tbuf)
    c1 = cycles()
    d2 = 0.0
    if bal:
        stamp(red, t, s & 1, 0, c1 - c0)
        if t == 0 and e > 0:  # chunk 0's particles are final: finish some while chunk 1 pairs
            d2 = finish_range(0, e, x, v, omega, force, torque, mass, hm, hw, flags, fbuf, tbuf, bounds,
                              gravity, dt, True, more, x0[:n])
            stamp(red, 0, s & 1, 1, cycles() - c1)
    if tr:
        trace[t, s, T_ARRIVE2] = cycles()
    waited = barrier(sync, t, nt, b + 1)  # every force written
    c2 = cycles()
    if tr:
        trace[t, s, T_LEAVE2] = c2
    lo, hi = bounds[t], bounds[t + 1]
    if bal:
        lo, hi = (e, f) if t == 0 else (f, n)
    d2 = max(d2, finish_range(lo, hi, x, v, omega, force, torque, mass, hm, hw, flags, fbuf, tbuf, bounds,
                              gravity, dt, True, more and nb == 0, x0[:n]))
    if bal and t == 1:
        stamp(red, 1, s & 1, 1, cycles() - c2)
    red[8 * t] = d2
    return b + 1, waited


@njit(cache=True, nogil=True)
def team_clumps(t, nt, b, s, more, started, pack, x, v, omega, force, torque, mass, inertia, flags, x0,
                gravity, dt, bounds, sync, red):  # pragma: no cover - compiled
    """The clumps' body update of step s in the team (each chunk a share of the bodies, between two
    barriers), then chunk t's next kick and drift. Returns the barrier count and the cycles waited."""
    n = x.shape[0]
    nb = pack[0].shape[0]
    lo, hi = bounds[t], bounds[t + 1]
    waited = barrier(sync, t, nt, b + 1)  # every member's force final and kicked
    hk = dt if started or s > 0 else 0.5 * dt  # leapfrog, as clumps_step
    bodies_range(nb * t // nt, nb * (t + 1) // nt, pack, x, v, omega, force, torque, mass, gravity, hk, dt)
    if t == 0:
        pack[11][0] = 1
    waited += barrier(sync, t, nt, b + 2)  # every member placed
    if more:
        red[8 * t] = kick_drift_range(lo, hi, x, v, omega, force, torque, mass, inertia, flags, x0[:n], dt)
    return b + 2, waited


@njit(cache=True, nogil=True)
def team_rebuild(t, nt, b, x, radius, flags, body_id, nbr2, cnt2, ht2, hr2, tm2, x0, ctl, skin, walls, wref,
                 wmask, hwt, hwr, bounds, sync, red, grid):  # pragma: no cover - compiled
    """rebuild inside the team: chunk 0 bins, each chunk builds the rows (and wall candidates) of
    its own particles, chunk 0 swaps the lists and recuts the chunks; four barriers. The rows
    are those of rebuild (per-row arithmetic), so the results stay bitwise equal. Returns the
    barrier count and the cycles waited; sync[RESULT + 1] = 1 if a row overflowed."""
    n = x.shape[0]
    start, order, cell_of, dims = grid
    waited = barrier(sync, t, nt, b + 1)  # both decided before the rebuild changes ctl and wref
    if t == 0:
        _, _, d3, _ = bin_into(x, cell_size(radius, skin), start, order, cell_of)
        dims[:] = d3
    waited += barrier(sync, t, nt, b + 2)  # the grid is there
    old = ctl[C_PARITY]
    new = 1 - old
    lo, hi = bounds[t], bounds[t + 1]
    red[8 * t + 1] = build_range(lo, hi, x, radius, flags, body_id, skin, dims, start, order, cell_of,
                                 nbr2[old, :n], cnt2[old, :n], ht2[old, :n], hr2[old, :n], tm2[old, :n],
                                 nbr2[new, :n], cnt2[new, :n], ht2[new, :n], hr2[new, :n], tm2[new, :n])
    wall_candidates_range(lo, hi, x, radius, walls, skin, wmask[:n], hwt[:n], hwr[:n])
    x0[lo:hi] = x[lo:hi]
    waited += barrier(sync, t, nt, b + 3)  # every row built
    if t == 0:
        longest = 0
        for u in range(nt):
            longest = max(longest, int(red[8 * u + 1]))
        swap_lists(longest, x0, radius, nbr2, cnt2, ctl, walls, wref, bounds)
        sync[RESULT + 1] = 1 if longest > nbr2.shape[2] else 0
    waited += barrier(sync, t, nt, b + 4)  # lists swapped, chunks recut
    return b + 4, waited
