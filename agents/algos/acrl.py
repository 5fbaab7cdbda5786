"""Distributed ACRL (reference 4.3.3, Algorithm 4): one learner, k environments in their own processes.

The k environments step asynchronously in worker processes. The server loop waits for
whichever environment is ready (``multiprocessing.connection.wait``), stores its transition in
the one shared FIFO replay of the ``A2CERAgent``, updates the agent once (after every step of
every environment), and sends that environment its next action. It never waits for the
slowest environment, and the agent itself is the plain A2C learner: it knows nothing of k.

Each environment runs ``episodes_per_env`` episodes (the reference: 150 per environment).
``SlowEnv`` adds a sleep per step, standing in for a slow DEM twin in the benchmark.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait

import gymnasium as gym
import numpy as np

from agents.algos.a2c_er import A2CERAgent, EpisodeLog


class SlowEnv(gym.Wrapper):
    """Sleeps ``step_delay_s`` (optionally drawn from a range) per step: a stand-in for a slow solver."""

    def __init__(self, env: gym.Env, step_delay_s: float | tuple[float, float] = 0.02):
        super().__init__(env)
        self.step_delay_s = step_delay_s

    def step(self, action):
        d = self.step_delay_s
        time.sleep(self.np_random.uniform(*d) if isinstance(d, tuple) else d)
        return self.env.step(action)


@dataclass
class EnvSpec:
    """How a worker builds its environment (picklable: an id and keyword arguments)."""

    env_id: str
    env_kwargs: dict = field(default_factory=dict)
    step_delay_s: float | tuple[float, float] = 0.0
    """Sleep per step (SlowEnv); 0 for none."""

    def make(self) -> gym.Env:
        """Build the environment."""
        import agents.envs  # noqa: F401  (registers the environments)

        env = gym.make(self.env_id, **self.env_kwargs)
        return SlowEnv(env, self.step_delay_s) if self.step_delay_s else env


def _worker(conn: Connection, spec: EnvSpec) -> None:
    """Environment process: obey reset/step/close messages, answer with observations."""
    env = spec.make()
    conn.send(("ready", None, 0.0, False, False, {}))
    try:
        while True:
            cmd, arg = conn.recv()
            if cmd == "reset":
                obs, _ = env.reset(seed=arg)
                conn.send(("reset", obs, 0.0, False, False, {}))
            elif cmd == "step":
                obs, reward, terminated, truncated, info = env.step(arg)
                conn.send(("step", obs, float(reward), bool(terminated), bool(truncated),
                           {"success": bool(info.get("success", False))}))
            else:
                break
    finally:
        env.close()
        conn.close()


@dataclass
class ACRLStats:
    """Throughput and episodes of one distributed run."""

    env_steps: int = 0
    wall_s: float = 0.0
    episodes: list[EpisodeLog] = field(default_factory=list)

    @property
    def steps_per_s(self) -> float:
        """Environment steps per wall-clock second."""
        return self.env_steps / self.wall_s if self.wall_s > 0 else 0.0


def train_acrl(agent: A2CERAgent, spec: EnvSpec, k: int, episodes_per_env: int, seed: int = 0,
               learn: bool = True, on_episode: Callable[[EpisodeLog], bool | None] | None = None,
               max_steps_total: int | None = None) -> ACRLStats:
    """Run Algorithm 4 with ``k`` environment processes; returns throughput and episode logs."""
    pipes, procs = _start_workers(spec, k)
    stats = ACRLStats()
    t0 = time.perf_counter()
    last: dict[int, tuple[np.ndarray, int]] = {}
    ret, length, done_eps = [0.0] * k, [0] * k, [0] * k
    live = set(range(k))
    stop = False  # set when on_episode asks to stop: every environment is closed as it reports

    def close(i: int) -> None:
        pipes[i].send(("close", None))
        live.discard(i)

    try:
        for conn in pipes:  # start-up barrier: the clock starts when every environment exists
            conn.recv()
        t0 = time.perf_counter()
        for i, conn in enumerate(pipes):
            conn.send(("reset", seed + i * 100_000))
        while live:
            for conn in wait([pipes[i] for i in live]):  # whichever environment is ready
                i = pipes.index(conn)
                kind, obs, reward, terminated, truncated, info = conn.recv()
                if stop:
                    close(i)
                    continue
                if kind == "step":
                    prev_obs, action = last[i]
                    stats.env_steps += 1
                    ret[i] += reward
                    length[i] += 1
                    if learn:  # one update after every step of every environment
                        agent.observe(prev_obs, action, reward, obs, terminated)
                    if max_steps_total is not None and stats.env_steps >= max_steps_total:
                        close(i)
                        continue
                    if terminated or truncated:
                        log = EpisodeLog(len(stats.episodes), ret[i], length[i], info["success"], env=i)
                        stats.episodes.append(log)
                        stop = bool(on_episode is not None and on_episode(log))
                        done_eps[i] += 1
                        ret[i], length[i] = 0.0, 0
                        if done_eps[i] >= episodes_per_env:
                            close(i)
                        else:
                            conn.send(("reset", seed + i * 100_000 + done_eps[i]))
                        continue
                action = agent.act(obs)
                last[i] = (obs, action)
                conn.send(("step", action))
    finally:
        stats.wall_s = time.perf_counter() - t0
        _stop_workers(pipes, procs, live)
    return stats


def _start_workers(spec: EnvSpec, k: int) -> tuple[list[Connection], list]:
    ctx = mp.get_context("spawn")  # fresh interpreters: no forked threads or locks of the parent
    pipes, procs = [], []
    for _ in range(k):
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_worker, args=(child, spec), daemon=True)
        proc.start()
        pipes.append(parent)
        procs.append(proc)
    return pipes, procs


def _stop_workers(pipes: list[Connection], procs: list, live: set[int]) -> None:
    for i in list(live):
        pipes[i].send(("close", None))
    for proc in procs:
        proc.join(timeout=10)
        if proc.is_alive():
            proc.terminate()
