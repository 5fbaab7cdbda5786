"""Training runs of A2C with experience replay, distributed ACRL and the iterative schedule."""

from __future__ import annotations

import pickle
from pathlib import Path

from tqdm import tqdm

from agents.algos.a2c_er import A2CConfig, A2CERAgent, EpisodeLog, run_episode
from agents.config import TrainConfig
from agents.evaluate import EvalResult
from agents.train import EpisodeLogger, TrainSummary, _log_eval, greedy_eval, make_env


def a2c_config(cfg: TrainConfig, **fixed) -> A2CConfig:
    """The A2CConfig of a run: reference defaults, the YAML's a2c section, then ``fixed``."""
    given = {k: v for k, v in cfg.a2c.model_dump().items() if v is not None}
    return A2CConfig(**{**given, "seed": cfg.seed, **fixed})


def new_agent(cfg: TrainConfig, **fixed) -> A2CERAgent:
    """An A2C learner sized for ``cfg.env``."""
    env = make_env(cfg)
    obs_dim, n_actions = env.observation_space.shape[0], env.action_space.n
    env.close()
    return A2CERAgent(obs_dim, n_actions, a2c_config(cfg, **fixed))


def _policy_meta(cfg: TrainConfig, algo: str, final: EvalResult | None, episodes: int) -> dict:
    return {"algo": algo, "env_id": cfg.env, "env_kwargs": cfg.env_kwargs, "name": cfg.name,
            "trained": {"episodes": episodes,
                        "eval_success_rate": final.success_rate if final else None,
                        "eval_episodes": final.episodes if final else None}}


class _Progress:
    """Shared bookkeeping of an episode loop: log, bar, periodic evaluation, checkpoints."""

    def __init__(self, cfg: TrainConfig, out: Path, agent: A2CERAgent, logger: EpisodeLogger,
                 bar: tqdm, stage: str = "train", env_id: str | None = None):
        self.cfg, self.out, self.agent, self.logger, self.bar = cfg, out, agent, logger, bar
        self.stage, self.env_id = stage, env_id
        self.episodes = 0
        self.steps = 0
        self.best: EvalResult | None = None

    def __call__(self, log: EpisodeLog) -> bool:
        """Record one episode; True when the target success rate is reached."""
        self.episodes += 1
        self.steps += log.length
        self.logger.log(log.ret, log.length, log.success, env=log.env, stage=self.stage)
        self.bar.update(1)
        self.bar.set_postfix(self.logger.postfix())
        if self.episodes % self.cfg.checkpoint_every == 0:
            self.checkpoint()
        if self.episodes % self.cfg.eval.every == 0:
            res = greedy_eval(lambda o: self.agent.act(o, deterministic=True), self.cfg,
                              self.cfg.eval.episodes, self.env_id)
            _log_eval(self.out / "eval.csv", self.logger.count, res, self.stage)
            self.bar.write(f"[{self.stage}] episode {self.logger.count}: greedy success "
                           f"{res.success_rate:.2f}, mean return {res.mean_return:.1f}")
            self.best = res
            return self.cfg.stop_at_success and res.success_rate >= self.cfg.eval.target_success
        return False

    def checkpoint(self) -> None:
        """Agent (networks, optimisers, replay, RNG) and the episode counter."""
        tmp = self.out / "checkpoint.pkl.tmp"  # written aside, then renamed: never half a checkpoint
        tmp.write_bytes(pickle.dumps({"agent": self.agent.state_dict(), "episodes": self.logger.count}))
        tmp.replace(self.out / "checkpoint.pkl")


