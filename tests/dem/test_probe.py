"""The timing probe (dem/probe.py): turns, medians, the per-call cost weighed by the call's length
and the hysteresis margin, with a fake step loop whose times depend on the mode (so the right
decision is known)."""

from __future__ import annotations

import time
from types import SimpleNamespace

from dem.probe import PROBE_MARGIN, PROBE_ROUNDS, PROBE_STEPS, probe

KERNELS = {True: "parallel", False: "serial"}


def _sim(pin_now: bool = True, parallel=True) -> SimpleNamespace:
    return SimpleNamespace(team_pin=None, thread_team=True, nchunks=2, parallel=parallel, _auto_parallel=True,
                           _auto_pin=pin_now, _kern=None, probe_costs={}, _probed_at=0.0)


def _advance(sim: SimpleNamespace, step_s: dict, call_s: dict | None = None, burst: tuple = ()):
    """A step loop taking call_s[mode] per call plus step_s[mode] per step (mode: (parallel,
    pinned)); the calls numbered in ``burst`` take 20x."""
    calls = [0]

    def advance(n: int) -> None:
        calls[0] += 1
        mode = (sim._kern == "parallel", sim._auto_pin)
        t = (call_s or {}).get(mode, 0.0) + n * step_s[mode]
        time.sleep(t * (20 if calls[0] in burst else 1))

    return advance


def test_probe_picks_the_faster_mode_and_counts_its_steps():
    sim = _sim(pin_now=True)
    per = PROBE_STEPS // PROBE_ROUNDS
    done = probe(sim, 2000, _advance(sim, {(True, True): 4e-3, (True, False): 2e-3}), KERNELS)
    assert (sim._auto_parallel, sim._auto_pin) == (True, False)
    assert done == 2 * (1 + PROBE_ROUNDS * (per + 1))  # a warm step, then per turn 1 + per steps
    assert sim._kern == "parallel"
    assert 1.5e-3 < sim.probe_costs[True, False] < sim.probe_costs[True, True]


def test_too_short_a_call_is_not_probed():
    sim = _sim(pin_now=True)
    assert probe(sim, 20, _advance(sim, {(True, True): 1e-3, (True, False): 1e-3}), KERNELS) == 0
    assert sim._kern is None and sim.probe_costs == {}


def test_the_per_call_cost_is_weighed_by_the_call_length():
    """Pinned: 200 ms per call, 2 ms per step; unpinned: 4 ms per step. For calls of 2000 steps
    pinned is faster (2.1 against 4 ms per step), for calls of 60 steps unpinned (5.3 against 4);
    the raw 3-step turns of the short call (69 against 4 ms per step) are not what decides."""
    step = {(True, True): 2e-3, (True, False): 4e-3}
    call = {(True, True): 200e-3, (True, False): 0.0}
    long_, short = _sim(pin_now=False), _sim(pin_now=True)
    probe(long_, 2000, _advance(long_, step, call), KERNELS)
    probe(short, 60, _advance(short, step, call), KERNELS)
    assert long_._auto_pin is True
    assert short._auto_pin is False


def test_one_burst_does_not_decide():
    """A neighbour's burst during one turn of the faster mode: the medians of the turns ignore it
    (one sample, as before session 6, would have picked the slower mode)."""
    sim = _sim(pin_now=True)
    # calls: warm pinned (1), pinned 1-step + turn (2, 3), warm unpinned (4), unpinned 1-step (5), turn (6)
    probe(sim, 2000, _advance(sim, {(True, True): 4e-3, (True, False): 2e-3}, burst=(6,)), KERNELS)
    assert sim._auto_pin is False


def test_the_current_choice_stays_within_the_margin():
    slower = 1.0 + PROBE_MARGIN / 4  # the unpinned mode is faster by less than the margin
    for pin_now in (True, False):
        sim = _sim(pin_now=pin_now)
        probe(sim, 2000, _advance(sim, {(True, True): 10e-3, (True, False): 10e-3 / slower}), KERNELS)
        assert sim._auto_pin is pin_now


def test_serial_is_a_mode_when_parallel_is_none():
    sim = _sim(parallel=None)
    step = {(False, True): 1e-3, (True, True): 4e-3, (True, False): 4e-3}
    probe(sim, 2000, _advance(sim, step), KERNELS)
    assert sim._auto_parallel is False and sim._kern == "serial"
    assert set(sim.probe_costs) == {(False, True), (True, True), (True, False)}
