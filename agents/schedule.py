"""The iterative learning schedule (reference 4.3.2, Fig. 4.11): grow the network until the task is learnt.

Start with every hidden layer n = d wide (d: the state's dimension), m_a = 2 actor layers and
m_c = m_a - 1 critic layers. Train on the simplified environment until the greedy success
rate reaches the target or ``simple_max_episodes`` pass; on failure grow (n += 2 for the
growing layers; at n_max = 128 a new layer of width d is added, the earlier layers keep
their width) and start again. After a success, train the same agent on the complex
environment (same spaces) for ``complex_episodes``; if it does not succeed there, grow and
loop back to the simplified environment.

The schedule is algorithm-agnostic: it calls ``make_agent(actor_hidden, critic_hidden)`` and
``train_stage(agent, env_id, max_episodes) -> success``; ``a2c_stage_functions`` supplies
those for A2C with experience replay.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class ScheduleConfig:
    """Defaults are the reference's (4.3.2, 4.4.3)."""

    obs_dim: int = 9
    """d, the dimension of the state."""
    width: int | None = None
    """Initial width n of every hidden layer; None means d."""
    actor_layers: int = 2
    """Initial number m_a of actor hidden layers; the critic has m_a - 1 (at least 1)."""
    width_step: int = 2
    """n += width_step on a failure."""
    width_max: int = 128
    """n_max; reaching it adds a layer of width d."""
    simple_max_episodes: int = 5000
    """Training episodes on the simplified environment per attempt."""
    complex_episodes: int = 150
    """Training episodes on the complex environment per attempt."""
    max_attempts: int = 20
    """Network sizes tried at most."""


@dataclass
class Architecture:
    """Hidden layer widths of actor and critic."""

    actor: list[int]
    critic: list[int]


def initial_architecture(cfg: ScheduleConfig) -> Architecture:
    """n = d (or cfg.width) in m_a actor layers and m_a - 1 critic layers."""
    n = cfg.width if cfg.width is not None else cfg.obs_dim
    actor = [n] * cfg.actor_layers
    return Architecture(actor=actor, critic=_critic_of(actor))


def _critic_of(actor: list[int]) -> list[int]:
    return list(actor[: max(len(actor) - 1, 1)])


def grow(arch: Architecture, cfg: ScheduleConfig) -> Architecture:
    """One growth step: widen the growing layers by ``width_step``; at ``width_max`` add a layer of d.

    The growing layers are the trailing ones of equal width (all of them at the start, so the
    first network grows uniformly as in the reference; after a layer is added, only the new one).
    """
    actor = list(arch.actor)
    n = actor[-1]
    if n + cfg.width_step <= cfg.width_max:
        k = len(actor)
        while k > 0 and actor[k - 1] == n:
            k -= 1
        actor[k:] = [n + cfg.width_step] * (len(actor) - k)
    else:
        actor.append(cfg.obs_dim)
    return Architecture(actor=actor, critic=_critic_of(actor))


@dataclass
class ScheduleStep:
    """One line of the schedule's log."""

    attempt: int
    stage: str  # simple | complex
    actor: list[int]
    critic: list[int]
    success: bool
    wall_s: float
    note: str = ""


@dataclass
class ScheduleResult:
    """The final architecture, the agent trained on it and every step taken."""

    success: bool
    arch: Architecture
    agent: Any
    steps: list[ScheduleStep] = field(default_factory=list)


def run_schedule(cfg: ScheduleConfig, simple_env: str, complex_env: str,
                 make_agent: Callable[[list[int], list[int]], Any],
                 train_stage: Callable[[Any, str, int], bool],
                 log_path: Path | None = None,
                 on_step: Callable[[ScheduleStep], None] | None = None) -> ScheduleResult:
    """Run Fig. 4.11; every stage (and so every growth step) is appended to ``log_path`` as CSV."""
    arch = initial_architecture(cfg)
    steps: list[ScheduleStep] = []
    agent = None
    for attempt in range(cfg.max_attempts):
        agent = make_agent(arch.actor, arch.critic)
        for stage, env_id, budget in (("simple", simple_env, cfg.simple_max_episodes),
                                      ("complex", complex_env, cfg.complex_episodes)):
            t0 = time.perf_counter()
            ok = train_stage(agent, env_id, budget)
            step = ScheduleStep(attempt, stage, list(arch.actor), list(arch.critic), ok,
                                time.perf_counter() - t0)
            if not ok:
                nxt = grow(arch, cfg)
                step.note = f"grow to actor {nxt.actor} critic {nxt.critic}"
            steps.append(step)
            _log(log_path, step)
            if on_step is not None:
                on_step(step)
            if not ok:
                arch = nxt
                break
        else:
            return ScheduleResult(True, arch, agent, steps)
    return ScheduleResult(False, arch, agent, steps)


def _log(path: Path | None, step: ScheduleStep) -> None:
    if path is None:
        return
    new = not path.exists()
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(["attempt", "stage", "actor", "critic", "success", "wall_s", "note"])
        w.writerow([step.attempt, step.stage, "-".join(map(str, step.actor)), "-".join(map(str, step.critic)),
                    int(step.success), f"{step.wall_s:.1f}", step.note])
