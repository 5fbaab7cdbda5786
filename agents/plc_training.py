"""RL-PLC (4.6.1): pre-train PPO on the Python grid, baseline on the PLC, re-train on the PLC, test.

``cosim train scenarios/plc_grid_task.yaml`` (a config with ``kind: plc_grid``) runs the four
stages of the reference against a soft-PLC started in this process and reached over S7 or OPC UA
(``protocol``), in virtual-time lock-step:

1. pre-train PPO (one hidden layer of 64, ReLU, softmax actor, linear critic; lr 2e-3, clip 0.2,
   4 epochs; <= 1000 steps an episode, up to 9000 episodes) on ``agents.envs.grid.GridEnv``;
2. baseline: the pre-trained agent, greedy, 1000 episodes on the PLC;
3. re-train on the PLC (up to 10,000 episodes); the policy is updated only between episodes and
   only while the PLC reports its safe state (``rl.safe``), never mid-episode;
4. test: 1000 greedy episodes on the PLC.

PPO is written out here (not stable-baselines3) because SB3 updates after a fixed number of
steps, mid-episode; here a batch is whole episodes. Acting uses a numpy copy of the actor (a
3-64-6 network costs microseconds; torch would cost more than the PLC round trip). After every
stage the agent and the stage's results are saved in the output directory, so ``--resume``
continues with the next unfinished stage.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from torch import nn

from cosim.errors import Problem, ScenarioError

STAGES = ("pretrain", "baseline", "retrain", "test")


@dataclass
class GridPPOConfig:
    """PPO of 4.6.1; defaults are the reference's values where it gives them."""

    hidden: int = 64
    """Width of the one hidden layer of actor and critic (ReLU)."""
    learning_rate: float = 2e-3
    clip_range: float = 0.2
    n_epochs: int = 4
    """K_epoch: passes over each batch."""
    gamma: float = 0.99
    """Discount (not given by the reference)."""
    gae_lambda: float = 0.95
    min_batch_steps: int = 2048
    """Whole episodes are collected until at least this many steps, then one update."""
    minibatch: int = 512
    reward_scale: float = 0.01
    """Rewards are multiplied by this inside the learner only (returns of +-1000 -> +-10)."""
    ent_coef: float = 0.01
    seed: int = 0


class GridAgent:
    """Actor-critic over normalised grid positions (obs / size * 2 - 1)."""

    def __init__(self, size: tuple[int, int, int], cfg: GridPPOConfig):
        torch.manual_seed(cfg.seed)
        self.cfg, self.scale = cfg, 2.0 / np.asarray(size, dtype=np.float32)
        h = cfg.hidden
        self.actor = nn.Sequential(nn.Linear(3, h), nn.ReLU(), nn.Linear(h, 6))  # softmax in the loss / act
        self.critic = nn.Sequential(nn.Linear(3, h), nn.ReLU(), nn.Linear(h, 1))
        self.opt = torch.optim.Adam(
            [*self.actor.parameters(), *self.critic.parameters()], lr=cfg.learning_rate
        )
        self.rng = np.random.default_rng(cfg.seed)
        self.sync()

    def features(self, obs: np.ndarray) -> np.ndarray:
        return obs * self.scale - 1.0

    def sync(self) -> None:
        """Copy the actor's weights into numpy for acting."""
        w = [p.detach().numpy().astype(np.float64) for p in self.actor.parameters()]
        self._w1, self._b1, self._w2, self._b2 = w[0].T, w[1], w[2].T, w[3]

    def probs(self, obs: np.ndarray) -> np.ndarray:
        z = np.maximum(self.features(obs) @ self._w1 + self._b1, 0.0) @ self._w2 + self._b2
        e = np.exp(z - z.max())
        return e / e.sum()

    def act(self, obs: np.ndarray, greedy: bool) -> tuple[int, float]:
        """Action and its log-probability."""
        p = self.probs(obs)
        a = int(np.argmax(p)) if greedy else int(self.rng.choice(6, p=p))
        return a, float(np.log(max(p[a], 1e-12)))

    def update(self, batch: dict[str, np.ndarray]) -> dict[str, float]:
        """K epochs of clipped-surrogate minibatch updates on whole episodes."""
        cfg = self.cfg
        x = torch.as_tensor(self.features(batch["obs"]), dtype=torch.float32)
        act = torch.as_tensor(batch["act"])
        old_logp = torch.as_tensor(batch["logp"], dtype=torch.float32)
        with torch.no_grad():
            values = self.critic(x).squeeze(1).numpy()
        adv, ret = _gae(batch["rew"] * cfg.reward_scale, values, batch["end"], batch["boot"], cfg)
        adv_t, ret_t = torch.as_tensor(adv, dtype=torch.float32), torch.as_tensor(ret, dtype=torch.float32)
        n, stats = len(act), {}
        for _ in range(cfg.n_epochs):
            for idx in torch.as_tensor(self.rng.permutation(n)).split(cfg.minibatch):
                a = adv_t[idx]
                a = (a - a.mean()) / (a.std() + 1e-8) if len(idx) > 1 else a
                dist = torch.distributions.Categorical(logits=self.actor(x[idx]))
                ratio = torch.exp(dist.log_prob(act[idx]) - old_logp[idx])
                pg = -torch.min(ratio * a, ratio.clamp(1 - cfg.clip_range, 1 + cfg.clip_range) * a).mean()
                vf = ((self.critic(x[idx]).squeeze(1) - ret_t[idx]) ** 2).mean()
                ent = dist.entropy().mean()
                loss = pg + 0.5 * vf - cfg.ent_coef * ent
                self.opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_([*self.actor.parameters(), *self.critic.parameters()], 0.5)
                self.opt.step()
                stats = {"policy_loss": pg.item(), "value_loss": vf.item(), "entropy": ent.item()}
        self.sync()
        return stats

    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "opt": self.opt.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.opt.load_state_dict(state["opt"])
        self.sync()


