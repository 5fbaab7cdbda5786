"""The timing probe (dem/probe.py): turns, medians and the hysteresis margin, with a fake step loop
whose per-step time depends on the mode (so the decision is known)."""

from __future__ import annotations

import time
from types import SimpleNamespace

from dem.probe import PROBE_MARGIN, PROBE_ROUNDS, probe

KERNELS = {True: "parallel", False: "serial"}


def _sim(pin_now: bool = True, parallel=True) -> SimpleNamespace:
    return SimpleNamespace(team_pin=None, thread_team=True, nchunks=2, parallel=parallel, _auto_parallel=True,
                           _auto_pin=pin_now, _kern=None, probe_costs={}, _probed_at=0.0)


def _advance(sim: SimpleNamespace, step_s: dict, burst: list[int]):
    """A step loop taking step_s[(parallel, pinned)] per step; burst: call numbers that take 20x."""
    calls = [0]

    def advance(n: int) -> None:
        calls[0] += 1
        mode = (sim._kern == "parallel", sim._auto_pin)
        time.sleep(n * step_s[mode] * (20 if calls[0] in burst else 1))

    return advance


def test_probe_picks_the_faster_mode_and_counts_its_steps():
    sim = _sim(pin_now=True)
    done = probe(sim, 6, _advance(sim, {(True, True): 8e-3, (True, False): 4e-3}, []), KERNELS)
    assert (sim._auto_parallel, sim._auto_pin) == (True, False)
    assert done == 2 * (1 + 6)  # one warm step per mode, then PROBE_ROUNDS turns of 6 // 3 steps
    assert sim._kern == "parallel"
    assert 4e-3 <= sim.probe_costs[True, False] < sim.probe_costs[True, True]  # a sleep never undershoots


def test_one_burst_does_not_decide():
    """A neighbour's burst during one turn of the faster mode: the median of the turns ignores it
    (a single sample, as before session 6, would have picked the slower mode)."""
    sim = _sim(pin_now=True)
    # call order: warm pinned (1), pinned turn (2), warm unpinned (3), unpinned turn (4, the burst), ...
    probe(sim, 3 * PROBE_ROUNDS, _advance(sim, {(True, True): 8e-3, (True, False): 4e-3}, [4]), KERNELS)
    assert sim._auto_pin is False


def test_the_current_choice_stays_within_the_margin():
    slower = 1.0 + PROBE_MARGIN / 4  # the unpinned mode is faster by less than the margin
    for pin_now, expect in ((True, True), (False, False)):
        sim = _sim(pin_now=pin_now)
        step = {(True, True): 20e-3, (True, False): 20e-3 / slower}
        probe(sim, 6, _advance(sim, step, []), KERNELS)
        assert sim._auto_pin is expect  # pinned stays pinned; unpinned (the faster) stays too


def test_serial_is_a_mode_when_parallel_is_none():
    sim = _sim(parallel=None)
    step = {(False, True): 2e-3, (True, True): 8e-3, (True, False): 8e-3}
    probe(sim, 6, _advance(sim, step, []), KERNELS)
    assert sim._auto_parallel is False and sim._kern == "serial"
    assert set(sim.probe_costs) == {(False, True), (True, True), (True, False)}
