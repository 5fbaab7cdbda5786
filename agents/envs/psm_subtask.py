"""Sub-tasks 1 and 2 of the multi-actuation transport: bring one unit in front of the parcel (4.5.1).

Observation (m): the unit's effector position and the target (P_px - 300 mm, P_py, P_pz).
Action: relative positioning a in [-1, 1]^3 (slide, tilt, lift) over 0.5 s, scaled by the
ranges of eq. 4.24 (unit 1) or eq. 4.25 (unit 2); the unit ends each step at rest.
Rewards (eqs 4.26-4.32): r_dis = 1 + (number of axes that moved closer to the target),
r = -3 + r_dis, or -10 when a command hit a machine limit, and +100 (success, end) in the buffer
zone (30 x 10 x 30 mm around the target). The parcel is drawn from the ranges of eq. 4.23 and
redrawn until the unit can reach the target; it moves by a little noise every step.

Deviation: with a 550 mm stroke and the start at P_z = 500 mm (zero stroke, upright) the unit
reaches P_z up to about 1050 mm, so the redraw keeps parcels with P_pz in 1000-1050 mm of the
range 1000-1300 mm of eq. 4.23 (the reference's numbers are not all consistent).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from fmu.actuator import ActuatorUnit, Geometry, Limits

START_M = {1: (0.500, 0.0, 0.500), 2: (3.000, 0.0, 0.500)}


@dataclass(frozen=True)
class SubTaskParams:
    """Parameters of sub-task 1 or 2 (defaults: reference 4.5.1)."""

    unit: int = 1
    """Which actuator-unit: 1 (eq. 4.24 ranges, starts at x = 500 mm) or 2 (eq. 4.25, x = 3000 mm)."""
    start_m: tuple[float, float, float] | None = None
    """Initial effector position; None takes the reference's start of the unit."""
    start_stroke_m: float = 0.0
    """Stroke at the start position; fixes the Z origin."""
    parcel_low_m: tuple[float, float, float] = (-0.800, -0.500, 1.000)
    """Lower corner of the parcel's random position (eq. 4.23)."""
    parcel_high_m: tuple[float, float, float] = (3.000, 0.500, 1.300)
    """Upper corner of the parcel's random position (eq. 4.23)."""
    target_offset_x_m: float = -0.300
    """Target X relative to the parcel (P_tx = P_px - 300 mm)."""
    buffer_m: tuple[float, float, float] = (0.030, 0.010, 0.030)
    """Edge lengths of the buffer zone around the target (X, Y, Z)."""
    parcel_noise_m: float = 0.0005
    """Standard deviation of the parcel's random motion per step."""
    step_s: float = 0.5
    """Duration of one relative move."""
    max_steps: int = 1000
    """Step limit of an episode."""
    geometry: Geometry = field(default_factory=Geometry)

    def start(self) -> tuple[float, float, float]:
        """The start position of this unit."""
        return self.start_m if self.start_m is not None else START_M[self.unit]


def sub_task_reward(prev_dist: np.ndarray, dist: np.ndarray, limit_hit: bool, done: bool) -> float:
    """Eqs 4.26-4.32 from the per-axis absolute distances to the target before and after a step."""
    if done:
        return 100.0
    if limit_hit:
        return -10.0
    closer = int(np.sum(dist < prev_dist))
    return -3.0 + (1.0 + closer)


class PSMSubTask(gym.Env):
    """Move unit 1 or 2 into the buffer zone in front of a randomly placed parcel."""

    metadata = {"render_modes": []}

    def __init__(self, params: SubTaskParams | None = None, **overrides):
        p = params if params is not None else SubTaskParams()
        self.params = replace(p, **overrides) if overrides else p
        p = self.params
        if p.unit not in (1, 2):
            raise ValueError(f"PSMSubTask: unit must be 1 or 2, got {p.unit!r}")
        self.geometry = p.geometry.with_origin_at(p.start(), p.start_stroke_m)
        self.limits = Limits.for_unit(p.unit)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        high = np.array([5.0, 2.0, 3.0] * 2, dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.unit: ActuatorUnit | None = None
        self.parcel = np.zeros(3)
        self.steps = 0

    @property
    def target(self) -> np.ndarray:
        """Target position of the effector (m)."""
        return self.parcel + np.array([self.params.target_offset_x_m, 0.0, 0.0])

    def draw_parcel(self) -> np.ndarray:
        """A parcel position from eq. 4.23 whose target this unit can reach (redrawn until it can)."""
        p = self.params
        for _ in range(10_000):
            parcel = self.np_random.uniform(p.parcel_low_m, p.parcel_high_m)
            target = parcel + np.array([p.target_offset_x_m, 0.0, 0.0])
            if self.geometry.reachable(target, margin=0.01):
                return parcel
        raise RuntimeError("PSMSubTask: no reachable parcel position in 10000 draws; "
                           "check parcel_low_m/parcel_high_m against the geometry")

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        p = self.params
        self.unit = ActuatorUnit(limits=self.limits, geometry=self.geometry, unit=p.unit, initial=p.start())
        if options and "parcel_m" in options:
            self.parcel = np.asarray(options["parcel_m"], dtype=float)
        else:
            self.parcel = self.draw_parcel()
        self.steps = 0
        return self._obs(), {}

    def in_buffer(self) -> bool:
        """Whether the effector is inside the buffer zone around the target."""
        d = np.abs(np.array(self.unit.effector_position()) - self.target)
        return bool(np.all(d <= np.asarray(self.params.buffer_m) / 2))

    def step(self, action):
        if self.unit is None:
            raise RuntimeError("PSMSubTask: call reset before using step")
        p = self.params
        prev = np.abs(np.array(self.unit.effector_position()) - self.target)
        self.unit.command_relative(np.clip(np.asarray(action, dtype=float), -1.0, 1.0))
        self.unit.step(p.step_s)
        self.steps += 1
        if p.parcel_noise_m > 0:
            self.parcel = self.parcel + self.np_random.normal(0.0, p.parcel_noise_m, 3)
        dist = np.abs(np.array(self.unit.effector_position()) - self.target)
        done = self.in_buffer()
        reward = sub_task_reward(prev, dist, self.unit.flags.limit, done)
        truncated = not done and self.steps >= p.max_steps
        info = {"success": done, "limit": self.unit.flags.limit}
        return self._obs(), reward, done, truncated, info

    def _obs(self) -> np.ndarray:
        obs = np.concatenate([self.unit.effector_position(), self.target]).astype(np.float32)
        return np.clip(obs, self.observation_space.low, self.observation_space.high)