def _gae(
    rew: np.ndarray, values: np.ndarray, end: np.ndarray, boot: np.ndarray, cfg: GridPPOConfig
) -> tuple[np.ndarray, np.ndarray]:
    """GAE over concatenated episodes; ``end`` marks last steps, ``boot`` their bootstrap (truncation)."""
    adv = np.zeros_like(values)
    last = 0.0
    for t in range(len(rew) - 1, -1, -1):
        next_v = boot[t] if end[t] else values[t + 1]
        delta = rew[t] + cfg.gamma * next_v - values[t]
        last = delta + cfg.gamma * cfg.gae_lambda * (0.0 if end[t] else last)
        adv[t] = last
    return adv, adv + values


@dataclass
class Episode:
    """One episode's transitions and outcome."""

    obs: list[np.ndarray] = field(default_factory=list)
    act: list[int] = field(default_factory=list)
    logp: list[float] = field(default_factory=list)
    rew: list[float] = field(default_factory=list)
    success: bool = False
    truncated: bool = False
    last_obs: np.ndarray | None = None

    @property
    def ret(self) -> float:
        return float(sum(self.rew))


def run_episode(env: Any, agent: GridAgent, greedy: bool, seed: int | None = None) -> Episode:
    """Play one episode to its end (terminated or truncated)."""
    ep = Episode()
    obs, _ = env.reset(seed=seed)
    done = False
    while not done:
        a, logp = agent.act(obs, greedy)
        nxt, r, term, trunc, info = env.step(a)
        ep.obs.append(obs), ep.act.append(a), ep.logp.append(logp), ep.rew.append(float(r))
        obs, done = nxt, term or trunc
        ep.success, ep.truncated = bool(info.get("success")), bool(trunc and not term)
    ep.last_obs = obs
    return ep


def _batch(episodes: list[Episode], agent: GridAgent) -> dict[str, np.ndarray]:
    obs = np.concatenate([np.asarray(e.obs, dtype=np.float32) for e in episodes])
    end = np.concatenate([np.eye(1, len(e.act), len(e.act) - 1, dtype=bool)[0] for e in episodes])
    boot = np.zeros(len(obs))
    pos = np.cumsum([len(e.act) for e in episodes]) - 1
    for e, i in zip(episodes, pos, strict=True):
        if e.truncated:  # a time limit is not a terminal state: bootstrap from the critic
            with torch.no_grad():
                f = torch.as_tensor(agent.features(e.last_obs[None]), dtype=torch.float32)
                boot[i] = float(agent.critic(f)[0, 0])
    return {
        "obs": obs,
        "act": np.concatenate([e.act for e in episodes]),
        "logp": np.concatenate([e.logp for e in episodes]),
        "rew": np.concatenate([e.rew for e in episodes]),
        "end": end,
        "boot": boot,
    }


