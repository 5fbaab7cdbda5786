"""Greedy evaluation of policies over seeded episodes, and the reward-curve plots of training runs."""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class EvalResult:
    """Outcome of a seeded evaluation."""

    episodes: int
    successes: int
    mean_return: float
    mean_length: float

    @property
    def success_rate(self) -> float:
        """Fraction of successful episodes."""
        return self.successes / self.episodes if self.episodes else 0.0

    def result_line(self) -> str:
        """The last line of ``cosim evaluate``."""
        return (f"RESULT success_rate={self.success_rate:.3f} episodes={self.episodes} "
                f"mean_return={self.mean_return:.2f}")


def evaluate(act: Callable[[np.ndarray], object], env, episodes: int, seed: int,
             progress: bool = False) -> EvalResult:
    """Run ``episodes`` episodes with seeds ``seed, seed+1, ...`` and the action function ``act``."""
    from tqdm import tqdm

    wins, returns, lengths = 0, [], []
    for k in tqdm(range(episodes), desc="evaluate", disable=not progress, leave=False):
        obs, _ = env.reset(seed=seed + k)
        ret, n, info, done = 0.0, 0, {}, False
        while not done:
            obs, r, terminated, truncated, info = env.step(act(obs))
            ret += float(r)
            n += 1
            done = terminated or truncated
        wins += bool(info.get("success", False))
        returns.append(ret)
        lengths.append(n)
    return EvalResult(episodes, wins, float(np.mean(returns)), float(np.mean(lengths)))


def evaluate_policy_dir(path: str | Path, episodes: int, seed: int = 10_000, progress: bool = True,
                        env_overrides: dict | None = None) -> EvalResult:
    """Load the policy in ``path`` and evaluate it greedily on the environment it was trained on."""
    from agents.policy import load_policy

    policy = load_policy(path)
    env = policy.make_env(**(env_overrides or {}))
    try:
        return evaluate(lambda o: policy.act(o, deterministic=True), env, episodes, seed, progress)
    finally:
        env.close()


def plot_reward_curve(log_csv: Path, png: Path, title: str, window: int = 50) -> None:
    """Return per episode and its moving average (like the reference's Figs 4.16, 4.20, 4.21, 4.23)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with log_csv.open() as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return
    ret = np.array([float(r["return"]) for r in rows])
    succ = np.array([float(r["success"]) for r in rows])
    ep = np.arange(1, len(ret) + 1)
    w = max(1, min(window, len(ret)))
    avg = np.convolve(ret, np.ones(w) / w, mode="valid")
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot(ep, ret, lw=0.5, color="tab:blue", alpha=0.5, label="cumulative reward per episode")
    ax.plot(ep[w - 1:], avg, lw=2, color="tab:orange", label=f"average over {w} episodes")
    ax.set_xlabel("episode")
    ax.set_ylabel("cumulative reward")
    ax2 = ax.twinx()
    ax2.plot(ep[w - 1:], np.convolve(succ, np.ones(w) / w, mode="valid"), lw=1, color="tab:green",
             label="success rate (moving)")
    ax2.set_ylim(-0.02, 1.02)
    ax2.set_ylabel("success rate")
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="lower right", fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)
    plt.close(fig)
