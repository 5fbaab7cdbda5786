"""Training runs of PPO (stable-baselines3) with our logs, evaluations, checkpoints and resume."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv
from tqdm import tqdm

from agents.algos.ppo import base_envs, make_ppo, preset, wrap_vec_env
from agents.config import TrainConfig
from agents.evaluate import EvalResult
from agents.train import EpisodeLogger, TrainSummary, _log_eval, greedy_eval, make_env

CHECKPOINT = "checkpoint.zip"
CHECKPOINT_STEPS = 10_000
BEST = "best.zip"


class _LogCallback(BaseCallback):
    """Per-episode CSV rows, progress bar, periodic greedy evaluation, checkpoints, early stop."""

    def __init__(self, cfg: TrainConfig, out: Path, logger: EpisodeLogger, bar: tqdm):
        super().__init__()
        self.cfg, self.out, self.ep_logger, self.bar = cfg, out, logger, bar
        self.next_eval = (logger.count // cfg.eval.every + 1) * cfg.eval.every
        self.last_ckpt = 0
        self.reached = False
        self.last_eval: EvalResult | None = None
        self.best_rate = -1.0
        self.exploring = False

    def _on_training_start(self) -> None:
        self._set_exploration(self.ep_logger.count < self.cfg.explore_episodes)

    def _set_exploration(self, on: bool) -> None:
        """Apply explore_env_kwargs to every training env (or restore env_kwargs/defaults)."""
        self.exploring = on
        for env in base_envs(self.training_env):
            base = env.unwrapped
            for key, value in self.cfg.explore_env_kwargs.items():
                setattr(base, key, value if on else self.cfg.env_kwargs.get(key, getattr(base.params, key)))

    def _on_step(self) -> bool:
        self.bar.update(self.training_env.num_envs)
        after = self.cfg.ppo.ent_coef_after
        if after is not None and self.num_timesteps >= after[0] and self.model.ent_coef != after[1]:
            self.model.ent_coef = float(after[1])
            self.bar.write(f"entropy coefficient {after[1]} from {self.num_timesteps} steps on")
        for info in self.locals["infos"]:
            ep = info.get("episode")
            if ep is not None:
                self.ep_logger.log(float(ep["r"]), int(ep["l"]), bool(info.get("success", False)))
        if self.exploring and self.ep_logger.count >= self.cfg.explore_episodes:
            self._set_exploration(False)
            self.bar.write(f"exploration phase over after {self.ep_logger.count} episodes")
        self.bar.set_postfix(self.ep_logger.postfix())
        if self.num_timesteps - self.last_ckpt >= CHECKPOINT_STEPS:
            self.save_checkpoint()
        if self.ep_logger.count >= self.next_eval:
            self.next_eval += self.cfg.eval.every
            res = greedy_eval(lambda o: self.model.predict(o, deterministic=True)[0], self.cfg,
                              self.cfg.eval.episodes)
            _log_eval(self.out / "eval.csv", self.ep_logger.count, res)
            self.bar.write(f"episode {self.ep_logger.count} ({self.num_timesteps} steps): greedy success "
                           f"{res.success_rate:.2f}, mean return {res.mean_return:.1f}")
            self.last_eval = res
            if res.success_rate > self.best_rate:  # keep the best evaluated model (SB3's EvalCallback idea)
                self.best_rate = res.success_rate
                self.model.save(self.out / BEST)
            if self.cfg.stop_at_success and res.success_rate >= self.cfg.eval.target_success:
                self.reached = True
                return False
        return True

    def save_checkpoint(self) -> None:
        """Model (with optimiser state) and the counters, so that --resume continues here."""
        self.last_ckpt = self.num_timesteps
        self.model.save(self.out / CHECKPOINT)
        (self.out / "checkpoint.json").write_text(json.dumps({"steps": self.num_timesteps,
                                                              "episodes": self.ep_logger.count}))


def train_ppo_run(cfg: TrainConfig, out: Path, resume: bool, progress: bool) -> TrainSummary:
    """PPO on ``cfg.env`` until ``ppo.total_steps`` or the target success rate."""
    from stable_baselines3 import PPO

    pcfg = preset(cfg.ppo.preset, **{"seed": cfg.seed, **cfg.ppo.overrides})
    vec = DummyVecEnv([lambda: Monitor(make_env(cfg), info_keywords=("success",))
                       for _ in range(pcfg.n_envs)])
    vec.seed(cfg.seed)
    vec = wrap_vec_env(pcfg, vec)
    ckpt = out / CHECKPOINT
    model = PPO.load(ckpt, env=vec, device="cpu") if resume and ckpt.exists() else make_ppo(pcfg, vec)
    logger = EpisodeLogger(out / "log.csv", append=resume and ckpt.exists())
    done = model.num_timesteps
    bar = tqdm(total=cfg.ppo.total_steps, initial=done, desc=cfg.name, unit="step", disable=not progress,
               dynamic_ncols=True)
    cb = _LogCallback(cfg, out, logger, bar)
    if cfg.ppo.total_steps > done:
        model.learn(cfg.ppo.total_steps - done, callback=cb, reset_num_timesteps=False)
    bar.close()
    cb.save_checkpoint()
    notes = []
    total_steps = int(model.num_timesteps)
    last_rate = cb.last_eval.success_rate if cb.last_eval else -1.0
    if (out / BEST).exists() and cb.best_rate > last_rate:
        model = PPO.load(out / BEST, device="cpu")
        notes.append(f"final policy: the best evaluated model ({cb.best_rate:.2f} greedy on "
                     f"{cfg.eval.episodes} episodes, the last one had {last_rate:.2f})")
    final = greedy_eval(lambda o: model.predict(o, deterministic=True)[0], cfg, cfg.eval.final_episodes)
    _log_eval(out / "eval.csv", logger.count, final, "final")
    pol = cfg.final_policy_dir()
    save_ppo_policy(cfg, model, pol, final, logger.count, asdict(pcfg), env_steps=total_steps)
    notes += ["target success reached"] if cb.reached else []
    return TrainSummary(cfg.name, logger.count, total_steps, 0.0, final, pol, notes)


class _StageCallback(BaseCallback):
    """One schedule stage: log episodes, evaluate every eval.every episodes, stop at success or budget."""

    def __init__(self, cfg: TrainConfig, out: Path, logger: EpisodeLogger, bar: tqdm, env_id: str,
                 stage: str, max_episodes: int):
        super().__init__()
        self.cfg, self.out, self.ep_logger, self.bar = cfg, out, logger, bar
        self.env_id, self.stage, self.max_episodes = env_id, stage, max_episodes
        self.start = logger.count
        self.next_eval = cfg.eval.every
        self.reached = False
        self.explore = stage == "simple" and cfg.explore_episodes > 0

    def _on_training_start(self) -> None:
        self._apply(self.explore)

    def _apply(self, on: bool) -> None:
        for env in base_envs(self.training_env):
            base = env.unwrapped
            for key, value in self.cfg.explore_env_kwargs.items():
                setattr(base, key, value if on else self.cfg.env_kwargs.get(key, getattr(base.params, key)))

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            ep = info.get("episode")
            if ep is not None:
                self.ep_logger.log(float(ep["r"]), int(ep["l"]), bool(info.get("success", False)),
                                   stage=self.stage)
                self.bar.update(1)
        done = self.ep_logger.count - self.start
        if self.explore and done >= self.cfg.explore_episodes:
            self.explore = False
            self._apply(False)
        if done >= self.next_eval:
            self.next_eval += self.cfg.eval.every
            res = greedy_eval(lambda o: self.model.predict(o, deterministic=True)[0], self.cfg,
                              self.cfg.eval.episodes, self.env_id)
            _log_eval(self.out / "eval.csv", self.ep_logger.count, res, self.stage)
            self.bar.write(f"[{self.stage}] episode {self.ep_logger.count}: greedy success "
                           f"{res.success_rate:.2f}, mean return {res.mean_return:.1f}")
            if res.success_rate >= self.cfg.eval.target_success:
                self.reached = True
                return False
        return done < self.max_episodes


def ppo_stage_functions(cfg: TrainConfig, out: Path, progress: bool):
    """make_agent, train_stage and save for schedule stages trained with PPO (sizes from the schedule)."""
    base = preset(cfg.ppo.preset, **{"seed": cfg.seed, **cfg.ppo.overrides})
    logger = EpisodeLogger(out / "log.csv", append=False)
    counters = {"steps": 0}  # over every network tried

    def vec(env_id: str):
        env_cfg = cfg.model_copy(update={"env": env_id})
        return wrap_vec_env(base, DummyVecEnv([lambda: Monitor(make_env(env_cfg), info_keywords=("success",))
                                               for _ in range(base.n_envs)]))

    def make_agent(actor: list[int], critic: list[int]):
        pcfg = preset(cfg.ppo.preset, **{**asdict(base), "actor_hidden": actor, "critic_hidden": critic})
        return make_ppo(pcfg, vec(cfg.env))

    def train_stage(model, env_id: str, max_episodes: int) -> bool:
        stage = "simple" if env_id == cfg.env else "complex"
        model.set_env(vec(env_id))
        arch = model.policy.net_arch
        bar = tqdm(total=max_episodes, desc=f"{cfg.name} {stage} {arch}", disable=not progress,
                   dynamic_ncols=True)
        cb = _StageCallback(cfg, out, logger, bar, env_id, stage, max_episodes)
        before = model.num_timesteps
        model.learn(cfg.ppo.total_steps, callback=cb, reset_num_timesteps=False)
        counters["steps"] += model.num_timesteps - before
        bar.close()
        target = cfg.eval.target_success if stage == "simple" else cfg.schedule.complex_target_success
        res = greedy_eval(lambda o: model.predict(o, deterministic=True)[0], cfg, cfg.eval.episodes, env_id)
        _log_eval(out / "eval.csv", logger.count, res, stage)
        return cb.reached and stage == "simple" or res.success_rate >= target

    def save(result):
        model = result.agent
        final = greedy_eval(lambda o: model.predict(o, deterministic=True)[0], cfg, cfg.eval.final_episodes)
        _log_eval(out / "eval.csv", logger.count, final, "final")
        pol = cfg.final_policy_dir()
        extra = {"schedule": {"success": result.success, "actor": result.arch.actor,
                              "critic": result.arch.critic,
                              "growth_steps": sum(1 for st in result.steps if not st.success)}}
        sizes = {"actor_hidden": result.arch.actor, "critic_hidden": result.arch.critic}
        save_ppo_policy(cfg, model, pol, final, logger.count, asdict(base) | sizes, extra)
        return final, pol, logger.count, counters["steps"]

    return make_agent, train_stage, save


def save_ppo_policy(cfg: TrainConfig, model, pol: Path, final: EvalResult, episodes: int, ppo_cfg: dict,
                    extra: dict | None = None, env_steps: int | None = None) -> None:
    """Write a PPO model as a policy directory (agents.policy)."""
    from agents.policy import write_policy_meta

    pol.mkdir(parents=True, exist_ok=True)
    model.save(pol / "model.zip", exclude=["env", "_last_obs", "_last_episode_starts", "ep_info_buffer",
                                           "ep_success_buffer"])
    write_policy_meta(pol, {"algo": "ppo", "weights": "model.zip", "env_id": cfg.env,
                            "env_kwargs": cfg.env_kwargs, "name": cfg.name, "ppo": ppo_cfg,
                            "trained": {"episodes": episodes,
                                        "env_steps": int(env_steps if env_steps is not None
                                                         else model.num_timesteps),
                                        "eval_success_rate": final.success_rate,
                                        "eval_episodes": final.episodes}, **(extra or {})})