@dataclass
class StageLog:
    """Per-episode returns, successes and lengths of one stage, and its timing."""

    name: str
    returns: list[float] = field(default_factory=list)
    successes: list[bool] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    wall_s: float = 0.0
    updates: int = 0
    stopped: str = ""

    def add(self, ep: Episode) -> None:
        self.returns.append(ep.ret), self.successes.append(ep.success), self.lengths.append(len(ep.act))

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.successes)) if self.successes else 0.0

    @property
    def steps_per_s(self) -> float:
        return sum(self.lengths) / self.wall_s if self.wall_s > 0 else 0.0

    def row(self) -> dict[str, Any]:
        return {
            "stage": self.name,
            "episodes": len(self.returns),
            "success_rate": round(self.success_rate, 4),
            "mean_return": round(float(np.mean(self.returns)), 1) if self.returns else 0.0,
            "agent_steps": sum(self.lengths),
            "agent_steps_per_s": round(self.steps_per_s, 1),
            "wall_s": round(self.wall_s, 1),
            "updates": self.updates,
            "stopped": self.stopped,
        }


@dataclass
class TrainStop:
    """When a training stage ends early: the success rate of the last ``window`` episodes."""

    target_success: float = 0.97
    window: int = 200


def train_stage(
    env: Any,
    agent: GridAgent,
    log: StageLog,
    max_episodes: int,
    stop: TrainStop,
    on_episode: Callable[[StageLog], None],
    seed: int,
    require_safe: bool,
) -> None:
    """Sample episodes; after each batch of whole episodes, and only in the PLC's safe state, update."""
    t0, pending = time.perf_counter() - log.wall_s, []
    while len(log.returns) < max_episodes:
        ep = run_episode(env, agent, greedy=False, seed=seed + len(log.returns))
        log.add(ep)
        pending.append(ep)
        on_episode(log)
        if sum(len(e.act) for e in pending) >= agent.cfg.min_batch_steps:
            if require_safe and not getattr(env, "safe", False):
                raise RuntimeError(
                    "the PLC is not in its safe state at the end of an episode; no policy update"
                )
            agent.update(_batch(pending, agent))
            log.updates, pending = log.updates + 1, []
        recent = log.successes[-stop.window :]
        if len(recent) == stop.window and np.mean(recent) >= stop.target_success:
            log.stopped = f"{stop.target_success:.0%} success over the last {stop.window} episodes"
            break
    log.stopped = log.stopped or f"{max_episodes} episodes"
    log.wall_s = time.perf_counter() - t0


# ---------------------------------------------------------------------------------------------
# The pipeline: config, stages with resume, plots and table


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class TrainStageSection(_Strict):
    """A training stage: at most ``max_episodes``, stopped early at ``target_success`` over ``window``."""

    max_episodes: int = Field(
        ..., gt=0, description="Episodes at most (reference: 9000 pre-train, 10,000 re-train)."
    )
    target_success: float = Field(
        0.97,
        gt=0,
        le=1,
        description="Stop once the sampled episodes of the last `window` succeed this often.",
    )
    window: int = Field(200, gt=0, description="Episodes of the stopping rule's moving window.")


