"""Training configurations: the typed contents of ``scenarios/train_*.yaml`` (pydantic).

Training configs live here, not in ``cosim/scenario.py``: a training is not a co-simulation
scenario (it has no participants or connections), and ``cosim train`` validates these models.
``load_train_config(path)`` reports every problem at once, naming the file and the field.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from cosim.errors import Problem, ScenarioError


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class A2CSection(_Strict):
    """A2C with experience replay (agents.algos.a2c_er.A2CConfig); unset fields keep the reference's."""

    actor_hidden: list[int] | None = Field(None, description="Hidden widths of the actor (ref.: 30, 30).")
    critic_hidden: list[int] | None = Field(None, description="Hidden widths of the critic (ref.: 35, 35).")
    buffer_size: int | None = Field(None, gt=0, description="FIFO replay length (reference: 100).")
    batch_size: int | None = Field(None, gt=0, description="Batch drawn per update (reference: 50).")
    gamma: float | None = Field(None, gt=0, le=1, description="Discount factor (reference: 0.99).")
    lr_actor: float | None = Field(None, gt=0, description="Actor learning rate (reference: 5e-5).")
    lr_critic: float | None = Field(None, gt=0, description="Critic learning rate (reference: 5e-5).")
    entropy_coef: float | None = Field(None, ge=0, description="Entropy bonus (reference: 0).")


class PPOSection(_Strict):
    """PPO from stable-baselines3 (agents.algos.ppo): a preset plus overrides."""

    preset: str = Field("small_sub_agent", description="reference_sub_agent, reference_master, "
                        "small_sub_agent or small_master.")
    total_steps: int = Field(200_000, gt=0, description="Environment steps to train at most.")
    overrides: dict[str, Any] = Field(default_factory=dict, description="Fields of PPOConfig to change, e.g. "
                                      "{gamma: 0.9, n_steps: 500}.")
    ent_coef_after: tuple[int, float] | None = Field(
        None, description="[steps, value]: from this many steps on the entropy coefficient is value.")


class ACRLSection(_Strict):
    """Distributed ACRL (agents.algos.acrl): k environment processes around one A2C learner."""

    k: int = Field(2, ge=1, description="Number of environment processes.")
    episodes_per_env: int = Field(150, gt=0, description="Episodes each environment runs (reference: 150).")
    step_delay_s: float = Field(0.0, ge=0, description="Sleep per environment step (a slow solver stand-in).")


class ScheduleSection(_Strict):
    """Iterative learning schedule (agents.schedule, 4.3.2); unset fields keep the reference's values."""

    complex_env: str = Field("PSMSingleActuationComplex-v0", description="Environment of the complex stage "
                             "(same spaces as env).")
    width: int | None = Field(None, gt=0, description="Initial width n of every hidden layer (default: d).")
    actor_layers: int = Field(2, ge=1, description="Initial hidden layers of the actor m_a.")
    width_step: int = Field(2, gt=0, description="Growth of n on a failure.")
    width_max: int = Field(128, gt=0, description="n_max: then a new layer of width d is added.")
    simple_max_episodes: int = Field(5000, gt=0, description="Episodes on the simplified env before growing.")
    complex_episodes: int = Field(150, gt=0, description="Episodes on the complex env per attempt.")
    max_attempts: int = Field(20, gt=0, description="Growth steps at most before giving up.")
    algo: Literal["a2c", "ppo"] = Field("a2c", description="Learner of the stages: a2c (the reference's, "
                                         "a2c section) or ppo (ppo section; hidden sizes from the schedule).")
    complex_target_success: float = Field(0.5, ge=0, le=1, description="Greedy success rate that passes "
                                          "the complex stage (the reference: 'successful runs').")


class EvalSection(_Strict):
    """Greedy evaluation during and after training."""

    episodes: int = Field(20, gt=0, description="Seeded greedy episodes per evaluation during training.")
    every: int = Field(100, gt=0, description="Evaluate every this many training episodes.")
    target_success: float = Field(0.95, ge=0, le=1, description="Stop (and call the stage a success) at this "
                                  "greedy success rate.")
    final_episodes: int = Field(100, gt=0, description="Greedy episodes of the final evaluation.")
    seed: int = Field(10_000, description="First seed of the evaluation episodes (disjoint from training).")


