"""A trained policy as a co-simulation participant: observation variables in, action variables out.

Scenario entry (``kind: agent``)::

    - name: agent
      kind: agent
      source: ../agents/pretrained/single_actuation_simple   # a policy directory (agents.policy)
      step_multiple: 40          # decide every 40 communication steps (0.2 s at dt = 5 ms)
      parameters: {deterministic: true}
      options:
        observations: [P_x, P_y, P_z, v_slide, v_lift, omega_tilt, P_px, P_py, P_pz]
        actions: [a_slide, a_tilt, a_lift]

At each of its steps the agent reads its inputs (in the order of ``observations``, SI units as
in training), asks the policy for the action and publishes it. A discrete single-actuation
action is decoded into the three accelerations (-1, 0, +1) and also given as ``action``.
``observations`` and ``actions`` default to the names of the environment the policy was trained on.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.errors import ParticipantError
from cosim.participant import Participant, Value, Variable

OBS_NAMES: dict[str, list[str]] = {
    "PSMSingleActuationSimple-v0": ["P_x", "P_y", "P_z", "v_slide", "v_lift", "omega_tilt",
                                    "P_px", "P_py", "P_pz"],
    "PSMSubTask1-v0": ["P_x", "P_y", "P_z", "P_tx", "P_ty", "P_tz"],
    "PSMSubTask2-v0": ["P_x", "P_y", "P_z", "P_tx", "P_ty", "P_tz"],
    "PSMMasterSimple-v0": ["P_x1", "P_y1", "P_z1", "P_x2", "P_y2", "P_z2", "P_px", "P_py", "P_pz"],
}
OBS_NAMES["PSMSingleActuationComplex-v0"] = OBS_NAMES["PSMSingleActuationSimple-v0"]
ACTION_NAMES: dict[str, list[str]] = {
    "PSMSingleActuationSimple-v0": ["a_slide", "a_tilt", "a_lift"],
    "PSMSingleActuationComplex-v0": ["a_slide", "a_tilt", "a_lift"],
    "PSMSubTask1-v0": ["r_slide", "r_tilt", "r_lift"],
    "PSMSubTask2-v0": ["r_slide", "r_tilt", "r_lift"],
    "PSMMasterSimple-v0": [],
}
_UNITS = {"v_": "m/s", "omega": "rad/s", "a_": "1", "r_": "1"}


def _unit_of(name: str) -> str:
    return next((u for prefix, u in _UNITS.items() if name.startswith(prefix)), "m")


class AgentParticipant(Participant):
    """A policy directory stepped as a participant."""

    direct_feedthrough = True  # the action after a step is computed from that step's observation

    def __init__(self, name: str, policy_dir: str | Path, observations: Sequence[str] | None = None,
                 actions: Sequence[str] | None = None, deterministic: bool = True):
        from agents.policy import PolicyError, load_policy

        self.name = name
        try:
            self.policy = load_policy(policy_dir)
        except PolicyError as exc:
            raise ValueError(str(exc)) from exc
        env_id = self.policy.env_id
        self.obs_names = list(observations) if observations is not None else OBS_NAMES.get(env_id)
        if self.obs_names is None:
            raise ValueError(f"policy {policy_dir} was trained on {env_id}, which has no default observation "
                             "names; give options.observations")
        self.discrete = self.policy.algo in ("a2c", "acrl") or env_id == "PSMMasterSimple-v0"
        names = list(actions) if actions is not None else ACTION_NAMES.get(env_id, [])
        self.decode = self.discrete and env_id.startswith("PSMSingleActuation") and len(names) == 3
        self.act_names = names if (self.decode or not self.discrete) else []
        self.deterministic = deterministic
        self._obs = {n: 0.0 for n in self.obs_names}
        self._out: dict[str, Value] = self._initial_outputs()

    @classmethod
    def from_spec(cls, spec: Any, base_dir: Path) -> AgentParticipant:
        """Build from a ``cosim.scenario.ParticipantSpec`` (``source`` is the policy directory)."""
        opts = dict(spec.options)
        unknown = sorted(set(opts) - {"observations", "actions"})
        if unknown:
            raise ValueError(f"options: unknown key(s) {', '.join(unknown)} (known: observations, actions)")
        path = Path(spec.source)
        if not path.is_absolute():
            path = Path(base_dir) / path
        return cls(spec.name, path, opts.get("observations"), opts.get("actions"),
                   bool(spec.parameters.get("deterministic", True)))

    def _initial_outputs(self) -> dict[str, Value]:
        out: dict[str, Value] = {n: 0.0 for n in self.act_names}
        if self.discrete:
            out["action"] = 0
        return out

    def variables(self) -> list[Variable]:
        inputs = [Variable(n, "input", "Real", _unit_of(n), 0.0, "observation", required=True)
                  for n in self.obs_names]
        outputs = [Variable(n, "output", "Real", _unit_of(n), 0.0, "action") for n in self.act_names]
        if self.discrete:
            outputs.append(Variable("action", "output", "Integer", None, 0, "index of the discrete action"))
        return [*inputs, *outputs, Variable("deterministic", "parameter", "Boolean", None, True,
                                            "greedy actions (true) or sampled ones")]

    def setup(self, start_time: float, parameters: Mapping[str, Value]) -> None:
        if "deterministic" in parameters:
            self.deterministic = bool(parameters["deterministic"])
        self._out = self._initial_outputs()

    def set_inputs(self, values: Mapping[str, Value]) -> None:
        for k, v in values.items():
            if k not in self._obs:
                raise ParticipantError(self.name, "set_inputs", f"no input '{k}' (inputs: "
                                       f"{', '.join(self.obs_names)})")
            self._obs[k] = float(v)

    def step(self, t: float, dt: float) -> None:
        obs = np.array([self._obs[n] for n in self.obs_names], dtype=np.float32)
        try:
            action = self.policy.act(obs, deterministic=self.deterministic)
        except Exception as exc:  # a policy failure names the participant and time
            raise ParticipantError(self.name, "policy", f"{type(exc).__name__}: {exc}", t) from exc
        if self.discrete:
            index = int(action)
            self._out["action"] = index
            if self.decode:
                from agents.envs.psm_single import decode_action

                self._out.update(zip(self.act_names, (float(a) for a in decode_action(index)), strict=True))
        else:
            self._out.update(zip(self.act_names, (float(a) for a in np.ravel(action)), strict=True))

    def get_outputs(self) -> dict[str, Value]:
        return dict(self._out)

    @property
    def can_save_state(self) -> bool:
        return True

    def save_state(self) -> bytes:
        import pickle

        return pickle.dumps((self._obs, self._out))

    def load_state(self, state: bytes) -> None:
        import pickle

        self._obs, self._out = pickle.loads(state)
