"""Advantage actor-critic with experience replay (reference 3.2.4, 4.4.3).

After every environment step the transition goes into a FIFO replay buffer (100 by default);
a random batch (50) of it updates the critic on the TD error and the actor on
``-log pi(a|s) * A`` with the advantage ``A = r + gamma V(s') - V(s)`` (eq. 4.5). Separate
actor and critic networks, ReLU hidden layers, he_uniform initialisation, Adam, softmax actor.

``A2CERAgent`` is the learner (also used by the distributed ACRL in ``acrl.py``);
``train_a2c`` is the episode loop on one environment.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from agents.algos.nets import MLP, Adam, log_softmax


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
    seed: int = 0
    """Seed of the initial weights, the replay sampling and the action sampling."""


class ReplayBuffer:
    """FIFO replay of (s, a, r, s', terminal) in preallocated arrays: the oldest is overwritten."""

    def __init__(self, size: int, obs_dim: int):
        self.size = size
        self.obs = np.zeros((size, obs_dim))
        self.next_obs = np.zeros((size, obs_dim))
        self.act = np.zeros(size, np.int64)
        self.rew = np.zeros(size)
        self.term = np.zeros(size)
        self.count = 0  # transitions ever stored

    def __len__(self) -> int:
        return min(self.count, self.size)

    def append(self, item) -> None:
        """Store one transition (obs, action, reward, next_obs, terminal)."""
        i = self.count % self.size
        self.obs[i], self.act[i], self.rew[i], self.next_obs[i], self.term[i] = item
        self.count += 1

    def sample(self, n: int, rng: np.random.Generator):
        """``n`` distinct random transitions as arrays (obs, act, rew, next_obs, term)."""
        idx = rng.choice(len(self), size=n, replace=False)
        return self.obs[idx], self.act[idx], self.rew[idx], self.next_obs[idx], self.term[idx]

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
        self.rng = np.random.default_rng(self.cfg.seed)
        self.obs_dim, self.n_actions = int(obs_dim), int(n_actions)
        self.actor = MLP(self.obs_dim, self.cfg.actor_hidden, self.n_actions, self.rng)
        self.critic = MLP(self.obs_dim, self.cfg.critic_hidden, 1, self.rng)
        self.opt_actor = Adam(self.actor.params, self.cfg.lr_actor)
        self.opt_critic = Adam(self.critic.params, self.cfg.lr_critic)
        self.buffer = ReplayBuffer(self.cfg.buffer_size, self.obs_dim)
        self.updates = 0

    def probs(self, obs: np.ndarray) -> np.ndarray:
        """Softmax policy pi(.|s) for one observation."""
        return np.exp(log_softmax(self.actor.forward(np.asarray(obs)[None]))[0])

    def value(self, obs: np.ndarray) -> float:
        """Critic's V(s) for one observation."""
        return float(self.critic.forward(np.asarray(obs)[None])[0, 0])

    def act(self, obs: np.ndarray, deterministic: bool = False) -> int:
        """Sample an action from the softmax policy (or take the most probable one)."""
        logits = self.actor.forward(np.asarray(obs)[None])[0]
        if deterministic:
            return int(np.argmax(logits))
        p = np.exp(log_softmax(logits[None])[0])
        return int(np.searchsorted(np.cumsum(p), self.rng.random() * p.sum()).clip(0, self.n_actions - 1))

    def observe(self, obs, action: int, reward: float, next_obs, terminal: bool) -> dict[str, float]:
        """Store one transition (``terminal``: no bootstrap from ``next_obs``) and update once."""
        self.buffer.append((obs, action, reward, next_obs, terminal))
        return self.update()

    def update(self) -> dict[str, float]:
        """One actor and one critic step on a random batch of the replay buffer (eqs 3.27-3.29)."""
        obs, act, rew, nxt, term = self.buffer.sample(min(self.cfg.batch_size, len(self.buffer)), self.rng)
        n = len(act)
        value, c_inputs = self.critic.forward_cached(obs)
        target = rew + self.cfg.gamma * (1.0 - term) * self.critic.forward(nxt)[:, 0]
        advantage = target - value[:, 0]  # the TD error of eq. 3.29
        critic_loss = float(np.mean(advantage ** 2))
        grad_v = (-2.0 / n * advantage)[:, None]  # d mean(A^2) / dV
        self.opt_critic.step(self.critic.params, self.critic.backward(c_inputs, grad_v))
        logits, a_inputs = self.actor.forward_cached(obs)
        logp = log_softmax(logits)
        p = np.exp(logp)
        # d(-log pi(a|s) A)/dz = (pi - onehot(a)) A, the policy gradient of eq. 3.27
        grad = p.copy()
        grad[np.arange(n), act] -= 1.0
        grad *= advantage[:, None] / n
        actor_loss = float(-np.mean(logp[np.arange(n), act] * advantage))
        if self.cfg.entropy_coef:
            entropy = -(p * logp).sum(axis=1)
            grad += self.cfg.entropy_coef / n * p * (logp + entropy[:, None])  # -c dH/dz
            actor_loss -= self.cfg.entropy_coef * float(entropy.mean())
        self.opt_actor.step(self.actor.params, self.actor.backward(a_inputs, grad))
        self.updates += 1
        return {"critic_loss": critic_loss, "actor_loss": actor_loss}

    # ----------------------------------------------------------- checkpoints
    def state_dict(self) -> dict:
        """Everything to resume training: networks, optimisers, replay buffer, RNG state."""
        return {"config": asdict(self.cfg), "obs_dim": self.obs_dim, "n_actions": self.n_actions,
                "actor": self.actor.state(), "critic": self.critic.state(),
                "opt_actor": self.opt_actor.state(), "opt_critic": self.opt_critic.state(),
                "buffer": self.buffer.state_dict(), "updates": self.updates,
                "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict) -> None:
        """Restore a ``state_dict``."""
        self.actor.load(state["actor"])
        self.critic.load(state["critic"])
        # the optimisers update the networks' arrays in place: rebind them to the loaded ones
        self.opt_actor.load(state["opt_actor"])
        self.opt_critic.load(state["opt_critic"])
        self.buffer.load_state_dict(state["buffer"])
        self.updates = state["updates"]
        self.rng.bit_generator.state = state["rng"]

    def net_meta(self) -> dict:
        """The network description written into policy.json."""
        return {"obs_dim": self.obs_dim, "n_actions": self.n_actions,
                "actor": list(self.cfg.actor_hidden), "critic": list(self.cfg.critic_hidden)}

    def save_policy(self, path: Path, meta: dict) -> None:
        """Write the actor as a policy directory (``agents.policy``): weights in actor.npz."""
        from agents.policy import write_policy_meta

        path.mkdir(parents=True, exist_ok=True)
        np.savez(path / "actor.npz", **self.actor.state())
        write_policy_meta(path, {"algo": "a2c", "weights": "actor.npz", "net": self.net_meta(), **meta})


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