class TrainConfig(_Strict):
    """One training run: ``cosim train scenarios/train_NAME.yaml``."""

    name: str = Field(..., description="Name of the run; outputs go to results/train/NAME.")
    algo: Literal["a2c", "acrl", "ppo", "schedule"] = Field(..., description="Training procedure.")
    env: str = Field(..., description="Gymnasium id of the environment, e.g. PSMSingleActuationSimple-v0.")
    env_kwargs: dict[str, Any] = Field(default_factory=dict, description="Keyword arguments of gym.make.")
    episodes: int = Field(5000, gt=0, description="Training episodes at most (a2c, acrl: per environment).")
    seed: int = Field(0, description="Seed of the networks and the first training episode.")
    explore_episodes: int = Field(0, ge=0, description="First episodes run with explore_env_kwargs "
                                  "(an exploration phase, as the reference's first 1000 master episodes).")
    explore_env_kwargs: dict[str, Any] = Field(default_factory=dict, description="env_kwargs overrides "
                                               "during exploration, e.g. {violation_ends_episode: false}.")
    stop_at_success: bool = Field(True, description="Stop when the greedy evaluation reaches target_success.")
    output_dir: str | None = Field(None, description="Where logs, curves and checkpoints go "
                                   "(default results/train/NAME).")
    policy_dir: str | None = Field(None, description="Where the final policy is written (default "
                                   "OUTPUT_DIR/policy); agents/pretrained/NAME for the shipped ones.")
    checkpoint_every: int = Field(200, gt=0, description="Checkpoint every this many episodes (ppo: 10k "
                                  "steps).")
    torch_threads: int = Field(1, gt=0, description="torch.set_num_threads; 1 on shared 2-core machines.")
    a2c: A2CSection = Field(default_factory=A2CSection, description="A2C hyperparameters (a2c, acrl, "
                            "schedule).")
    ppo: PPOSection = Field(default_factory=PPOSection, description="PPO settings (ppo).")
    acrl: ACRLSection = Field(default_factory=ACRLSection, description="Distributed ACRL settings (acrl).")
    schedule: ScheduleSection = Field(default_factory=ScheduleSection, description="Schedule settings.")
    eval: EvalSection = Field(default_factory=EvalSection, description="Evaluation settings.")

    def out_dir(self) -> Path:
        """The output directory of this run."""
        return Path(self.output_dir) if self.output_dir else Path("results") / "train" / self.name

    def final_policy_dir(self) -> Path:
        """Where the trained policy is written."""
        return Path(self.policy_dir) if self.policy_dir else self.out_dir() / "policy"


def load_train_config(path: str | Path) -> TrainConfig:
    """Read and validate a training YAML; every problem is reported at once (ScenarioError)."""
    path = Path(path)
    if not path.is_file():
        raise ScenarioError([Problem(str(path), "(file)", "no such file; training configs are "
                                     "scenarios/train_*.yaml")])
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ScenarioError([Problem(str(path), "(yaml)", str(exc))]) from exc
    if not isinstance(data, dict):
        raise ScenarioError([Problem(str(path), "(top level)", "expected a mapping of fields")])
    try:
        cfg = TrainConfig.model_validate(data)
    except ValidationError as exc:
        raise ScenarioError([Problem(str(path), ".".join(str(p) for p in err["loc"]) or "(top level)",
                                     err["msg"]) for err in exc.errors()]) from exc
    import gymnasium as gym

    import agents.envs  # noqa: F401  (registers the environments)

    problems = [Problem(str(path), field, f"unknown environment {env_id!r}; registered PSM environments: "
                        + ", ".join(sorted(k for k in gym.registry if k.startswith("PSM"))))
                for field, env_id in (("env", cfg.env), ("schedule.complex_env", cfg.schedule.complex_env))
                if env_id not in gym.registry and (field == "env" or cfg.algo == "schedule")]
    if cfg.algo == "ppo":
        from agents.algos.ppo import PRESETS, PPOConfig

        if cfg.ppo.preset not in PRESETS:
            problems.append(Problem(str(path), "ppo.preset", f"unknown preset {cfg.ppo.preset!r}; choose "
                                    "one of " + ", ".join(PRESETS)))
        bad = sorted(set(cfg.ppo.overrides) - set(PPOConfig.__dataclass_fields__))
        if bad:
            problems.append(Problem(str(path), "ppo.overrides", f"unknown field(s) {', '.join(bad)}; known: "
                                    + ", ".join(PPOConfig.__dataclass_fields__)))
    if problems:
        raise ScenarioError(problems)
    return cfg
