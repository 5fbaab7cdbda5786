"""The Gauss-Seidel ``order:`` of a scenario: stepping order, and its validation.

    clock (outputs t at the end of its step) --clock.t--> dbl (y = 2 u)

Gauss-Seidel with order [clock, dbl]: dbl consumes clock's output of the same step, so at
the end of the step from t to t+dt, dbl.y = 2 (t + dt). With order [dbl, clock]: dbl is
stepped first and sees clock's output of the step before, dbl.y = 2 t, the Jacobi result.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.errors import ScenarioError
from cosim.master import Cosimulation
from cosim.recorders import MemoryRecorder
from cosim.salvage import problems_of_file
from cosim.scenario import load_scenario

PYPARTS = Path(__file__).resolve().parent / "pyparts.py"
DT = 0.1  # s


def _scenario(algorithm: str, order: list[str] | None) -> dict:
    data = {
        "name": "order", "stop_time": 1.0, "step_size": DT, "algorithm": algorithm,
        "participants": [
            {"name": "dbl", "kind": "python", "source": f"{PYPARTS}:double",
             "options": {"inputs": {"u": 0.0}, "outputs": {"y": 0.0}}},
            {"name": "clock", "kind": "python", "source": f"{PYPARTS}:clock",
             "options": {"inputs": {}, "outputs": {"t": 0.0, "calls": 0}}},
        ],
        "connections": [{"from": "clock.t", "to": "dbl.u"}],
        "recording": {"variables": ["clock.t", "dbl.y"]},
    }
    if order is not None:
        data["order"] = order
    return data


def _run(data: dict, write_scenario) -> MemoryRecorder:
    rec = MemoryRecorder()
    Cosimulation.from_file(write_scenario(data), recorders=[rec]).run()
    return rec


def test_order_decides_who_sees_the_same_steps_outputs(write_scenario):
    t_end = np.arange(1, 11) * DT  # end of each step
    first = _run(_scenario("gauss-seidel", ["clock", "dbl"]), write_scenario)
    np.testing.assert_allclose(first["clock.t"][1:], t_end, atol=1e-12)
    np.testing.assert_allclose(first["dbl.y"][1:], 2 * t_end, atol=1e-12)  # same step
    listed = _run(_scenario("gauss-seidel", None), write_scenario)  # as listed: dbl first
    np.testing.assert_allclose(listed["dbl.y"][1:], 2 * (t_end - DT), atol=1e-12)  # one step behind
    reversed_ = _run(_scenario("gauss-seidel", ["dbl", "clock"]), write_scenario)
    np.testing.assert_array_equal(reversed_["dbl.y"], listed["dbl.y"])
    jacobi = _run(_scenario("jacobi", ["clock", "dbl"]), write_scenario)  # Jacobi ignores the order
    np.testing.assert_array_equal(jacobi["dbl.y"], listed["dbl.y"])


def test_order_with_unknown_repeated_or_missing_names_is_refused(write_scenario):
    path = write_scenario(_scenario("gauss-seidel", ["clock", "clok", "clock"]))
    problems = pytest.raises(ScenarioError, load_scenario, path).value.problems
    text = [f"{p.field}: {p.message}" for p in problems]
    assert len(text) == 3, text
    assert text[0].startswith("order[1] (line")
    assert "no participant 'clok' (participants: dbl, clock)" in text[0]
    assert "did you mean 'clock'?" in text[0]
    assert text[1].startswith("order[2] (line") and "'clock' is already at order[0]" in text[1]
    assert text[2].startswith("order (line") and "participants missing from the order: dbl" in text[2]


def test_order_problems_are_reported_with_the_others(write_scenario):
    data = _scenario("gauss-seidel", ["clock", "dbl", "ghost"])
    data["participants"][0]["step_multiple"] = 0  # a broken participant: still a known name in the order
    found = [f"{p.field}: {p.message}" for p in problems_of_file(write_scenario(data))]
    assert any(f.startswith("participants[0].step_multiple") for f in found), found
    assert [f for f in found if f.startswith("order")] == [
        next(f for f in found if f.startswith("order[2]") and "no participant 'ghost'" in f)]
