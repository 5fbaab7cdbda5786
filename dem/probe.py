"""The timing probe of Simulation.step: serial or parallel kernels, the thread team pinned or not.

Every mode gives bitwise the same results (same chunks, same summation order), so the probe
only times them on the running simulation and keeps the fastest. On a shared machine a busy
core makes every parallel region wait for a descheduled thread, and pinning wins on a quiet
machine but loses among busy normal-priority processes (kernels/PERFORMANCE.md, session 5).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from dem.simulation import Simulation

PROBE_EVERY_S = 30.0  # wall-clock seconds between timing probes
PROBE_STEPS = 60  # steps per mode in a probe at most (and at most half the call's in all)
PROBE_ROUNDS = 3  # the modes take turns this many times; each keeps its median
PROBE_MARGIN = 0.05  # another mode must be this much faster to replace the current choice


def probe(sim: Simulation, n: int, advance: Callable[[int], None], kernels: dict) -> int:
    """Time each mode (serial when sim.parallel is None; the team pinned and not when
    sim.team_pin is None) with ``advance`` during the first half of a call of n steps, at most
    PROBE_STEPS per mode; keep the fastest for calls of n steps. Returns the steps done (0: n
    too short to time; nothing changes).

    The modes take turns in PROBE_ROUNDS short runs (a neighbour's burst hits them alike); in
    each turn a 1-step call and a ``per``-step call split the mode's time into a cost per call
    (a team's join, pinning, a migration) and a cost per step, and each mode is scored by the
    medians as per_step + per_call / n: a turn is much shorter than the call it decides for, so
    its raw time would weigh the per-call cost too much (with 20-step turns the probe picked
    unpinned in 8 of 10 trials where 300-step runs favoured pinned in 9; PERFORMANCE.md, s. 6).
    The current choice stays unless another mode is faster by PROBE_MARGIN. The scores (s per
    step) are left in sim.probe_costs.
    """
    pins = (True, False) if sim.team_pin is None and sim.thread_team and sim.nchunks > 1 else (True,)
    modes = ([(False, True)] if sim.parallel is None else []) + [(True, pin) for pin in pins]
    par_now = sim._auto_parallel if sim.parallel is None else True
    current = (True, sim._auto_pin) if par_now else (False, True)  # before the turns change it
    per = min(PROBE_STEPS // PROBE_ROUNDS, (n // 2 // len(modes) - 1) // PROBE_ROUNDS - 1)
    if per < 2:
        return 0
    step_s: dict[tuple[bool, bool], list[float]] = {m: [] for m in modes}
    call_s: dict[tuple[bool, bool], list[float]] = {m: [] for m in modes}
    done = 0
    for r in range(PROBE_ROUNDS):
        for par, pin in modes if r % 2 == 0 else modes[::-1]:
            sim._kern, sim._auto_pin = kernels[par], pin
            if r == 0:
                advance(1)  # compiled and warm before timing
                done += 1
            t0 = time.perf_counter()
            advance(1)
            t1 = time.perf_counter()
            advance(per)
            one, turn = t1 - t0, time.perf_counter() - t1
            step_s[par, pin].append((turn - one) / (per - 1))
            call_s[par, pin].append((per * one - turn) / (per - 1))
            done += per + 1
    cost = {m: max(float(np.median(step_s[m])), 0.0) + max(float(np.median(call_s[m])), 0.0) / n
            for m in modes}
    best = min(cost, key=cost.get)
    if current in cost and cost[current] <= (1.0 + PROBE_MARGIN) * cost[best]:
        best = current  # hysteresis: not worth a switch
    sim._auto_parallel, sim._auto_pin = best
    sim.probe_costs = cost
    sim._kern = kernels[sim._auto_parallel if sim.parallel is None else bool(sim.parallel)]
    sim._probed_at = time.monotonic()
    return done
