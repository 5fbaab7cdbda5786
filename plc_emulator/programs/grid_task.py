"""The reference's IPC-RL example (4.6.1): move the actuator-unit through a 3-D grid to a target.

A grid of (L x W x H) 400 x 200 x 100 elements; the state is the unit's grid position (three
elements); six discrete actions move it by one element along one axis (0: +x, 1: -x, 2: +y,
3: -y, 4: +z, 5: -z). The reward is minus the current Euclidean distance to the target over
the initial distance (4.6.1 names the ratio; its sign is ours: taken literally the ratio grows
as the unit moves away, so dawdling far from the target would pay up to ~+1000 an episode, as
much as reaching it; as a cost of -d/d0 per step every step costs most far away, the return of
a success is ~1000 minus half its length and a wandering episode's is far below zero, the
scale of Figs 4.29-4.32); leaving the grid ends the episode with -200;
coming within +-2 elements of the target on every axis ends it with +1000; ``max_steps``
(1000, as the reference's pre-training) truncates it.

The PLC variant adds noise that imitates the communication delay between the Python agent and
the PLC: with probability ``delay_probability`` the previously executed action is executed
again instead of the new one (the new one "arrived late"), and the reported state may deviate
from the true position by ``state_offset`` elements (4.6.1: "deviations in the state"). A
closed-loop policy shrugs off the first (it only slows the unit down); the second is what
makes a policy trained without the PLC miss the +-2-element target. ``GridTask`` is the
plain-Python core (``agents.envs.grid.GridEnv`` uses it with the noise off);
``GridTaskProgram`` runs it as OB1 over the RL handshake block.
"""

from __future__ import annotations

import copy
import math
import random
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from plc_emulator.errors import PlcConfigError
from plc_emulator.image import ProcessImage
from plc_emulator.programs import Program
from plc_emulator.programs.handshake import (
    CMD_RESET,
    CMD_STEP,
    Handshake,
    StepResult,
    check_handshake_layout,
    handshake_tags,
)

MOVES = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))


