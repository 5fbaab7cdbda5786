"""Simplified multi-actuation transport: the master agent's semi-MDP (reference 4.5.1, eqs 4.33-4.35).

Observation (m): unit 1's effector, unit 2's effector, the parcel (nine values).
Action: one of four options (eq. 4.22): sub-agent 1, sub-agent 2, sub-control 1, sub-control 2;
each runs for ``option.steps`` relative moves of 0.5 s while the other unit stands still.
Parcel model: when a sub-control moves a unit that is in the buffer zone in front of the
parcel, the parcel moves forward as far as the unit. The reverse function: when unit 1
carries the parcel past x = 1.5 m it is moved back 0.5 m, so that unit 2 can take over.
Rewards: -10 when the units come within 500 mm in X (eq. 4.33, a collision: the episode
ends), +1 when the parcel moved forward (eq. 4.34), +100 and success past 3000 mm (eq. 4.35),
-2 for any other step.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from agents.envs.psm_subtask import START_M
from agents.hrl import Option, default_options
from fmu.actuator import ActuatorUnit, Geometry, Limits


@dataclass(frozen=True)
class MasterParams:
    """Parameters of the master's simplified environment (defaults: reference 4.5.1-4.5.2)."""

    parcel_low_m: tuple[float, float, float] = (-0.800, -0.500, 1.000)
    """Lower corner of the parcel's random position (eq. 4.23)."""
    parcel_high_m: tuple[float, float, float] = (3.000, 0.500, 1.300)
    """Upper corner of the parcel's random position (eq. 4.23)."""
    target_offset_x_m: float = -0.300
    """Transport position of a unit relative to the parcel in X."""
    buffer_m: tuple[float, float, float] = (0.030, 0.010, 0.030)
    """Buffer zone in front of the parcel (X, Y, Z edge lengths) in which a unit transports."""
    goal_x_m: float = 3.000
    """Success when the parcel passes this X (eq. 4.35)."""
    collision_m: float = 0.500
    """The units collide when closer than this in X (eq. 4.33)."""
    reverse_at_m: float = 1.500
    """Unit 1 is moved back when it carries the parcel past this X ..."""
    reverse_by_m: float = 0.500
    """... by this distance."""
    collision_ends_episode: bool = True
    """False lets a collision cost -10 without ending the episode (the reference's first 1000 episodes)."""
    max_steps: int = 500
    """Decisions per episode."""
    step_s: float = 0.5
    """Duration of one relative move of an option."""
    geometry: Geometry = field(default_factory=Geometry)


class PSMMasterSimple(gym.Env):
    """The master agent orchestrating two actuator-units through four options."""

    metadata = {"render_modes": []}

    def __init__(self, params: MasterParams | None = None, options: list[Option] | None = None,
                 sub_agents=None, **overrides):
        p = params if params is not None else MasterParams()
        self.params = replace(p, **overrides) if overrides else p
        self.options = options if options is not None else default_options(sub_agents)
        if len(self.options) < 1:
            raise ValueError("PSMMasterSimple: options must not be empty")
        self.geometry = self.params.geometry.with_origin_at(START_M[1], 0.0)
        self.limits = {u: Limits.for_unit(u) for u in (1, 2)}
        self.action_space = spaces.Discrete(len(self.options))
        high = np.array([5.0, 2.0, 3.0] * 3, dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.units: dict[int, ActuatorUnit] = {}
        self.parcel = np.zeros(3)
        self.steps = 0
        self.reversed = False
        self.collision_ends_episode = self.params.collision_ends_episode
        """Mutable copy of the parameter, so that a trainer can end an exploration phase."""

    def _target(self) -> np.ndarray:
        return self.parcel + np.array([self.params.target_offset_x_m, 0.0, 0.0])

    def in_buffer(self, unit: int) -> bool:
        """Whether ``unit`` stands in the buffer zone in front of the parcel."""
        d = np.abs(np.array(self.units[unit].effector_position()) - self._target())
        return bool(np.all(d <= np.asarray(self.params.buffer_m) / 2))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.units = {u: ActuatorUnit(limits=self.limits[u], geometry=self.geometry, unit=u,
                                      initial=START_M[u]) for u in (1, 2)}
        if options and "parcel_m" in options:
            self.parcel = np.asarray(options["parcel_m"], dtype=float)
        else:
            self.parcel = self._draw_parcel()
        self.steps = 0
        self.reversed = False
        return self._obs(), {}

    def _draw_parcel(self) -> np.ndarray:
        p = self.params
        for _ in range(10_000):
            parcel = self.np_random.uniform(p.parcel_low_m, p.parcel_high_m)
            if self.geometry.reachable(parcel + np.array([p.target_offset_x_m, 0, 0]), margin=0.01):
                return parcel
        raise RuntimeError("PSMMasterSimple: no reachable parcel position in 10000 draws")

    def step(self, action):
        if not self.units:
            raise RuntimeError("PSMMasterSimple: call reset before using step")
        p = self.params
        option = self.options[int(action)]
        unit = self.units[option.unit]
        x_before = self.parcel[0]
        for _ in range(option.steps):
            carrying = getattr(option, "transports", False) and self.in_buffer(option.unit)
            x0 = unit.effector_position()[0]
            unit.command_relative(option.act(np.array(unit.effector_position()), self._target()))
            unit.step(p.step_s)
            if carrying:
                self.parcel[0] += unit.effector_position()[0] - x0
                if option.unit == 1 and not self.reversed and self.parcel[0] > p.reverse_at_m:
                    self._reverse_unit_1()
        self.steps += 1
        gap_m = abs(self.units[1].effector_position()[0] - self.units[2].effector_position()[0])
        collided = gap_m < p.collision_m
        success = bool(self.parcel[0] > p.goal_x_m)
        if collided:
            reward = -10.0
        elif success:
            reward = 100.0
        elif self.parcel[0] > x_before:
            reward = 1.0
        else:
            reward = -2.0
        terminated = success or (collided and self.collision_ends_episode)
        truncated = not terminated and self.steps >= p.max_steps
        info = {"success": success and not collided, "collision": collided, "option": option.name,
                "parcel_x_m": float(self.parcel[0])}
        return self._obs(), reward, terminated, truncated, info

    def _reverse_unit_1(self) -> None:
        """Move unit 1 back by ``reverse_by_m`` at its full dynamics (about 1.4 s for 0.5 m)."""
        self.reversed = True
        u = self.units[1]
        x, tilt, stroke = u.axes()
        u.command_axes_setpoint((max(x - self.params.reverse_by_m, self.geometry.x_min_m), tilt, stroke))
        u.step(2.0)

    def _obs(self) -> np.ndarray:
        obs = np.concatenate([self.units[1].effector_position(), self.units[2].effector_position(),
                              self.parcel]).astype(np.float32)
        return np.clip(obs, self.observation_space.low, self.observation_space.high)
