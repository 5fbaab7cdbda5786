"""Hierarchical RL (reference 4.3.4): a master over options, each a frozen sub-agent or a sub-control.

An option maps the master's full state to a primitive action for one actuator-unit and runs
for a fixed duration (the semi-MDP of 4.3.4: the master sees ``s_{t+N}`` after ``N`` steps).
Two kinds:

- ``SubAgentOption``: a trained policy, frozen, seeing only its own unit and the target (the
  reduced state of eq. 4.6);
- ``SubControlOption``: a deterministic policy ``Pi_sc(s) = a`` for every s (eq. 4.8), here a
  full forward move of the unit in X.

Training is bottom-up: the sub-agents first (``PSMSubTask1/2-v0``), then the master
(``PSMMasterSimple-v0``) over the frozen sub-agents and the sub-controls.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

PRETRAINED = Path(__file__).resolve().parent / "pretrained"


class Option(Protocol):
    """A sub-task the master can choose: which unit it moves and the action it gives."""

    name: str
    unit: int
    steps: int
    """How many 0.5 s relative moves the option runs before the master decides again."""

    def act(self, unit_pos: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Relative move in [-1, 1]^3 (slide, tilt, lift) for the option's unit."""


@dataclass
class SubAgentOption:
    """A frozen trained sub-agent (``agents.policy.Policy``) driving one unit to its target."""

    name: str
    unit: int
    policy: object
    steps: int = 1

    def act(self, unit_pos: np.ndarray, target: np.ndarray) -> np.ndarray:
        obs = np.concatenate([unit_pos, target]).astype(np.float32)
        return np.asarray(self.policy.act(obs, deterministic=True), dtype=float)


@dataclass
class SubControlOption:
    """A deterministic sub-control ``Pi_sc(s) = a`` for all s (eq. 4.8)."""

    name: str
    unit: int
    action: tuple[float, float, float] = (1.0, 0.0, 0.0)
    steps: int = 1
    transports: bool = True
    """Whether the environment's parcel model moves the parcel with this option (a forward move)."""

    def act(self, unit_pos: np.ndarray, target: np.ndarray) -> np.ndarray:
        return np.asarray(self.action, dtype=float)


@dataclass
class ReachControlOption:
    """A deterministic proportional reach controller: a sub-control that is a function of the state.

    Not a learned agent; it stands in for a sub-agent in tests and shows that eq. 4.8 admits
    "arbitrary continuous functions with respect to single values of the state vector".
    """

    name: str
    unit: int
    ranges: tuple[float, float, float]
    """Largest move per step of the unit (slide m, tilt rad, lift m)."""
    l_of_stroke: float = 1.2
    """Approximate lifting-unit length (m) turning a Y error into a tilt."""
    steps: int = 1

    def act(self, unit_pos: np.ndarray, target: np.ndarray) -> np.ndarray:
        e = np.asarray(target) - np.asarray(unit_pos)
        want = np.array([e[0], e[1] / self.l_of_stroke, e[2]])
        return np.clip(want / np.asarray(self.ranges), -1.0, 1.0)


def load_sub_agents(dirs: Sequence[str | Path] | None = None, steps: int = 1) -> list[SubAgentOption]:
    """The frozen sub-agents of units 1 and 2 from policy directories (default: agents/pretrained)."""
    from agents.policy import PolicyError, load_policy

    dirs = list(dirs) if dirs is not None else [PRETRAINED / "sub_agent_1", PRETRAINED / "sub_agent_2"]
    if len(dirs) != 2:
        raise ValueError(f"load_sub_agents: expected two policy directories (units 1 and 2), got {len(dirs)}")
    out = []
    for unit, d in enumerate(dirs, start=1):
        try:
            policy = load_policy(d)
        except PolicyError as exc:
            raise PolicyError(f"{exc}; train the sub-agents first (`cosim train scenarios/train_sub_agent_"
                              f"{unit}.yaml`) or use sub_agents='reach_control'") from exc
        out.append(SubAgentOption(name=f"sub_agent_{unit}", unit=unit, policy=policy, steps=steps))
    return out


def default_options(sub_agents: str | Sequence[str | Path] | None = None,
                    ranges: Sequence[tuple[float, float, float]] = ((0.0625, 0.03125, 0.009375),
                                                                   (0.125, 0.05625, 0.01875)),
                    steps: int = 1) -> list[Option]:
    """The option set Omega = {omega_1, omega_2, Pi_sc1, Pi_sc2} of eq. 4.22.

    ``sub_agents``: None for agents/pretrained/sub_agent_{1,2}, a pair of policy directories, or
    ``"reach_control"`` for the deterministic reach controllers (no training needed).
    """
    if sub_agents == "reach_control":
        subs: list[Option] = [ReachControlOption(f"reach_control_{u}", u, tuple(ranges[u - 1]), steps=steps)
                              for u in (1, 2)]
    else:
        subs = list(load_sub_agents(sub_agents, steps=steps))
    return [*subs, SubControlOption("sub_control_1", 1, steps=steps),
            SubControlOption("sub_control_2", 2, steps=steps)]
