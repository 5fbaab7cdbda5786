"""Advantage actor-critic with experience replay (reference 3.2.4, 4.4.3).

After every environment step the transition goes into a FIFO replay buffer (100 by default);
a random batch (50) of it updates the critic on the TD error and the actor on
``-log pi(a|s) * A`` with the advantage ``A = r + gamma V(s') - V(s)`` (eq. 4.5). Separate
actor and critic networks, ReLU hidden layers, he_uniform initialisation, Adam, softmax actor.

``A2CERAgent`` is the learner (also used by the distributed ACRL in ``acrl.py``);
``train_a2c`` is the episode loop on one environment.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from agents.algos.nets import mlp


@dataclass
class A2CConfig:
    """Hyperparameters; the defaults are the reference's (4.4.3)."""

    actor_hidden: list[int] = field(default_factory=lambda: [30, 30])
    """Hidden layer widths of the actor (the reference's schedule ended on 30 neurons per layer)."""
    critic_hidden: list[int] = field(default_factory=lambda: [35, 35])
    """Hidden layer widths of the critic (35 neurons per layer)."""
    buffer_size: int = 100
    """Length of the FIFO replay buffer."""
    batch_size: int = 50
    """Transitions drawn from the buffer for each update."""
    gamma: float = 0.99
    """Discount factor."""
    lr_actor: float = 5e-5
    """Adam learning rate of the actor."""
    lr_critic: float = 5e-5
    """Adam learning rate of the critic."""
    entropy_coef: float = 0.0
    """Weight of an entropy bonus on the actor (0 in the reference)."""
    max_grad_norm: float | None = None
    """Gradient norm clip per update (None: no clipping, as the reference)."""
    seed: int = 0
    """Seed of torch, the replay sampling and the action sampling."""


