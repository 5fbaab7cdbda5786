"""Training runs from ``TrainConfig``: progress bar, CSV logs, reward-curve PNG, checkpoints, resume.

Outputs in ``results/train/NAME/`` (or ``output_dir``): ``config.yaml`` (as run), ``log.csv``
(one row per training episode), ``eval.csv`` (greedy evaluations), ``reward_curve.png``,
``checkpoint.*`` and the final policy directory (``policy_dir``), which also receives the
config, the logs and the curve so a pretrained policy carries what made it.
"""

from __future__ import annotations

import csv
import json
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import gymnasium as gym
import yaml

import agents.envs  # noqa: F401  (registers the environments)
from agents.config import TrainConfig
from agents.evaluate import EvalResult, evaluate, plot_reward_curve

LOG_FIELDS = ["episode", "env", "stage", "return", "length", "success", "wall_s"]


@dataclass
class TrainSummary:
    """What a training run achieved."""

    name: str
    episodes: int
    env_steps: int
    wall_s: float
    final: EvalResult | None
    policy_dir: Path
    notes: list[str] = field(default_factory=list)

    def line(self) -> str:
        """A one-line summary (the last line of ``cosim train``)."""
        f = self.final
        rate = f"{f.success_rate:.3f}" if f else "nan"
        ret = f"{f.mean_return:.2f}" if f else "nan"
        return (f"TRAINED name={self.name} episodes={self.episodes} env_steps={self.env_steps} "
                f"wall_s={self.wall_s:.0f} success_rate={rate} mean_return={ret} policy={self.policy_dir}")


class EpisodeLogger:
    """Appends one CSV row per episode and keeps the recent ones for the progress bar."""

    def __init__(self, path: Path, append: bool):
        self.path = path
        self.t0 = time.perf_counter()
        self.offset_s = 0.0
        if append and path.exists():
            with path.open() as f:
                rows = list(csv.DictReader(f))
            self.count = len(rows)
            self.offset_s = float(rows[-1]["wall_s"]) if rows else 0.0
        else:
            self.count = 0
            with path.open("w", newline="") as f:
                csv.writer(f).writerow(LOG_FIELDS)
        self.recent: list[tuple[float, bool]] = []

    def log(self, ret: float, length: int, success: bool, env: int = 0, stage: str = "train") -> None:
        """Write one episode."""
        wall = self.offset_s + time.perf_counter() - self.t0
        with self.path.open("a", newline="") as f:
            csv.writer(f).writerow([self.count, env, stage, f"{ret:.3f}", length, int(success),
                                    f"{wall:.2f}"])
        self.count += 1
        self.recent = (self.recent + [(ret, success)])[-100:]

    def postfix(self) -> dict[str, str]:
        """Mean return and success rate of the last 100 episodes."""
        if not self.recent:
            return {}
        n = len(self.recent)
        return {"ret100": f"{sum(r for r, _ in self.recent) / n:.1f}",
                "succ100": f"{sum(s for _, s in self.recent) / n:.2f}"}


def _log_eval(path: Path, episode: int, res: EvalResult, stage: str = "train") -> None:
    new = not path.exists()
    with path.open("a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(["episode", "stage", "episodes", "success_rate", "mean_return", "mean_length"])
        w.writerow([episode, stage, res.episodes, f"{res.success_rate:.3f}", f"{res.mean_return:.2f}",
                    f"{res.mean_length:.1f}"])


def run_training(cfg: TrainConfig, resume: bool = False, progress: bool = True) -> TrainSummary:
    """Train as ``cfg`` says; with ``resume`` continue from the run's checkpoint."""
    import torch

    torch.set_num_threads(cfg.torch_threads)
    out = cfg.out_dir()
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False))
    if not resume:
        for stale in ("eval.csv", "schedule.csv"):
            (out / stale).unlink(missing_ok=True)
    t0 = time.perf_counter()
    if cfg.algo in ("a2c", "acrl"):
        from agents.train_a2c import train_a2c_run

        summary = train_a2c_run(cfg, out, resume, progress)
    elif cfg.algo == "ppo":
        from agents.train_ppo import train_ppo_run

        summary = train_ppo_run(cfg, out, resume, progress)
    else:
        from agents.train_a2c import train_schedule_run

        summary = train_schedule_run(cfg, out, resume, progress)
    summary.wall_s = time.perf_counter() - t0
    if resume and (out / "log.csv").exists():  # the log's clock runs on across resumes
        with (out / "log.csv").open() as f:
            rows = list(csv.DictReader(f))
        summary.wall_s = max(summary.wall_s, float(rows[-1]["wall_s"]) if rows else 0.0)
    finish_outputs(cfg, out, summary)
    return summary


def finish_outputs(cfg: TrainConfig, out: Path, summary: TrainSummary) -> None:
    """Reward curve, summary JSON, and copies of config/logs/curve into the policy directory."""
    title = f"{cfg.name}: {cfg.algo} on {cfg.env}"
    if (out / "log.csv").exists():
        plot_reward_curve(out / "log.csv", out / "reward_curve.png", title)
    info = {"name": cfg.name, "episodes": summary.episodes, "env_steps": summary.env_steps,
            "wall_s": round(summary.wall_s, 1), "notes": summary.notes,
            "final_eval": asdict(summary.final) | {"success_rate": summary.final.success_rate}
            if summary.final else None}
    (out / "summary.json").write_text(json.dumps(info, indent=2) + "\n")
    pol = summary.policy_dir
    if pol.exists():
        for name in ("config.yaml", "log.csv", "eval.csv", "schedule.csv", "reward_curve.png",
                     "summary.json"):
            if (out / name).exists() and (out / name).resolve() != (pol / name).resolve():
                shutil.copy(out / name, pol / name)


def make_env(cfg: TrainConfig, env_id: str | None = None) -> gym.Env:
    """The training (or evaluation) environment of ``cfg``."""
    return gym.make(env_id or cfg.env, **cfg.env_kwargs)


def greedy_eval(act, cfg: TrainConfig, episodes: int, env_id: str | None = None) -> EvalResult:
    """Seeded greedy evaluation on a fresh environment."""
    env = make_env(cfg, env_id)
    try:
        return evaluate(act, env, episodes, cfg.eval.seed)
    finally:
        env.close()