def train_a2c_run(cfg: TrainConfig, out: Path, resume: bool, progress: bool) -> TrainSummary:
    """A2C (one environment) or distributed ACRL (k processes) as the config says."""
    agent = new_agent(cfg)
    start = 0
    ckpt = out / "checkpoint.pkl"
    if resume and ckpt.exists():
        state = pickle.loads(ckpt.read_bytes())
        agent.load_state_dict(state["agent"])
        start = int(state["episodes"])
    logger = EpisodeLogger(out / "log.csv", append=resume and start > 0)
    total = cfg.episodes * (cfg.acrl.k if cfg.algo == "acrl" else 1)
    bar = tqdm(total=total, initial=start, desc=cfg.name, disable=not progress, dynamic_ncols=True)
    prog = _Progress(cfg, out, agent, logger, bar)
    prog.episodes = start
    notes = []
    if cfg.algo == "a2c":
        env = make_env(cfg)
        explore_env = make_env(cfg.model_copy(update={"env_kwargs": {**cfg.env_kwargs,
                                                                     **cfg.explore_env_kwargs}}))
        for ep in range(start, cfg.episodes):
            log = run_episode(agent, explore_env if ep < cfg.explore_episodes else env, seed=cfg.seed + ep)
            if prog(log):
                notes.append(f"target success reached after {ep + 1} episodes")
                break
        env.close()
        explore_env.close()
    else:
        from agents.algos.acrl import EnvSpec, train_acrl

        spec = EnvSpec(cfg.env, cfg.env_kwargs, cfg.acrl.step_delay_s)
        left = max(cfg.episodes - start // max(cfg.acrl.k, 1), 1)
        stats = train_acrl(agent, spec, cfg.acrl.k, left, seed=cfg.seed + start, on_episode=prog)
        notes.append(f"acrl k={cfg.acrl.k}: {stats.env_steps} env steps at {stats.steps_per_s:.1f} steps/s")
    bar.close()
    prog.checkpoint()
    final = greedy_eval(lambda o: agent.act(o, deterministic=True), cfg, cfg.eval.final_episodes)
    _log_eval(out / "eval.csv", logger.count, final, "final")
    pol = cfg.final_policy_dir()
    agent.save_policy(pol, _policy_meta(cfg, cfg.algo, final, logger.count))
    return TrainSummary(cfg.name, logger.count, prog.steps, 0.0, final, pol, notes)


def train_schedule_run(cfg: TrainConfig, out: Path, resume: bool, progress: bool) -> TrainSummary:
    """The iterative learning schedule (4.3.2) with A2C or PPO stages; each stage and growth is logged."""
    from agents.schedule import ScheduleConfig, run_schedule

    s = cfg.schedule
    if s.algo == "ppo":
        from agents.train_ppo import ppo_stage_functions

        make_agent, train_stage, save = ppo_stage_functions(cfg, out, progress)
    else:
        make_agent, train_stage, save = a2c_stage_functions(cfg, out, progress)
    env = make_env(cfg)
    obs_dim = env.observation_space.shape[0]
    env.close()
    scfg = ScheduleConfig(obs_dim=obs_dim, width=s.width, actor_layers=s.actor_layers,
                          width_step=s.width_step, width_max=s.width_max,
                          simple_max_episodes=s.simple_max_episodes, complex_episodes=s.complex_episodes,
                          max_attempts=s.max_attempts)

    def on_step(st) -> None:
        verdict = "success" if st.success else "failure"
        tqdm.write(f"schedule: attempt {st.attempt} {st.stage} actor {st.actor} critic {st.critic} -> "
                   f"{verdict} {st.note}")

    result = run_schedule(scfg, cfg.env, s.complex_env, make_agent, train_stage,
                          log_path=out / "schedule.csv", on_step=on_step)
    final, pol, episodes, steps = save(result)
    notes = [f"schedule {'succeeded' if result.success else 'gave up'} on actor {result.arch.actor} "
             f"critic {result.arch.critic} after {len(result.steps)} stages"]
    return TrainSummary(cfg.name, episodes, steps, 0.0, final, pol, notes)


def a2c_stage_functions(cfg: TrainConfig, out: Path, progress: bool):
    """make_agent, train_stage and save for schedule stages trained with A2C-ER."""
    logger = EpisodeLogger(out / "log.csv", append=False)
    counters = {"steps": 0}

    def make_agent(actor: list[int], critic: list[int]) -> A2CERAgent:
        return new_agent(cfg, actor_hidden=actor, critic_hidden=critic)

    def train_stage(agent: A2CERAgent, env_id: str, max_episodes: int) -> bool:
        stage = "simple" if env_id == cfg.env else "complex"
        bar = tqdm(total=max_episodes, desc=f"{cfg.name} {stage} {agent.cfg.actor_hidden}",
                   disable=not progress, dynamic_ncols=True)
        prog = _Progress(cfg, out, agent, logger, bar, stage=stage, env_id=env_id)
        env = make_env(cfg, env_id)
        explore = cfg.model_copy(update={"env_kwargs": {**cfg.env_kwargs, **cfg.explore_env_kwargs}})
        explore_env = make_env(explore, env_id) if stage == "simple" and cfg.explore_episodes else env
        ok = False
        for ep in range(max_episodes):
            run_env = explore_env if stage == "simple" and ep < cfg.explore_episodes else env
            if prog(run_episode(agent, run_env, seed=cfg.seed + logger.count)):
                ok = True
                break
        env.close()
        bar.close()
        counters["steps"] += prog.steps
        target = cfg.eval.target_success if stage == "simple" else cfg.schedule.complex_target_success
        if not ok or stage == "complex":  # judge the stage by a final evaluation
            res = greedy_eval(lambda o: agent.act(o, deterministic=True), cfg, cfg.eval.episodes, env_id)
            _log_eval(out / "eval.csv", logger.count, res, stage)
            ok = res.success_rate >= target
        return ok

    def save(result):
        agent = result.agent
        final = greedy_eval(lambda o: agent.act(o, deterministic=True), cfg, cfg.eval.final_episodes)
        _log_eval(out / "eval.csv", logger.count, final, "final")
        pol = cfg.final_policy_dir()
        meta = _policy_meta(cfg, "a2c", final, logger.count)
        meta["schedule"] = {"success": result.success, "actor": result.arch.actor,
                            "critic": result.arch.critic,
                            "growth_steps": sum(1 for st in result.steps if not st.success)}
        agent.save_policy(pol, meta)
        return final, pol, logger.count, counters["steps"]

    return make_agent, train_stage, save