class ReplayBuffer:
    """FIFO replay of (s, a, r, s', terminal) in preallocated arrays: the oldest is overwritten."""

    def __init__(self, size: int, obs_dim: int):
        self.size = size
        self.obs = np.zeros((size, obs_dim), np.float32)
        self.next_obs = np.zeros((size, obs_dim), np.float32)
        self.act = np.zeros(size, np.int64)
        self.rew = np.zeros(size, np.float32)
        self.term = np.zeros(size, np.float32)
        self.count = 0  # transitions ever stored

    def __len__(self) -> int:
        return min(self.count, self.size)

    def append(self, item) -> None:
        """Store one transition (obs, action, reward, next_obs, terminal)."""
        i = self.count % self.size
        self.obs[i], self.act[i], self.rew[i], self.next_obs[i], self.term[i] = item
        self.count += 1

    def sample(self, n: int, rng: random.Random):
        """``n`` distinct random transitions as torch tensors."""
        idx = np.asarray(rng.sample(range(len(self)), n))
        return (torch.from_numpy(self.obs[idx]), torch.from_numpy(self.act[idx]),
                torch.from_numpy(self.rew[idx]), torch.from_numpy(self.next_obs[idx]),
                torch.from_numpy(self.term[idx]))

    def state_dict(self) -> dict:
        """Arrays and counter, for checkpoints."""
        return {k: getattr(self, k).copy() for k in ("obs", "next_obs", "act", "rew", "term")} | {
            "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        """Restore a ``state_dict``."""
        for k in ("obs", "next_obs", "act", "rew", "term"):
            getattr(self, k)[...] = state[k]
        self.count = int(state["count"])


class A2CERAgent:
    """One actor-critic learner with a FIFO replay buffer; it knows nothing of where samples come from."""

    def __init__(self, obs_dim: int, n_actions: int, config: A2CConfig | None = None):
        self.cfg = config if config is not None else A2CConfig()
        torch.manual_seed(self.cfg.seed)
        self.rng = random.Random(self.cfg.seed)
        self.obs_dim, self.n_actions = int(obs_dim), int(n_actions)
        self.actor = mlp(obs_dim, self.cfg.actor_hidden, n_actions)
        self.critic = mlp(obs_dim, self.cfg.critic_hidden, 1)
        # one Adam with a parameter group each: the same as two optimisers, at half the overhead
        self.opt = torch.optim.Adam([{"params": self.actor.parameters(), "lr": self.cfg.lr_actor},
                                     {"params": self.critic.parameters(), "lr": self.cfg.lr_critic}],
                                    foreach=True)
        self.buffer = ReplayBuffer(self.cfg.buffer_size, obs_dim)
        self.updates = 0

    def act(self, obs: np.ndarray, deterministic: bool = False) -> int:
        """Sample an action from the softmax policy (or take the most probable one)."""
        with torch.no_grad():
            logits = self.actor(torch.as_tensor(obs, dtype=torch.float32).unsqueeze(0))[0]
        if deterministic:
            return int(torch.argmax(logits))
        probs = torch.softmax(logits, -1).numpy().astype(float)
        return self.rng.choices(range(self.n_actions), weights=probs)[0]

    def observe(self, obs, action: int, reward: float, next_obs, terminal: bool) -> dict[str, float]:
        """Store one transition (``terminal``: no bootstrap from ``next_obs``) and update once."""
        self.buffer.append((obs, action, reward, next_obs, terminal))
        return self.update()

    def update(self) -> dict[str, float]:
        """One actor and one critic step on a random batch of the replay buffer."""
        obs, act, rew, nxt, term = self.buffer.sample(min(self.cfg.batch_size, len(self.buffer)), self.rng)
        value = self.critic(obs).squeeze(-1)
        with torch.no_grad():
            target = rew + self.cfg.gamma * (1.0 - term) * self.critic(nxt).squeeze(-1)
        advantage = target - value
        critic_loss = advantage.pow(2).mean()
        logp = torch.log_softmax(self.actor(obs), dim=-1)
        actor_loss = -(logp.gather(1, act.unsqueeze(1)).squeeze(1) * advantage.detach()).mean()
        if self.cfg.entropy_coef:
            actor_loss = actor_loss + self.cfg.entropy_coef * (logp.exp() * logp).sum(-1).mean()
        # the actor's loss does not reach the critic (detached advantage) and vice versa, so one
        # backward pass of the sum gives each network its own gradient
        self.opt.zero_grad()
        (critic_loss + actor_loss).backward()
        if self.cfg.max_grad_norm is not None:
            nn.utils.clip_grad_norm_(self.actor.parameters(), self.cfg.max_grad_norm)
            nn.utils.clip_grad_norm_(self.critic.parameters(), self.cfg.max_grad_norm)
        self.opt.step()
        self.updates += 1
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss.item()}

    # ----------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        """Everything to resume training: networks, optimisers, replay buffer, RNG states."""
        return {"config": asdict(self.cfg), "obs_dim": self.obs_dim, "n_actions": self.n_actions,
                "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
                "opt": self.opt.state_dict(),
                "buffer": self.buffer.state_dict(), "updates": self.updates, "rng": self.rng.getstate(),
                "torch_rng": torch.get_rng_state()}

    def load_state_dict(self, state: dict) -> None:
        """Restore a ``state_dict``."""
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.opt.load_state_dict(state["opt"])
        self.buffer.load_state_dict(state["buffer"])
        self.updates = state["updates"]
        self.rng.setstate(state["rng"])
        torch.set_rng_state(state["torch_rng"])

    def net_meta(self) -> dict:
        """The network description written into policy.json."""
        return {"obs_dim": self.obs_dim, "n_actions": self.n_actions,
                "actor": list(self.cfg.actor_hidden), "critic": list(self.cfg.critic_hidden)}

    def save_policy(self, path: Path, meta: dict) -> None:
        """Write the actor as a policy directory (``agents.policy``)."""
        from agents.policy import write_policy_meta

        path.mkdir(parents=True, exist_ok=True)
        torch.save(self.actor.state_dict(), path / "actor.pt")
        write_policy_meta(path, {"algo": "a2c", "weights": "actor.pt", "net": self.net_meta(), **meta})


@dataclass
class EpisodeLog:
    """What one training episode gave."""

    episode: int
    ret: float
    length: int
    success: bool
    env: int = 0


def run_episode(agent: A2CERAgent, env, seed: int | None, learn: bool = True,
                deterministic: bool = False) -> EpisodeLog:
    """One episode: act, store, update after every step (the loop of 4.4.3)."""
    obs, _ = env.reset(seed=seed)
    ret, length, info = 0.0, 0, {}
    while True:
        action = agent.act(obs, deterministic=deterministic)
        nxt, reward, terminated, truncated, info = env.step(action)
        if learn:
            agent.observe(obs, action, reward, nxt, terminated)
        ret += reward
        length += 1
        obs = nxt
        if terminated or truncated:
            return EpisodeLog(episode=-1, ret=ret, length=length, success=bool(info.get("success", False)))


def train_a2c(agent: A2CERAgent, env, episodes: int, seed: int = 0, start_episode: int = 0,
              on_episode: Callable[[EpisodeLog], bool | None] | None = None) -> list[EpisodeLog]:
    """Train for ``episodes`` episodes; ``on_episode`` may return True to stop early."""
    logs = []
    for ep in range(start_episode, start_episode + episodes):
        log = run_episode(agent, env, seed=seed + ep)
        log.episode = ep
        logs.append(log)
        if on_episode is not None and on_episode(log):
            break
    return logs
