"""Simplified single-actuation transport environment of the PSM (reference 4.4.2-4.4.3).

The actuator dynamics are those of ``fmu.actuator`` (eqs 4.9-4.18); the film and the parcel
are not simulated: whenever the effector acts in the zone just behind the parcel (lifted
under the film, behind the parcel's rear edge, within its width) the parcel is pushed
forward by a random 55-250 mm (4.4.3). The DEM twin, with the same spaces, comes later.

Observation (SI units): (P_x, P_y, P_z, v_slide, v_lift, omega_tilt, P_px, P_py, P_pz).
Action: one of 27 = 3^3 accelerations (-1, 0, +1) x a_max for (slide, tilt, lift), 0.2 s each.
Rewards (eqs 4.19-4.21): +1 when the parcel moved forward, -10 and the end of the episode on a
boundary or velocity violation or at the step limit, +10 and success past x = 3000 mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from fmu.actuator import ActuatorUnit, Geometry, Limits


@dataclass(frozen=True)
class SingleActuationParams:
    """Parameters of the simplified single-actuation task (defaults: reference 4.4.2-4.4.3)."""

    start_m: tuple[float, float, float] = (0.600, -0.100, 1.250)
    """Initial effector position (P_x, P_y, P_z)."""
    start_stroke_m: float = 0.100
    """Stroke at the start position; fixes the Z origin (the reference does not give it)."""
    parcel_m: tuple[float, float, float] = (1.300, 0.000, 1.450)
    """Initial parcel position (P_px, P_py, P_pz)."""
    goal_x_m: float = 3.000
    """The parcel is transported when P_px exceeds this (eq. 4.21)."""
    step_s: float = 0.2
    """Duration of one action (4.4.2)."""
    max_steps: int = 200
    """Step limit of an episode; reaching it costs -10 (4.4.2)."""
    push_m: tuple[float, float] = (0.055, 0.250)
    """Range of the random forward push of the parcel (4.4.3)."""
    zone_behind_m: tuple[float, float] = (0.100, 0.350)
    """The effector acts when it is this far behind the parcel centre in X (rear edge at 100 mm)."""
    zone_half_width_m: float = 0.200
    """... within half the parcel's width (400 mm) of its centre in Y ..."""
    zone_below_m: float = 0.250
    """... and at most this far below the parcel centre. The reference's simplified task names only
    "an area in front of the parcel"; the start (200 mm below) qualifies, lowering does not."""
    violation_ends_episode: bool = True
    """False keeps going after a violation (still -10, the axis held at its limit): an exploration
    phase like the reference's for the master agent (4.5.2)."""
    obs_noise_m: float = 0.0
    """Standard deviation of noise on the observed positions (0 in the simplified task)."""
    geometry: Geometry = field(default_factory=Geometry)
    limits: Limits = field(default_factory=Limits)


def decode_action(action: int) -> tuple[int, int, int]:
    """Action index 0..26 to accelerations (slide, tilt, lift) in {-1, 0, 1}."""
    a = int(action)
    return (a // 9 - 1, (a // 3) % 3 - 1, a % 3 - 1)


def encode_action(slide: int, tilt: int, lift: int) -> int:
    """Accelerations (slide, tilt, lift) in {-1, 0, 1} to the action index 0..26."""
    return (slide + 1) * 9 + (tilt + 1) * 3 + (lift + 1)


class PSMSingleActuationSimple(gym.Env):
    """One actuator-unit moving a parcel forward with peristaltic waves (simplified, 4.4.3)."""

    metadata = {"render_modes": []}

    def __init__(self, params: SingleActuationParams | None = None, **overrides):
        p = params if params is not None else SingleActuationParams()
        self.params = replace(p, **overrides) if overrides else p
        p = self.params
        self.geometry = p.geometry.with_origin_at(p.start_m, p.start_stroke_m)
        self.action_space = spaces.Discrete(27)
        hi_pos = np.array([5.0, 2.0, 3.0], dtype=np.float32)
        hi_vel = np.array([2.0, 2.0, 1.0], dtype=np.float32)  # m/s, m/s, rad/s
        high = np.concatenate([hi_pos, hi_vel, hi_pos])
        low = np.concatenate([-hi_pos, -hi_vel, -hi_pos])
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.unit: ActuatorUnit | None = None
        self.parcel = np.zeros(3)
        self.steps = 0
        self.violation_ends_episode = p.violation_ends_episode
        """Mutable copy of the parameter, so that a trainer can end an exploration phase."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        p = self.params
        self.unit = ActuatorUnit(limits=p.limits, geometry=self.geometry, unit=1, initial=p.start_m)
        self.parcel = np.array(p.parcel_m, dtype=float)
        self.steps = 0
        return self._obs(), {"parcel_x_m": float(self.parcel[0])}

    def step(self, action):
        if self.unit is None:
            raise RuntimeError("PSMSingleActuationSimple: call reset before using step")
        p = self.params
        self.unit.command_accelerations(decode_action(action), hold_s=p.step_s)
        self.unit.step(p.step_s)
        self.steps += 1
        x_before = self.parcel[0]
        if self._in_zone():
            self.parcel[0] += self.np_random.uniform(*p.push_m)
        reward, terminated, truncated, success = 0.0, False, False, False
        if self.parcel[0] > x_before:
            reward += 1.0
        if self.unit.flags.any:
            reward, terminated = -10.0, self.violation_ends_episode
        elif self.parcel[0] > p.goal_x_m:
            reward, terminated, success = reward + 10.0, True, True
        if not terminated and self.steps >= p.max_steps:  # also after a violation while exploring
            reward, truncated = -10.0, True
        info = {"success": success, "parcel_x_m": float(self.parcel[0]),
                "violation": self.unit.flags.any}
        return self._obs(), reward, terminated, truncated, info

    def _in_zone(self) -> bool:
        p = self.params
        x, y, z = self.unit.effector_position()
        behind = self.parcel[0] - x
        return (p.zone_behind_m[0] <= behind <= p.zone_behind_m[1]
                and abs(y - self.parcel[1]) <= p.zone_half_width_m
                and z >= self.parcel[2] - p.zone_below_m)

    def _obs(self) -> np.ndarray:
        v_slide, omega, v_lift = self.unit.velocities()
        pos = np.array(self.unit.effector_position())
        parcel = self.parcel.copy()
        if self.params.obs_noise_m > 0:
            pos = pos + self.np_random.normal(0, self.params.obs_noise_m, 3)
            parcel = parcel + self.np_random.normal(0, self.params.obs_noise_m, 3)
        obs = np.concatenate([pos, [v_slide, v_lift, omega], parcel]).astype(np.float32)
        return np.clip(obs, self.observation_space.low, self.observation_space.high)


def complex_single_actuation(**overrides) -> PSMSingleActuationSimple:
    """A harder variant with the same spaces: the schedule's stand-in for the DEM twin.

    Smaller pushes (30-150 mm, about twice as many needed), a narrower zone behind the parcel
    (120-300 mm), the effector never lowered below its start height and noisy observations (2 mm).
    The simplified task's policy transfers to it with about half its success rate.
    """
    params = SingleActuationParams(push_m=(0.030, 0.150), zone_behind_m=(0.120, 0.300),
                                   zone_below_m=0.200, obs_noise_m=0.002)
    return PSMSingleActuationSimple(params, **overrides)
