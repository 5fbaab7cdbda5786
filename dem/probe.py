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
PROBE_STEPS = 60  # steps per mode in a probe (at most a third of the call's)
PROBE_ROUNDS = 3  # the modes take turns this many times; each keeps its median
PROBE_MARGIN = 0.05  # another mode must be this much faster to replace the current choice


def probe(sim: Simulation, k: int, advance: Callable[[int], None], kernels: dict) -> int:
    """Time ~k steps of each mode (serial when sim.parallel is None; the team pinned and not when
    sim.team_pin is None) with ``advance``; keep the fastest. Returns the steps done.

    The modes take turns in PROBE_ROUNDS short runs (a neighbour's burst hits them alike) and
    each keeps its median per-step time; the current choice stays unless another mode is
    faster by PROBE_MARGIN (session 5's single 6-20-step sample once picked the slower mode).
    The per-step costs (s) are left in sim.probe_costs.
    """
    pins = (True, False) if sim.team_pin is None and sim.thread_team and sim.nchunks > 1 else (True,)
    modes = ([(False, True)] if sim.parallel is None else []) + [(True, pin) for pin in pins]
    par_now = sim._auto_parallel if sim.parallel is None else True
    current = (True, sim._auto_pin) if par_now else (False, True)  # before the turns change it
    per = max(1, k // PROBE_ROUNDS)
    times: dict[tuple[bool, bool], list[float]] = {m: [] for m in modes}
    done = 0
    for r in range(PROBE_ROUNDS):
        for par, pin in modes if r % 2 == 0 else modes[::-1]:
            sim._kern, sim._auto_pin = kernels[par], pin
            if r == 0:
                advance(1)  # compiled and warm before timing
                done += 1
            t0 = time.perf_counter()
            advance(per)
            times[par, pin].append((time.perf_counter() - t0) / per)
            done += per
    cost = {m: float(np.median(t)) for m, t in times.items()}
    best = min(cost, key=cost.get)
    if current in cost and cost[current] <= (1.0 + PROBE_MARGIN) * cost[best]:
        best = current  # hysteresis: not worth a switch
    sim._auto_parallel, sim._auto_pin = best
    sim.probe_costs = cost
    sim._kern = kernels[sim._auto_parallel if sim.parallel is None else bool(sim.parallel)]
    sim._probed_at = time.monotonic()
    return done
