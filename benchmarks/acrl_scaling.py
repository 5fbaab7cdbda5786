"""Distributed ACRL throughput with k = 1, 2, 4 deliberately slow environments (reference 4.3.3, Algorithm 4).

Each environment sleeps 10-30 ms per step (uniform; a stand-in for a slow DEM twin), so the
environments dominate and one learner can serve several. The ACRL server takes whichever
environment is ready and updates the A2C agent after every step of every environment. The peer
in the same run is the synchronous lock-step of stable-baselines3's ``SubprocVecEnv`` (the
same agent and the same number of updates), which waits for the slowest environment each step.

Prints env steps per second for both, their ratio, and ends with
``BENCH k1=... k2=... k4=...`` (ACRL env steps per second).
"""

from __future__ import annotations

import argparse
import functools
import time

import numpy as np

from agents.algos.a2c_er import A2CERAgent
from agents.algos.acrl import EnvSpec, train_acrl

ENV_ID = "PSMSingleActuationSimple-v0"
DELAY_S = (0.010, 0.030)


def acrl_rate(k: int, steps_per_env: int, seed: int) -> float:
    """ACRL env steps per second with k slow environments."""
    agent = A2CERAgent(9, 27)
    stats = train_acrl(agent, EnvSpec(ENV_ID, {}, DELAY_S), k, episodes_per_env=10**9, seed=seed,
                       max_steps_total=steps_per_env * k)
    assert agent.updates == stats.env_steps  # one update after every step of every environment
    return stats.steps_per_s


def lockstep_rate(k: int, steps_per_env: int, seed: int) -> float:
    """Synchronous SubprocVecEnv with the same agent: k actions, wait for all, k updates."""
    from stable_baselines3.common.vec_env import SubprocVecEnv

    spec = EnvSpec(ENV_ID, {}, DELAY_S)
    vec = SubprocVecEnv([functools.partial(spec.make) for _ in range(k)], start_method="spawn")
    vec.seed(seed)
    agent = A2CERAgent(9, 27)
    obs = vec.reset()
    t0 = time.perf_counter()
    for _ in range(steps_per_env):
        actions = np.array([agent.act(o) for o in obs])
        nxt, rewards, dones, infos = vec.step(actions)
        for i in range(k):
            final = infos[i].get("terminal_observation", nxt[i]) if dones[i] else nxt[i]
            terminal = bool(dones[i]) and not infos[i].get("TimeLimit.truncated", False)
            agent.observe(obs[i], int(actions[i]), float(rewards[i]), final, terminal)
        obs = nxt
    wall = time.perf_counter() - t0
    vec.close()
    return steps_per_env * k / wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps-per-env", type=int, default=150, help="env steps per environment per run")
    parser.add_argument("--repeats", type=int, default=3, help="best of N runs per k")
    args = parser.parse_args()
    print(f"environment {ENV_ID} with a {DELAY_S[0] * 1e3:.0f}-{DELAY_S[1] * 1e3:.0f} ms sleep per step; "
          f"{args.steps_per_env} steps per environment, best of {args.repeats}")
    print(f"{'k':>3} {'ACRL steps/s':>13} {'lock-step steps/s':>18} {'ACRL/lock-step':>15} "
          f"{'speed-up vs k=1':>16}")
    acrl: dict[int, float] = {}
    for k in (1, 2, 4):
        a = max(acrl_rate(k, args.steps_per_env, seed=r) for r in range(args.repeats))
        s = max(lockstep_rate(k, args.steps_per_env, seed=r) for r in range(args.repeats))
        acrl[k] = a
        print(f"{k:>3} {a:>13.1f} {s:>18.1f} {a / s:>15.2f} {a / acrl[1]:>16.2f}", flush=True)
    print(f"BENCH k1={acrl[1]:.1f} k2={acrl[2]:.1f} k4={acrl[4]:.1f}")


if __name__ == "__main__":
    main()