class PlcGridTrainConfig(_Strict):
    """``scenarios/plc_grid_task.yaml``: the RL-PLC pipeline of 4.6.1 (``kind: plc_grid``)."""

    kind: Literal["plc_grid"] = Field(..., description="Selects this pipeline in `cosim train`.")
    name: str = Field(..., description="Run name; outputs go to results/train/NAME.")
    plc: str = Field(
        "plc_emulator/programs/grid_task.yaml",
        description="Soft-PLC YAML of the grid program (relative to the working directory).",
    )
    plc_parameters: dict[str, Any] = Field(
        default_factory=dict,
        description="Overrides of the PLC YAML's parameters, e.g. {delay_probability: 0.1}.",
    )
    protocol: Literal["s7", "opcua"] = Field("s7", description="How the agent reaches the handshake block.")
    seed: int = Field(0, description="Seed of the networks and of the first episode of every stage.")
    ppo: dict[str, Any] = Field(default_factory=dict, description="GridPPOConfig fields to change.")
    pretrain: TrainStageSection = Field(
        default_factory=lambda: TrainStageSection(max_episodes=9000, target_success=0.98)
    )
    baseline_episodes: int = Field(1000, gt=0, description="Episodes of the pre-trained agent on the PLC.")
    retrain: TrainStageSection = Field(default_factory=lambda: TrainStageSection(max_episodes=10_000))
    test_episodes: int = Field(1000, gt=0, description="Episodes of the re-trained agent on the PLC.")
    greedy: bool = Field(
        False,
        description="Baseline and test with the most probable action; the default "
        "samples the softmax (a greedy grid policy can oscillate between two elements).",
    )
    output_dir: str | None = Field(None, description="Default results/train/NAME.")
    torch_threads: int = Field(1, gt=0, description="torch.set_num_threads (1 on the shared 2-core machine).")

    def out_dir(self) -> Path:
        return Path(self.output_dir) if self.output_dir else Path("results") / "train" / self.name


def is_plc_grid_config(path: str | Path) -> bool:
    """Whether a training YAML is for this pipeline (``kind: plc_grid``)."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError):
        return False
    return isinstance(data, dict) and data.get("kind") == "plc_grid"


def load_plc_grid_config(path: str | Path, overrides: dict[str, Any] | None = None) -> PlcGridTrainConfig:
    """Read and validate; every problem at once, naming the file and field (ScenarioError)."""
    path = Path(path)
    data = yaml.safe_load(path.read_text()) or {}
    data.update(overrides or {})
    try:
        cfg = PlcGridTrainConfig.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError(
            [
                Problem(str(path), ".".join(str(p) for p in e["loc"]) or "(top level)", e["msg"])
                for e in exc.errors()
            ]
        ) from exc
    problems = [
        Problem(
            str(path), "ppo", f"unknown field {k!r}; known: {', '.join(GridPPOConfig.__dataclass_fields__)}"
        )
        for k in cfg.ppo
        if k not in GridPPOConfig.__dataclass_fields__
    ]
    if not Path(cfg.plc).is_file():
        problems.append(Problem(str(path), "plc", f"no such PLC YAML {cfg.plc!r}"))
    if problems:
        raise ScenarioError(problems)
    return cfg


def _plc_yaml(cfg: PlcGridTrainConfig, out: Path) -> tuple[Path, dict[str, Any]]:
    """The PLC YAML as run (parameter overrides applied), written to the output directory."""
    data = yaml.safe_load(Path(cfg.plc).read_text())
    data["parameters"] = {**data.get("parameters", {}), **cfg.plc_parameters}
    data["clock"] = "virtual"
    path = out / "plc_as_run.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path, data["parameters"]


def python_env_for(params: dict[str, Any]):
    """The Python twin of the PLC program's parameters: same grid, target, limits; no noise."""
    from agents.envs.grid import GridEnv

    return GridEnv(
        size=tuple(params.get("size", (400, 200, 100))),
        target=params.get("target", (300, 150, 50)),
        max_steps=int(params.get("max_steps", 1000)),
    )


@dataclass
class PipelineResult:
    """The stages' rows and where the outputs went."""

    rows: list[dict[str, Any]]
    out_dir: Path
    notes: list[str] = field(default_factory=list)

    def line(self) -> str:
        by = {r["stage"]: r for r in self.rows}
        return (
            "RESULT "
            + " ".join(f"{s}_success={by[s]['success_rate']:.3f}" for s in STAGES if s in by)
            + (f" total_wall_s={sum(r['wall_s'] for r in self.rows):.0f}")
        )


