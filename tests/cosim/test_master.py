"""The master: events at the right step (issue 2, test e), multi-rate, library API, recorders."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import ScenarioError, SimulationError
from cosim.master import Cosimulation
from cosim.participant import Participant, Variable
from cosim.recorders import Hdf5Recorder, MemoryRecorder, read_series
from cosim.scenario import Scenario

PYPARTS = Path(__file__).resolve().parent / "pyparts.py"


def doubler(name: str, u0: float = 0.0, multiple: int = 1) -> dict:
    return {"name": name, "kind": "python", "source": f"{PYPARTS}:double", "step_multiple": multiple,
            "options": {"inputs": {"u": u0}, "outputs": {"y": 0.0}}}


def run(data: dict, tmp_path: Path) -> MemoryRecorder:
    rec = MemoryRecorder()
    Cosimulation.from_scenario(Scenario.model_validate(data), tmp_path, recorders=[rec]).run()
    return rec


def events_scenario(algorithm: str) -> dict:
    """    a (y = 2u, u unconnected, base 1) --a.y--> b (y = 2u)

    events: set a.u=3 @0.5, bias a.u+1 @0.8, reset a.u @1.0; bias a.y+10 @0.2, reset a.y @0.4
    """
    return {
        "name": "events", "stop_time": 1.2, "step_size": 0.1, "algorithm": algorithm,
        "participants": [doubler("a", u0=1.0), doubler("b")],
        "connections": [{"from": "a.y", "to": "b.u"}],
        "events": [
            {"time": 0.5, "variable": "a.u", "action": "set", "value": 3.0},
            {"time": 0.8, "variable": "a.u", "action": "bias", "value": 1.0},
            {"time": 1.0, "variable": "a.u", "action": "reset"},
            {"time": 0.2, "variable": "a.y", "action": "bias", "value": 10.0},
            {"time": 0.4, "variable": "a.y", "action": "reset"},
        ],
        "recording": {"variables": ["a.u", "a.y", "b.y"]},
    }


def test_events_act_at_their_step_with_osp_semantics(tmp_path):
    rec = run(events_scenario("jacobi"), tmp_path)
    np.testing.assert_allclose(rec.time, np.arange(13) * 0.1, atol=1e-12)
    # row t holds the input used in the step that ended at t, and the output after it
    np.testing.assert_array_equal(rec["a.u"], [1, 1, 1, 1, 1, 1, 3, 3, 3, 4, 4, 1, 1])
    # an event at t acts in the step from t: rows from t + dt show it; bias stacks on an override
    y_a = np.array([0, 2, 2, 12, 12, 2, 6, 6, 6, 8, 8, 2, 2])
    np.testing.assert_array_equal(rec["a.y"], y_a)
    # Jacobi: b sees a's output published at the start of its step (after that step's events)
    published_a = np.array([0, 2, 12, 12, 2, 2, 6, 6, 6, 8, 8, 2, 2])
    np.testing.assert_array_equal(rec["b.y"][1:], 2 * published_a[:-1])


def test_gauss_seidel_consumer_sees_the_same_step(tmp_path):
    rec = run(events_scenario("gauss-seidel"), tmp_path)
    np.testing.assert_array_equal(rec["b.y"][1:], 2 * rec["a.y"][1:])


def multi_rate_scenario(algorithm: str) -> dict:
    """    slow (clock, step_multiple 3) --slow.t--> fast (y = 2u), steps of 0.1 s to 1 s"""
    return {
        "name": f"rates_{algorithm}", "stop_time": 1.0, "step_size": 0.1, "algorithm": algorithm,
        "participants": [
            {"name": "slow", "kind": "python", "source": f"{PYPARTS}:clock", "step_multiple": 3,
             "options": {"inputs": {}, "outputs": {"t": 0.0, "calls": 0}}},
            doubler("fast"),
        ],
        "connections": [{"from": "slow.t", "to": "fast.u"}],
        "recording": {"variables": ["slow.t", "fast.y"]},
    }


def test_multi_rate_outputs_appear_when_the_macro_step_ends(tmp_path):
    rec = run(multi_rate_scenario("jacobi"), tmp_path)
    # the slow one steps 0->0.3, 0.3->0.6, 0.6->0.9 and, cut at stop_time, 0.9->1.0: no look-ahead,
    # held in between
    np.testing.assert_allclose(rec["slow.t"], [0, 0, 0, .3, .3, .3, .6, .6, .6, .9, 1.0], atol=1e-12)
    np.testing.assert_allclose(rec["fast.y"][1:], 2 * rec["slow.t"][:-1], atol=1e-12)


def test_library_api_reset_advance_outputs(msd_scenario, write_scenario):
    path = write_scenario(msd_scenario("jacobi", step=0.01, stop=2.0))
    sim = Cosimulation.from_file(path)
    first = sim.reset()
    assert first["mass1.x1"] == 1.0 and first["mass2.F_c"] == -20.0  # kc (x2 - x1) from the starts
    at_half = sim.advance(0.5)
    assert sim.time == pytest.approx(0.5) and sim.step_index == 50
    assert at_half["mass1.x1"] != 1.0
    sim.advance(1.0)
    sim.reset()
    assert sim.outputs() == first
    assert sim.advance(0.5) == at_half  # deterministic after a reset
    sim.set_value("mass1.F_c", 5.0)  # an action from outside, as an RL environment gives it
    sim.advance(0.6)
    assert sim.value("mass1.F_c") == 5.0
    with pytest.raises(SimulationError, match="no participant 'ghost'"):
        sim.set_value("ghost.u", 1.0)
    with pytest.raises(SimulationError, match=r"no variable 'Fc' on participant 'mass1' \(variables: m1, k1"):
        sim.set_value("mass1.Fc", 1.0)
    with pytest.raises(SimulationError, match="cannot step back: use reset"):
        sim.advance(0.3)
    with pytest.raises(SimulationError, match=r"goes past stop_time = 2 s; raise stop_time"):
        sim.advance(2.01)
    assert sim.advance(2.0)["mass1.x1"] != 1.0 and sim.done
    sim.close()


def test_step_before_reset_is_a_clear_error(msd_scenario, write_scenario):
    sim = Cosimulation.from_file(write_scenario(msd_scenario()))
    with pytest.raises(SimulationError, match=r"call reset\(\) before stepping"):
        sim.step()
    sim.close()


def test_hdf5_recorder_every_n_steps(msd_scenario, tmp_path):
    data = msd_scenario("jacobi", step=0.01, stop=2.0)
    data["recording"].update(every=10, format="hdf5")
    path = tmp_path / "series.h5"
    mem = MemoryRecorder()
    sim = Cosimulation.from_scenario(Scenario.model_validate(data), tmp_path,
                                     recorders=[Hdf5Recorder(path, flush_every=7), mem])
    sim.run()
    columns, table = read_series(path)
    assert columns[:3] == ["time", "mass1.x1", "mass1.v1"]
    assert table.shape == (21, 6)
    np.testing.assert_allclose(table[:, 0], np.arange(21) * 0.1, atol=1e-12)
    np.testing.assert_array_equal(table[:, 1], mem["mass1.x1"])


def test_real_time_pacing_is_not_faster_than_asked(msd_scenario, tmp_path):
    """A lower bound only (the pacing sleeps): 0.3 s of simulation at factor 2 takes >= 0.15 s."""
    data = msd_scenario("jacobi", step=0.01, stop=0.3)
    sim = Cosimulation.from_scenario(Scenario.model_validate(data), tmp_path)
    start = time.perf_counter()
    summary = sim.run(real_time_factor=2.0)
    assert time.perf_counter() - start >= 0.15
    assert summary.real_time_factor <= 2.0 + 1e-6 and summary.steps == 30


def test_set_on_a_connected_input_overrides_the_connection_until_reset(tmp_path):
    data = events_scenario("jacobi")
    data["events"] = [{"time": 0.5, "variable": "b.u", "action": "set", "value": 7.0},
                      {"time": 0.8, "variable": "b.u", "action": "reset"},
                      {"time": 1.0, "variable": "b.u", "action": "bias", "value": 1.0}]
    rec = run(data, tmp_path)
    # a.y = 2 from t = 0.1; b.y = 2 * a.y of the step before, but 2 * 7 in the steps 0.5 -> 0.8,
    # and 2 * (a.y + 1) from the step at 1.0 on
    np.testing.assert_array_equal(rec["b.y"], [0, 0, 4, 4, 4, 4, 14, 14, 14, 4, 4, 6, 6])


def test_the_scenario_seed_reaches_seed_parameters(tmp_path):
    data = {"name": "seeded", "stop_time": 0.2, "step_size": 0.1, "seed": 1234, "participants": [
        {"name": "a", "kind": "python", "source": f"{PYPARTS}:echo_seed",
         "options": {"inputs": {}, "outputs": {"y": 0}, "parameters": {"seed": 0}}},
        {"name": "b", "kind": "python", "source": f"{PYPARTS}:echo_seed", "parameters": {"seed": 5},
         "options": {"inputs": {}, "outputs": {"y": 0}, "parameters": {"seed": 0}}}],
        "recording": {"variables": ["a.y", "b.y"]}}
    rec = run(data, tmp_path)
    assert rec["a.y"][-1] == 1234 and rec["b.y"][-1] == 5


def test_snapshot_and_restore_branch_exactly(msd_scenario, write_scenario):
    data = msd_scenario("gauss-seidel", step=0.01, stop=2.0)
    data["events"] = [{"time": 0.7, "variable": "mass1.F_c", "action": "bias", "value": 1.5}]
    sim = Cosimulation.from_file(write_scenario(data))
    sim.reset()
    sim.advance(0.5)
    snap = sim.snapshot()
    at_half = sim.outputs()
    ahead = sim.advance(1.0)  # crosses the event at 0.7 s
    assert sim.restore(snap) == at_half and sim.time == pytest.approx(0.5)
    assert sim.advance(1.0) == ahead  # the event acts again, the same way, bit for bit
    sim.close()


def test_snapshot_needs_every_participant_to_save_state(tmp_path):
    scenario = Scenario.model_validate(
        {"name": "ns", "stop_time": 1.0, "step_size": 0.5,
         "participants": [{"name": "plain", "kind": "python", "source": "x:y"}]})
    sim = Cosimulation(scenario, {"plain": Tracked()})  # the default contract: no save_state
    sim.reset()
    with pytest.raises(SimulationError, match="participants plain cannot save their state"):
        sim.snapshot()


class Tracked(Participant):
    """Counts terminate calls; can fail its setup."""

    def __init__(self, fail_setup: bool = False):
        self.fail_setup, self.terminated = fail_setup, 0

    def variables(self):
        return [Variable("y", "output", start=0.0)]

    def setup(self, start_time, parameters):
        if self.fail_setup:
            raise SimulationError("cannot start")

    def set_inputs(self, values):
        pass

    def step(self, t, dt):
        pass

    def get_outputs(self):
        return {"y": 1.0}

    def terminate(self):
        self.terminated += 1


def two_tracked(fail_second: bool) -> tuple[Cosimulation, Tracked, Tracked]:
    scenario = Scenario.model_validate(
        {"name": "t", "stop_time": 1.0, "step_size": 0.5,
         "participants": [{"name": n, "kind": "python", "source": "x:y"} for n in ("a", "b")]})
    a, b = Tracked(), Tracked(fail_setup=fail_second)
    return Cosimulation(scenario, {"a": a, "b": b}), a, b


def test_close_terminates_every_participant_once():
    sim, a, b = two_tracked(fail_second=False)
    sim.close()  # never set up: remote proxies and the like still hold resources
    assert (a.terminated, b.terminated) == (1, 1)
    sim.run()  # run again after close: set up anew, terminated at the end
    sim.close()
    assert (a.terminated, b.terminated) == (2, 2)
    sim, a, b = two_tracked(fail_second=True)
    with pytest.raises(SimulationError, match="cannot start"):
        sim.run()
    assert (a.terminated, b.terminated) == (1, 1)  # a was set up before b failed: it is released too


def test_python_participant_from_an_importable_module(tmp_path, monkeypatch):
    (tmp_path / "cosim_test_glue_mod.py").write_text(
        "def offset(t, inputs):\n    return {'y': inputs['u'] + inputs['c']}\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    data = {"name": "mod", "stop_time": 0.3, "step_size": 0.1, "participants": [
        {"name": "g", "kind": "python", "source": "cosim_test_glue_mod:offset", "parameters": {"c": 0.5},
         "options": {"inputs": {"u": 1.0}, "outputs": {"y": 0.0}, "parameters": {"c": 0.0}}}],
        "events": [{"time": 0.1, "variable": "g.u", "action": "set", "value": 2}]}
    rec = run(data, tmp_path)
    np.testing.assert_array_equal(rec["g.y"], [0.0, 1.5, 2.5, 2.5])


def test_jacobi_sends_remote_steps_before_stepping_local_ones():
    calls: list[str] = []

    class Local(Tracked):
        def step(self, t, dt):
            calls.append(f"local.step@{t:g}")

    class Remote(Tracked):  # start_step sends, finish_step waits: like the zenoh proxy
        def start_step(self, t, dt):
            calls.append(f"remote.start@{t:g}")

        def finish_step(self):
            calls.append("remote.finish")

    scenario = Scenario.model_validate(
        {"name": "order", "stop_time": 0.5, "step_size": 0.5,
         "participants": [{"name": n, "kind": "python", "source": "x:y"} for n in ("loc", "rem")]})
    sim = Cosimulation(scenario, {"loc": Local(), "rem": Remote()})
    sim.run()
    assert calls == ["remote.start@0", "local.step@0", "remote.finish"]


def test_readme_library_example_runs():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    start = readme.index("```python", readme.index("**As a library**")) + len("```python")
    code = readme[start:readme.index("```", start)]
    scenario = Path(__file__).resolve().parents[2] / "scenarios" / "msd_jacobi.yaml"
    namespace: dict = {}
    exec(code.replace('"scenarios/msd_jacobi.yaml"', repr(str(scenario))), namespace)  # noqa: S102
    assert namespace["sim"].time == pytest.approx(0.5) and namespace["out"]["mass1.x1"] != 1.0


def test_multi_rate_under_gauss_seidel_publishes_at_the_end_of_the_macro_step(tmp_path):
    rec = run(multi_rate_scenario("gauss-seidel"), tmp_path)
    np.testing.assert_allclose(rec["slow.t"], [0, 0, 0, .3, .3, .3, .6, .6, .6, .9, 1.0], atol=1e-12)
    # Gauss-Seidel: the fast one sees the slow one's output of the same communication step
    np.testing.assert_allclose(rec["fast.y"][1:], 2 * rec["slow.t"][1:], atol=1e-12)


def test_from_file_with_overrides(msd_scenario, write_scenario):
    path = write_scenario(msd_scenario("jacobi", step=0.01, stop=2.0))
    sim = Cosimulation.from_file(path, overrides={"stop_time": 0.5, "algorithm": "gauss-seidel"})
    assert (sim.scenario.n_steps, sim.scenario.algorithm) == (50, "gauss-seidel")
    sim.close()
    with pytest.raises(ScenarioError, match=r"overrides: step_size: Input should be greater than 0"):
        Cosimulation.from_file(path, overrides={"step_size": -1.0})
    with pytest.raises(ScenarioError, match=r"overrides: step_size: .* not a whole number of steps"):
        Cosimulation.from_file(path, overrides={"stop_time": 0.505})
