"""The IPC-RL grid task (4.6.1) in plain Python: the PLC's grid program without its noise and without the PLC.

The episode logic is the PLC program's own core (``plc_emulator.programs.grid_task.GridTask``)
with ``delay_probability = 0``, so the Python twin and the PLC cannot drift apart: a 400 x 200 x
100 grid, the state is the unit's grid position (elements), six actions move it by one element
(0 +x, 1 -x, 2 +y, 3 -y, 4 +z, 5 -z); the reward per step is -d/d0 (current over initial
distance to the target, as a cost), -200 for leaving the grid, +1000 within +-2 elements of the
target; episodes are truncated after ``max_steps`` (1000).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from plc_emulator.programs.grid_task import MOVES, GridConfig, GridTask


def grid_observation_space(size: tuple[int, int, int]) -> spaces.Box:
    """Grid positions (elements); one element beyond each face, where a boundary step ends."""
    return spaces.Box(low=-1.0, high=np.asarray(size, dtype=np.float32), dtype=np.float32)


def step_info(state: list[float], reward: float, terminated: bool, target_reward: float) -> dict[str, Any]:
    """The info dict of both grid environments: ``success`` means the target was reached."""
    return {"success": bool(terminated and reward == target_reward), "position": tuple(state)}


class GridEnv(gym.Env):
    """Gymnasium view of the grid task; the plain-Python pre-training environment."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        size: tuple[int, int, int] = (400, 200, 100),
        target: tuple[int, int, int] | None = (300, 150, 50),
        max_steps: int = 1000,
        delay_probability: float = 0.0,
    ):
        self.config = GridConfig.from_parameters(
            {
                "size": list(size),
                "target": None if target is None else list(target),
                "max_steps": max_steps,
                "delay_probability": delay_probability,
            },
            source="GridEnv",
        )
        self.task = GridTask(self.config)
        self.observation_space = grid_observation_space(self.config.size)
        self.action_space = spaces.Discrete(len(MOVES))
        self._seeded = False

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        if seed is not None:
            self.task.seed(seed)
        elif not self._seeded:  # the task's stream follows gymnasium's seeding from the first reset on
            self.task.seed(int(self.np_random.integers(2**31 - 1)))
        self._seeded = True
        state = self.task.reset()
        return np.asarray(state, dtype=np.float32), {"position": tuple(state)}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.task.done:
            raise RuntimeError("GridEnv: the episode is over; call reset before using step")
        if not self.action_space.contains(action):
            raise ValueError(
                f"GridEnv: action {action!r} is not one of 0..5 (0 +x, 1 -x, 2 +y, 3 -y, 4 +z, 5 -z)"
            )
        r = self.task.step(int(action))
        info = step_info(list(r.state), r.reward, r.done, self.config.target_reward)
        return np.asarray(r.state, dtype=np.float32), float(r.reward), bool(r.done), bool(r.truncated), info
