"""The agent participant: a trained policy in a co-simulation (observation inputs, action outputs).

    unit (python: fmu.actuator, relative moves)  --P_x, P_y, P_z, P_tx, P_ty, P_tz-->  agent (sub_agent_1)
         ^                                                                               |
         +--------------------------- r_slide, r_tilt, r_lift ---------------------------+
    Gauss-Seidel, agent first; both step every 10 x 50 ms = 0.5 s (the sub-task's step).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.algos.a2c_er import A2CERAgent
from agents.envs.psm_subtask import START_M
from agents.policy import load_policy
from cosim.errors import ParticipantError, ScenarioError
from cosim.master import Cosimulation
from cosim.participant import Participant, Variable
from cosim.participants.agent import AgentParticipant
from fmu.actuator import ActuatorUnit, Geometry, Limits

ROOT = Path(__file__).resolve().parents[2]
SUB1 = ROOT / "agents" / "pretrained" / "sub_agent_1"
TARGET = (1.2, 0.1, 1.02)


class UnitParticipant(Participant):
    """Unit 1 of the sub-task, taking relative moves; also publishes a fixed target."""

    def __init__(self, target=TARGET):
        self.name = "unit"
        self.target = [float(v) for v in target]
        self.geometry = Geometry().with_origin_at(START_M[1], 0.0)
        self.cmd = [0.0, 0.0, 0.0]

    def variables(self):
        outs = [Variable(n, "output") for n in ("P_x", "P_y", "P_z", "P_tx", "P_ty", "P_tz")]
        return outs + [Variable(n, "input", start=0.0) for n in ("r_slide", "r_tilt", "r_lift")]

    def setup(self, start_time, parameters):
        self.unit = ActuatorUnit(limits=Limits.for_unit(1), geometry=self.geometry, initial=START_M[1])

    def set_inputs(self, values):
        for i, n in enumerate(("r_slide", "r_tilt", "r_lift")):
            if n in values:
                self.cmd[i] = float(values[n])

    def step(self, t, dt):
        self.unit.command_relative(np.clip(self.cmd, -1, 1))
        self.unit.step(dt)

    def get_outputs(self):
        p = self.unit.effector_position()
        return dict(zip(("P_x", "P_y", "P_z", "P_tx", "P_ty", "P_tz"), (*p, *self.target), strict=True))


def scenario_file(tmp_path: Path, **agent_extra) -> Path:
    names = ["P_x", "P_y", "P_z", "P_tx", "P_ty", "P_tz"]
    agent = {"name": "agent", "kind": "agent", "source": str(SUB1), "step_multiple": 10, **agent_extra}
    data = {
        "name": "agent_reach", "start_time": 0.0, "stop_time": 60.0, "step_size": 0.05,
        "algorithm": "gauss-seidel",
        "participants": [agent, {"name": "unit", "kind": "python", "step_multiple": 10,
                                 "source": f"{Path(__file__).resolve()}:UnitParticipant"}],
        "connections": [{"from": f"unit.{n}", "to": f"agent.{n}"} for n in names]
        + [{"from": f"agent.{n}", "to": f"unit.{n}"} for n in ("r_slide", "r_tilt", "r_lift")],
    }
    path = tmp_path / "agent_reach.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_agent_in_a_cosimulation_drives_the_unit_into_the_buffer_zone(tmp_path):
    sim = Cosimulation.from_file(scenario_file(tmp_path))
    in_zone_at = None
    sim.reset()
    while not sim.done:
        sim.step()
        p = np.array([sim.value(f"unit.P_{a}") for a in "xyz"])
        if in_zone_at is None and np.all(np.abs(p - TARGET) <= [0.015, 0.005, 0.015]):
            in_zone_at = sim.time
    sim.close()
    assert in_zone_at is not None and in_zone_at < 60.0
    # the same policy in its own environment needs about as many 0.5 s steps
    assert in_zone_at / 0.5 < 150


def test_variables_and_actions_match_the_policy():
    agent = AgentParticipant("agent", SUB1)
    names = {v.name: v for v in agent.variables()}
    inputs = [n for n, v in names.items() if v.causality == "input"]
    assert inputs == ["P_x", "P_y", "P_z", "P_tx", "P_ty", "P_tz"]
    assert [n for n, v in names.items() if v.causality == "output"] == ["r_slide", "r_tilt", "r_lift"]
    agent.setup(0.0, {})
    obs = np.array([0.5, 0.0, 0.5, 1.2, 0.1, 1.02], np.float32)
    agent.set_inputs(dict(zip(["P_x", "P_y", "P_z", "P_tx", "P_ty", "P_tz"], obs.tolist(), strict=True)))
    agent.step(0.0, 0.5)
    expected = load_policy(SUB1).act(obs)
    out = agent.get_outputs()
    assert [out["r_slide"], out["r_tilt"], out["r_lift"]] == pytest.approx(expected.tolist(), abs=1e-6)
    with pytest.raises(ParticipantError, match="no input 'speed'"):
        agent.set_inputs({"speed": 1.0})


def test_discrete_policy_outputs_the_index_and_decoded_accelerations(tmp_path):
    a2c = A2CERAgent(9, 27)
    a2c.actor.b[-1][26] = 100.0  # make action 26 = (+1, +1, +1) the greedy one
    a2c.save_policy(tmp_path / "pol", {"env_id": "PSMSingleActuationSimple-v0", "env_kwargs": {}})
    agent = AgentParticipant("agent", tmp_path / "pol")
    agent.setup(0.0, {})
    agent.step(0.0, 0.2)
    assert agent.get_outputs() == {"a_slide": 1.0, "a_tilt": 1.0, "a_lift": 1.0, "action": 26}


def test_bad_agent_source_is_a_scenario_problem(tmp_path):
    path = scenario_file(tmp_path, source=str(tmp_path / "nowhere"))
    with pytest.raises(ScenarioError, match=r"participants\[0\].*no policy.json"):
        Cosimulation.from_file(path)
