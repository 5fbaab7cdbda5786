"""One thread or two for the PSM stepper (dem/kernels/psm_stepper.py): the team's work split and
the run-time choice between ``psm_run`` and ``psm_run_team``, which give bitwise equal results.

On a quiet machine two threads are faster; on a busy one a team member that loses its core
makes the other wait at every barrier. So, like dem.Simulation, the scene times both now and
then and keeps the faster (``threads=None``), unless told otherwise (``threads=1`` or ``2``).
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from dem.kernels import sync
from dem.kernels.psm_team import team_finish, team_prepare, team_steps
from dem.kernels.sync import SYNC_LEN

PROBE_EVERY_S = 30.0  # wall seconds between two timings of one thread against two
PROBE_MIN_STEPS = 40  # an advance shorter than this is not split for a timing
TEAM_SPLIT = 0.6  # fraction of the lattice columns owned by thread 0 (thread 1 also does the contacts)
_partner: ThreadPoolExecutor | None = None  # the team's second thread, started on first use


def psm_run_team(nsteps: int, f, b, p, e, table, g, damping_per_s, dt, counts, w) -> None:
    """``psm_stepper.psm_run`` on two threads: this one and a pooled partner, both in nogil
    compiled code, meeting at the stepper's barriers (no OpenMP region, so no OpenMP spinning)."""
    global _partner
    if _partner is None:
        _partner = ThreadPoolExecutor(max_workers=1, thread_name_prefix="psm-team")
    team_prepare(w)
    job = _partner.submit(team_steps, 1, nsteps, f, b, p, e, table, g, damping_per_s, dt, counts, w)
    team_steps(0, nsteps, f, b, p, e, table, g, damping_per_s, dt, counts, w)
    job.result()
    team_finish(counts, e, w)


def team_work(ny: int, pairs: np.ndarray, hist2: np.ndarray, mass: np.ndarray, inertia: np.ndarray,
              flags: np.ndarray, split: float = TEAM_SPLIT) -> tuple:
    """The stepper's work tuple (psm_stepper's docstring) for film spheres in columns of ny."""
    n = len(mass)
    moving = (flags & 1) == 0
    ncol = n // ny
    cut = min(max(int(round(split * ncol)), 1), ncol - 1) * ny
    bounds = np.array([0, cut, n], np.int64)
    lists, copies = [], []
    for t in range(2):
        own = (pairs >= bounds[t]) & (pairs < bounds[t + 1])
        sel = np.nonzero(own[:, 0] | own[:, 1])[0]
        lists.append(sel)
        copies.append(~own[sel, 0])  # the first sphere is the other thread's: use the copy
    width = max(len(s) for s in lists)
    tlist = np.zeros((2, width), np.int64)
    tuse2 = np.zeros((2, width), np.uint8)
    for t in range(2):
        tlist[t, :len(lists[t])] = lists[t]
        tuse2[t, :len(lists[t])] = copies[t]
    tlen = np.array([len(s) for s in lists], np.int64)
    nb = len(pairs)
    return (np.zeros((n, 3)), np.zeros((n, 3)), hist2, np.arange(nb, dtype=np.int64), np.zeros(nb, np.uint8),
            tlist, tuse2, tlen, bounds, np.zeros(SYNC_LEN, np.int64), np.zeros(16),
            np.where(moving, 1.0 / mass, 0.0), np.where(moving, 1.0 / inertia, 0.0))


class StepperChoice:
    """Which stepper ``PsmScene.advance`` calls: fixed (threads 1 or 2) or the faster of a timing."""

    def __init__(self, threads: int | None = None):
        if threads not in (None, 1, 2):
            raise ValueError(f"threads={threads!r}: 1, 2 or None (time both and keep the faster)")
        if threads == 2 and not sync.TEAM_SUPPORTED:
            raise ValueError("threads=2: the two-thread PSM stepper needs Linux on x86-64 (its barrier "
                             "uses that platform's futex and pause); use threads=1 or None")
        self.threads = threads
        self.team = threads == 2
        self.split = TEAM_SPLIT
        """Fraction of the lattice columns thread 0 owns; moved a column at a time towards
        balance when one thread waits at the barriers much longer than the other."""
        self._probed_at = -np.inf
        self.last_timing: dict[int, float] = {}
        """Seconds per step of one thread and of two at the last timing."""

    def run(self, steps: int, serial, args: tuple, team=psm_run_team) -> None:
        """Advance ``steps`` steps with ``serial(steps, *args)`` or ``team(steps, *args)``."""
        one_thread = (os.cpu_count() or 1) < 2 or not sync.TEAM_SUPPORTED
        if self.threads == 1 or (self.threads is None and one_thread):
            serial(steps, *args)
            return
        if self.threads == 2:
            team(steps, *args)
            return
        if steps >= PROBE_MIN_STEPS and time.monotonic() - self._probed_at > PROBE_EVERY_S:
            team(0, *args)  # compiled before it is timed
            k = steps // 2
            cost = {}
            for nthreads, fn, m in ((1, serial, k), (2, team, steps - k)):
                t0 = time.perf_counter()
                fn(m, *args)
                cost[nthreads] = (time.perf_counter() - t0) / m
            self.team = cost[2] < cost[1]
            self.last_timing = cost
            self._probed_at = time.monotonic()
            return
        (team if self.team else serial)(steps, *args)

    def balance(self, red: np.ndarray, ncol: int) -> bool:
        """After a team run (``red``: its per-thread results): shift the split by one column
        towards the thread that waited longer; True if it moved."""
        if red[2] != 1.0:
            return False
        red[2] = 0.0  # read once
        w0, w1 = red[3], red[11]
        if abs(w0 - w1) < 0.1 * max(w0, w1) or max(w0, w1) < 1e5:
            return False
        step = 1.0 / ncol
        new = self.split + step if w0 > w1 else self.split - step  # thread 0 waited: give it more
        new = min(max(new, 0.2), 0.9)
        moved = abs(new - self.split) > 1e-12
        self.split = new
        return moved