def run_plc_pipeline(cfg: PlcGridTrainConfig, resume: bool = False, progress: bool = True) -> PipelineResult:
    """Run (or continue) pre-train, baseline, re-train and test; write logs, plots and the table."""
    from plc_emulator.host import ServeOptions, SoftPlc

    torch.set_num_threads(cfg.torch_threads)
    out = cfg.out_dir()
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.yaml").write_text(yaml.safe_dump(cfg.model_dump(), sort_keys=False))
    plc_yaml, params = _plc_yaml(cfg, out)
    size = tuple(int(v) for v in params.get("size", (400, 200, 100)))
    agent = GridAgent(size, GridPPOConfig(**{"seed": cfg.seed, **cfg.ppo}))  # type: ignore[arg-type]
    logs = _load_progress(out, agent) if resume else {}
    ppo_cfg = agent.cfg
    seeds = {s: cfg.seed * 1_000_000 + 100_000 * (i + 1) for i, s in enumerate(STAGES)}
    plc_env = None
    options = ServeOptions(
        s7="127.0.0.1:0" if cfg.protocol == "s7" else None,
        opcua="opc.tcp://127.0.0.1:0" if cfg.protocol == "opcua" else None,
    )
    with SoftPlc(plc_yaml, options) as plc:
        for stage in STAGES:
            if stage in logs and logs[stage].stopped:
                continue
            if stage == "pretrain":
                env = python_env_for(params)
            else:
                plc_env = plc_env or _plc_env(plc, cfg, params, size)
                env = plc_env
            logs[stage] = _run_stage(stage, env, agent, cfg, logs, seeds[stage], out, progress)
            _save_progress(out, agent, logs)
        if plc_env is not None:
            plc_env.close()
    rows = [logs[s].row() for s in STAGES]
    write_report(out, logs, cfg, ppo_cfg)
    return PipelineResult(rows, out)


def _plc_env(plc: Any, cfg: PlcGridTrainConfig, params: dict, size: tuple[int, ...]) -> Any:
    """The grid environment that plays through the served PLC's S7 or OPC UA interface."""
    from agents.envs.plc_grid import PlcGridEnv

    address = f"{plc.s7_address[0]}:{plc.s7_address[1]}" if cfg.protocol == "s7" else str(plc.opcua_endpoint)
    return PlcGridEnv(
        address,
        cfg.protocol,
        size=size,  # type: ignore[arg-type]
        target_reward=float(params.get("target_reward", 1000.0)),
        db=int(params.get("handshake_db", 100)),
        namespace=f"urn:dem-cosim:plc:{plc.runtime.config.name}",
    )


def _run_stage(
    stage: str,
    env: Any,
    agent: GridAgent,
    cfg: PlcGridTrainConfig,
    logs: dict[str, StageLog],
    seed: int,
    out: Path,
    progress: bool,
) -> StageLog:
    """Train or evaluate one stage, continuing a log cut short where it was saved."""
    from tqdm import tqdm

    log = logs.get(stage) or StageLog(stage)
    total = {
        "pretrain": cfg.pretrain.max_episodes,
        "baseline": cfg.baseline_episodes,
        "retrain": cfg.retrain.max_episodes,
        "test": cfg.test_episodes,
    }[stage]
    bar = tqdm(total=total, initial=len(log.returns), desc=stage, disable=not progress, unit="ep")
    t_stage, wall0 = time.perf_counter(), log.wall_s

    def tick(lg: StageLog) -> None:
        bar.update(1)
        n = len(lg.successes)
        if n % 20 == 0:
            post = {
                "success": f"{np.mean(lg.successes[-200:]):.2f}",
                "ret": f"{np.mean(lg.returns[-200:]):.0f}",
                "len": f"{np.mean(lg.lengths[-200:]):.0f}",
            }
            bar.set_postfix(post)
        if n % 100 == 0:  # a checkpoint (--resume) and a line for runs without a bar
            lg.wall_s = wall0 + time.perf_counter() - t_stage
            _save_progress(out, agent, {**logs, lg.name: lg})
            with open(out / "progress.log", "a") as f:
                f.write(f"{lg.name} episode {n} wall {lg.wall_s:.0f} s {post}\n")

    if stage in ("pretrain", "retrain"):
        sec = cfg.pretrain if stage == "pretrain" else cfg.retrain
        train_stage(
            env,
            agent,
            log,
            sec.max_episodes,
            TrainStop(sec.target_success, sec.window),
            tick,
            seed,
            require_safe=stage == "retrain",
        )
    else:
        _eval(env, agent, log, total, tick, seed, cfg.greedy)
    bar.close()
    return log


