"""The PSM stepper as a team of two threads: ``psm_stepper.psm_run``'s arithmetic, split.

The team: thread t owns the film spheres bounds[t] <= a < bounds[t + 1] (whole lattice
columns), integrates them and computes every bond that touches them (a bond between the two
threads' spheres is computed by both, each with its own copy of its history, so neither reads
what the other writes); thread 1 also moves the parcels and effectors and computes their
contacts, into a separate force buffer (cforce) that each thread adds to its own spheres. The
threads meet at two spin-then-yield barriers per step (dem/kernels/sync.py). Every sphere gets
the same contributions in the same order as on one thread, so both give bitwise equal results.
"""

from __future__ import annotations

import numba as nb

from dem.kernels.bonds_psm import SKIN_M, place_meshes
from dem.kernels.psm_stepper import (
    bodies_first_half,
    bodies_second_half,
    contacts,
    film_bonds,
    finish_kick,
    kick_drift,
    psm_run,
    refresh_candidates,
    step_travel,
)
from dem.kernels.sync import barrier, join

CONTACT_THREAD = 1  # the team member that moves the bodies and computes their contacts


@nb.njit(cache=True, nogil=True)
def team_prepare(w):
    """Before a team run: clear the barrier counters and results, and start the bond-history
    copies equal to the histories they copy."""
    hist2, tlist, tuse2, tlen, sync, red = w[2], w[5], w[6], w[7], w[9], w[10]
    for q in range(sync.shape[0]):
        sync[q] = 0
    for q in range(red.shape[0]):
        red[q] = 0.0
    for t in range(2):
        for k in range(tlen[t]):
            if tuse2[t, k]:
                bb = tlist[t, k]
                for m in range(hist2.shape[2]):
                    hist2[1, bb, m] = hist2[0, bb, m]


@nb.njit(cache=True, nogil=True)
def team_finish(counts, e, w):
    """After a team run: the bonds broken, and the space-frame meshes."""
    red = w[10]
    counts[0] += int(red[1] + red[9])
    place_meshes(e[0][0], e[0][1], e[1], e[3], e[7], e[8])


@nb.njit(cache=True, nogil=True)
def team_steps(t, nsteps, f, b, p, e, table, g, damping_per_s, dt, counts, w):
    """Thread t's share of a team run (dem.scenes.psm_threads.psm_run_team calls it on two
    threads, between ``team_prepare`` and ``team_finish``). With no partner within
    sync.JOIN_CYCLES, thread 0 runs ``psm_run`` alone."""
    x, v, omega, radius, mass, inertia, mtype, flags, force, torque = f
    tlist, tuse2, tlen, bounds, sync, red = w[5], w[6], w[7], w[8], w[9], w[10]
    if not join(sync, t, 2):
        if t == 0:  # the partner never started (one thread only): run it all here
            psm_run(nsteps, f, b, p, e, table, g, damping_per_s, dt, counts, w)
        return
    lo, hi = bounds[t], bounds[t + 1]
    blist, use2 = tlist[t, :tlen[t]], tuse2[t, :tlen[t]]
    bar = 0
    travel = 0.0
    nbr = 0
    waited = 0
    for step in range(nsteps):
        red[8 * t] = kick_drift(lo, hi, f, dt, w)
        if t == CONTACT_THREAD:
            bodies_first_half(p, e, dt)
        bar += 1
        waited += barrier(sync, t, 2, bar)  # every sphere and body moved
        if t == CONTACT_THREAD:
            travel += step_travel(max(red[0], red[8]), p, e, dt)
            if step == 0 or travel > SKIN_M:
                refresh_candidates(f, p, e, SKIN_M, w)
                travel = 0.0
            contacts(f, p, e, table, g, dt, counts, w)
        nbr += film_bonds(lo, hi, f, b, blist, use2, dt, w)
        bar += 1
        waited += barrier(sync, t, 2, bar)  # every force known (the contact buffer too)
        finish_kick(lo, hi, f, g, damping_per_s, dt, w)
        if t == CONTACT_THREAD:
            bodies_second_half(p, dt)
    red[8 * t + 1] = nbr
    red[8 * t + 3] = waited  # TSC cycles spent waiting for the partner: the load imbalance
    if t == 0:
        red[2] = 1.0  # ran as a team