@dataclass
class GridConfig:
    """The task's constants (4.6.1)."""

    size: tuple[int, int, int] = (400, 200, 100)
    """Elements along L, W, H."""
    target: tuple[int, int, int] | None = (300, 150, 50)
    """Target element; None draws one per episode."""
    margin: int = 2
    """The target is reached within +-margin elements on every axis."""
    boundary_reward: float = -200.0
    target_reward: float = 1000.0
    max_steps: int = 1000
    delay_probability: float = 0.0
    """Chance that the previous action is executed instead of the new one (PLC noise)."""
    state_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Elements added to the reported state (PLC noise: the state the agent sees deviates from the
    unit's true position, which alone decides boundary and target)."""

    @classmethod
    def from_parameters(cls, p: Mapping[str, Any], source: str = "grid_task") -> GridConfig:
        """Build from a PLC YAML's ``parameters``; every problem at once."""
        known = set(cls.__dataclass_fields__)
        problems = [f"parameters.{k}: unknown (known: {sorted(known)})" for k in p if k not in known]
        cfg = cls(**{k: v for k, v in p.items() if k in known})
        cfg.size = tuple(int(v) for v in cfg.size)  # type: ignore[assignment]
        cfg.state_offset = tuple(float(v) for v in cfg.state_offset)  # type: ignore[assignment]
        if len(cfg.state_offset) != 3:
            problems.append(f"parameters.state_offset: {list(cfg.state_offset)} must have 3 values (x, y, z)")
        if cfg.target is not None:
            cfg.target = tuple(int(v) for v in cfg.target)  # type: ignore[assignment]
            if not all(0 <= t < n for t, n in zip(cfg.target, cfg.size, strict=True)):
                problems.append(f"parameters.target: {cfg.target} is outside the grid {cfg.size}")
        if not 0.0 <= cfg.delay_probability <= 1.0:
            problems.append(f"parameters.delay_probability: {cfg.delay_probability} is not in [0, 1]")
        if problems:
            raise PlcConfigError(source, problems)
        return cfg


class GridTask:
    """The grid episode: reset to a random start, step with one of six actions."""

    def __init__(self, config: GridConfig, seed: int = 0):
        self.config = config
        self.rng = random.Random(seed)
        self.pos = [0, 0, 0]
        self.target = list(config.target or (0, 0, 0))
        self.initial_distance = 1.0
        self.steps = 0
        self.done = True
        self.last_action = 0

    def seed(self, seed: int) -> None:
        """Restart the random stream (starts, targets and delay noise)."""
        self.rng = random.Random(seed)

    def _reached(self) -> bool:
        m = self.config.margin
        return all(abs(p - t) <= m for p, t in zip(self.pos, self.target, strict=True))

    def reset(self) -> list[float]:
        """Draw a start (and a target when none is configured) and return the state."""
        size = self.config.size
        if self.config.target is None:
            self.target = [self.rng.randrange(n) for n in size]
        while True:
            self.pos = [self.rng.randrange(n) for n in size]
            if not self._reached():
                break
        self.initial_distance = math.dist(self.pos, self.target)
        self.steps, self.done, self.last_action = 0, False, 0
        return self.state()

    def state(self) -> list[float]:
        """The reported state: the grid position plus ``state_offset``."""
        return [p + o for p, o in zip(self.pos, self.config.state_offset, strict=True)]

    def step(self, action: int) -> StepResult:
        """Execute one action (possibly delayed: the previous one) and score it."""
        if self.done:
            raise ValueError("episode is over: reset before stepping")
        if not 0 <= action < len(MOVES):
            raise ValueError(f"action {action} is not one of 0..5")
        executed = action
        if self.config.delay_probability and self.rng.random() < self.config.delay_probability:
            executed = self.last_action
        self.last_action = executed
        self.pos = [p + d for p, d in zip(self.pos, MOVES[executed], strict=True)]
        self.steps += 1
        state = self.state()
        cfg = self.config
        if not all(0 <= p < n for p, n in zip(self.pos, cfg.size, strict=True)):
            self.done = True
            return StepResult(state, cfg.boundary_reward, True)
        if self._reached():
            self.done = True
            return StepResult(state, cfg.target_reward, True)
        reward = -math.dist(self.pos, self.target) / self.initial_distance  # see the module docstring
        truncated = self.steps >= cfg.max_steps
        self.done = truncated
        return StepResult(state, reward, False, truncated)


class GridTaskProgram(Program):
    """OB1: serve the grid task over the RL handshake block.

    A step's result is reported ``move_time_s`` of PLC time after the request (0: in the scan
    that sees it), as a unit that needs time to move would; the agent's lock-step write then
    advances ``ceil(move_time_s / cycle_time_s)`` scans (or more) before it reads the state.
    """

    required_tags = tuple(t.name for t in handshake_tags())

    def __init__(self, image: ProcessImage, parameters: Mapping[str, Any], cycle_time_s: float):
        super().__init__(image, parameters, cycle_time_s)
        params = dict(parameters)
        self.handshake_db = int(params.pop("handshake_db", 100))
        seed = int(params.pop("seed", 0))
        self.move_time_s = float(params.pop("move_time_s", 0.0))
        params.setdefault("delay_probability", 0.05)
        self.grid = GridConfig.from_parameters(params)
        check_handshake_layout(image, self.handshake_db)
        self.task = GridTask(self.grid, seed)
        self.seed0 = seed
        self.hs = Handshake(image)
        self._pending: StepResult | None = None
        self._remaining_s = 0.0

    def startup(self) -> None:
        """OB100: no episode yet; the plant is safe."""
        self.task = GridTask(self.grid, self.seed0)
        self.hs = Handshake(self.image)
        self.hs.set_safe(True)
        self._pending: StepResult | None = None
        self._remaining_s = 0.0

    def get_state(self) -> object:
        """The episode (grid position, random stream), the request in progress."""
        return copy.deepcopy((self.task, self.hs.busy_seq, self._pending, self._remaining_s))

    def set_state(self, state: object) -> None:
        self.task, self.hs.busy_seq, self._pending, self._remaining_s = copy.deepcopy(state)  # type: ignore[misc]

    def cycle(self, t_s: float, dt_s: float) -> None:
        if self._pending is not None:  # a move in progress: report once its time has passed
            self._remaining_s -= dt_s
            if self._remaining_s <= 1e-12:
                result, self._pending = self._pending, None
                self.hs.publish(result)
                self.hs.set_safe(self.task.done)
            return
        request = self.hs.poll()
        if request is None:
            return
        command, seed, action, _ = request
        if command == CMD_RESET:
            if seed:
                self.task.seed(seed)
            state = self.task.reset()
            self.hs.publish(StepResult(state, 0.0, False), new_episode=True)
        elif command == CMD_STEP and not self.task.done and 0 <= action < len(MOVES):
            result = self.task.step(action)
            if self.move_time_s > 0.0:
                self._pending, self._remaining_s = result, self.move_time_s - dt_s
                if self._remaining_s > 1e-12:
                    return
                self._pending = None
            self.hs.publish(result)
        else:  # a step after the end, an unknown command or action: report, change nothing
            self.hs.publish(StepResult(self.task.state(), 0.0, True))
        self.hs.set_safe(self.task.done)