def _eval(
    env: Any,
    agent: GridAgent,
    log: StageLog,
    episodes: int,
    tick: Callable[[StageLog], None],
    seed: int,
    greedy: bool,
) -> None:
    """A fixed policy for ``episodes`` episodes (sampled unless ``greedy``); no updates."""
    t0 = time.perf_counter() - log.wall_s
    while len(log.returns) < episodes:
        log.add(run_episode(env, agent, greedy=greedy, seed=seed + len(log.returns)))
        tick(log)
    log.stopped, log.wall_s = f"{episodes} episodes", time.perf_counter() - t0


def _save_progress(out: Path, agent: GridAgent, logs: dict[str, StageLog]) -> None:
    torch.save(agent.state_dict(), out / "agent.pt.tmp")
    (out / "agent.pt.tmp").replace(out / "agent.pt")
    (out / "stages.json").write_text(json.dumps({k: asdict(v) for k, v in logs.items()}))


def _load_progress(out: Path, agent: GridAgent) -> dict[str, StageLog]:
    if not (out / "stages.json").is_file() or not (out / "agent.pt").is_file():
        return {}
    agent.load_state_dict(torch.load(out / "agent.pt", weights_only=False))
    return {k: StageLog(**v) for k, v in json.loads((out / "stages.json").read_text()).items()}


def write_report(
    out: Path, logs: dict[str, StageLog], cfg: PlcGridTrainConfig, ppo_cfg: GridPPOConfig
) -> None:
    """One PNG per stage (like Figs 4.29-4.32), results.md (the table) and results.json."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    titles = {
        "pretrain": "Pre-training, Python grid (Fig. 4.29)",
        "baseline": f"Baseline, pre-trained agent on the PLC over {cfg.protocol.upper()} (Fig. 4.30)",
        "retrain": f"Re-training on the PLC over {cfg.protocol.upper()} (Fig. 4.31)",
        "test": "Test, re-trained agent on the PLC (Fig. 4.32)",
    }
    for stage, log in logs.items():
        r = np.asarray(log.returns)
        fig, ax = plt.subplots(figsize=(6.4, 3.2), dpi=90)
        ax.plot(np.arange(1, len(r) + 1), r, lw=0.4, color="tab:blue", alpha=0.5, label="episode return")
        if len(r) >= 10:
            w = min(100, len(r))
            ax.plot(
                np.arange(w, len(r) + 1),
                np.convolve(r, np.ones(w) / w, "valid"),
                color="tab:red",
                label=f"mean of {w}",
            )
        ax.set(xlabel="episode", ylabel="return")
        ax.set_title(f"{titles[stage]}: {log.success_rate:.1%} success", fontsize=9)
        ax.legend(loc="lower right", fontsize=7)
        fig.tight_layout()
        fig.savefig(out / f"{stage}.png")
        plt.close(fig)
    rows = [logs[s].row() for s in STAGES if s in logs]
    lines = [
        "| stage | episodes | success | mean return | agent steps/s | wall (s) | updates | stopped |",
        "|---|---|---|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['stage']} | {r['episodes']} | {r['success_rate']:.1%} | {r['mean_return']:.0f} | "
        f"{r['agent_steps_per_s']:.0f} | {r['wall_s']:.0f} | {r['updates']} | {r['stopped']} |"
        for r in rows
    ]
    (out / "results.md").write_text("\n".join(lines) + "\n")
    (out / "results.json").write_text(
        json.dumps({"rows": rows, "ppo": asdict(ppo_cfg), "protocol": cfg.protocol}, indent=1)
    )


def run_plc_cli(path: Path, resume: bool, progress: bool, output_dir: Path | None) -> None:
    """``cosim train`` for a ``kind: plc_grid`` config: run, print the table and the RESULT line."""
    import typer

    cfg = load_plc_grid_config(path, {"output_dir": str(output_dir)} if output_dir else None)
    res = run_plc_pipeline(cfg, resume=resume, progress=progress)
    typer.echo((res.out_dir / "results.md").read_text())
    typer.echo(f"outputs in {res.out_dir}")
    typer.echo(res.line())
