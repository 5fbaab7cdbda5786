"""Array variables through the master: a gain and offset act on each value, events set an array
with a list and bias every value by one number (OSP semantics, as for scalars)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.errors import ScenarioError
from cosim.master import Cosimulation
from cosim.recorders import MemoryRecorder
from cosim.scenario import Scenario

PYPARTS = Path(__file__).resolve().parent / "pyparts.py"
DT, STEPS = 0.1, 10


def array_scenario(events: list[dict]) -> dict:
    """    src (a = [t, 2t, 3t]) --a, gain 2, offset 1--> sink (y = u)"""
    return {
        "name": "arrays", "stop_time": DT * STEPS, "step_size": DT,
        "participants": [
            {"name": "src", "kind": "python", "source": f"{PYPARTS}:ramp3",
             "options": {"inputs": {}, "outputs": {"a": [0.0, 0.0, 0.0]}}},
            {"name": "sink", "kind": "python", "source": f"{PYPARTS}:echo_array",
             "options": {"inputs": {"u": [0.0, 0.0, 0.0]}, "outputs": {"y": [0.0, 0.0, 0.0]}}},
        ],
        "connections": [{"from": "src.a", "to": "sink.u", "gain": 2.0, "offset": 1.0}],
        "events": events,
        "recording": {"variables": ["src.a", "sink.u", "sink.y"]},
    }


EVENTS = [
    {"time": 0.3, "variable": "src.a", "action": "bias", "value": 10.0},
    {"time": 0.5, "variable": "src.a", "action": "reset"},
    {"time": 0.7, "variable": "sink.u", "action": "set", "value": [7.0, 8.0, 9.0]},
    {"time": 0.9, "variable": "sink.u", "action": "reset"},
]


def test_gain_offset_and_events_act_on_every_value(tmp_path):
    rec = MemoryRecorder()
    scenario = Scenario.model_validate(array_scenario(EVENTS))
    Cosimulation.from_scenario(scenario, tmp_path, recorders=[rec]).run()
    t = np.arange(STEPS + 1) * DT
    np.testing.assert_allclose(rec.time, t, atol=1e-12)
    raw = np.outer(t, [1.0, 2.0, 3.0])
    published = raw.copy()  # what src publishes at the start of step k: the bias acts from 0.3 to 0.5
    published[3:5] += 10.0
    used = 2.0 * published[:-1] + 1.0  # the input of the step from t_k (Jacobi: the published value)
    used[7:9] = [7.0, 8.0, 9.0]  # the override from 0.7 to 0.9 replaces the scaled connection
    np.testing.assert_allclose(rec["sink.u"][1:], used, atol=1e-12)
    np.testing.assert_allclose(rec["sink.y"][1:], used, atol=1e-12)
    recorded_a = raw.copy()  # rows are written at the end of a step, before that time's events
    recorded_a[4:6] += 10.0
    np.testing.assert_allclose(rec["src.a"], recorded_a, atol=1e-12)


def test_a_set_of_the_wrong_size_or_a_list_bias_is_refused_naming_the_field(tmp_path):
    bad_set = array_scenario([{"time": 0.2, "variable": "sink.u", "action": "set", "value": [1.0, 2.0]}])
    with pytest.raises(ScenarioError) as err:
        Cosimulation.from_scenario(Scenario.model_validate(bad_set), tmp_path)
    assert "events[0].value" in str(err.value) and "array of 3 Real" in str(err.value)
    assert "2 values is not: set it with a list of 3" in str(err.value)
    with pytest.raises(ValueError, match=r"a bias must be a number \(one: an array"):
        Scenario.model_validate(array_scenario([{"time": 0.2, "variable": "src.a", "action": "bias",
                                                 "value": [1.0, 2.0, 3.0]}]))
