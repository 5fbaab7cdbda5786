"""PPO (reference 3.2.4, 4.5.2) from stable-baselines3, with the reference's networks and smaller ones.

stable-baselines3's ``PPO.learn`` owns the loop (collect ``n_steps``, then ``n_epochs`` of clipped
surrogate updates); this module only chooses networks and hyperparameters:

- ``reference``: the reference's sub-agent (actor 512-1024-512, critic 256-256, gamma 0.9,
  lr 1e-5, clip 0.2, 7 epochs, an update every 500 steps) or master (actor 512-1024-1024,
  critic 128-128, batch 64) networks;
- ``small``: 64-64 networks that see the unit-to-target difference as extra features
  (``RelativeFeatures``), which learn the same tasks in a fraction of the time.

Deviations from the reference: SB3's Gaussian policy clips its actions to [-1, 1] where the
reference's actor had a tanh output; SB3 initialises orthogonally rather than he_uniform.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class RelativeFeatures(BaseFeaturesExtractor):
    """Observation plus scaled differences of chosen pairs of its entries.

    A pair ``[a, b]`` adds ``scale * (obs[a] - obs[b])``; for the sub-tasks (unit position,
    target) the pairs (3, 0), (4, 1), (5, 2) give the network the millimetre errors that would be
    lost in metre-sized inputs. A pair ``[a, b, offset, width]`` adds
    ``clip((obs[a] - obs[b] - offset) / width, -10, 10)``: with the buffer zone's offset and half
    edge it is within +-1 exactly when a unit stands in the zone (the master's transport test).
    No learned parameters; the state itself is unchanged.
    """

    def __init__(self, observation_space: gym.spaces.Box, pairs: list[list[float]], scale: float = 10.0):
        super().__init__(observation_space, features_dim=int(observation_space.shape[0]) + len(pairs))
        self.a = torch.as_tensor([int(p[0]) for p in pairs])
        self.b = torch.as_tensor([int(p[1]) for p in pairs])
        self.offset = torch.as_tensor([float(p[2]) if len(p) > 2 else 0.0 for p in pairs])
        self.width = torch.as_tensor([float(p[3]) if len(p) > 3 else 1.0 / scale for p in pairs])
        self.clip = torch.as_tensor([len(p) > 3 for p in pairs])
        self.scale = float(scale)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        diff = (obs[:, self.a] - obs[:, self.b] - self.offset) / self.width
        diff = torch.where(self.clip, diff.clamp(-10.0, 10.0), diff)
        return torch.cat([obs, diff], dim=1)


SUBTASK_PAIRS = [[3, 0], [4, 1], [5, 2]]
# unit k's offset from its transport position (parcel - 300 mm) in buffer half-edges (15, 5, 15 mm),
# and the units' gap in X from the collision distance (500 mm) in 100 mm
MASTER_PAIRS = [[6, 0, 0.3, 0.015], [7, 1, 0.0, 0.005], [8, 2, 0.0, 0.015],
                [6, 3, 0.3, 0.015], [7, 4, 0.0, 0.005], [8, 5, 0.0, 0.015], [3, 0, 0.5, 0.1]]


@dataclass
class PPOConfig:
    """PPO hyperparameters; the defaults are the reference's sub-agent values (4.5.2)."""

    actor_hidden: list[int] = field(default_factory=lambda: [512, 1024, 512])
    """Hidden layer widths of the actor."""
    critic_hidden: list[int] = field(default_factory=lambda: [256, 256])
    """Hidden layer widths of the critic."""
    activation: str = "relu"
    """Activation of the hidden layers: relu or tanh."""
    gamma: float = 0.9
    """Discount factor."""
    learning_rate: float = 1e-5
    """Adam learning rate."""
    clip_range: float = 0.2
    """Clipping factor epsilon_clip."""
    n_epochs: int = 7
    """Epochs over each batch of rollouts (K_epoch)."""
    n_steps: int = 500
    """Steps per environment between updates."""
    batch_size: int = 64
    """Minibatch size."""
    n_envs: int = 1
    """Environments stepped in lock-step (a DummyVecEnv)."""
    gae_lambda: float = 0.95
    """GAE lambda (SB3's default; the reference does not give one)."""
    ent_coef: float = 0.0
    """Entropy bonus."""
    log_std_init: float = 0.0
    """Initial log standard deviation of the Gaussian actor (continuous actions)."""
    normalize_reward: bool = False
    """Scale rewards by a running estimate of the return's spread (SB3 VecNormalize). With returns
    of -1000 the value loss otherwise dominates the jointly clipped gradient and starves the policy."""
    relative_pairs: list[list[int]] | None = None
    """Observation index pairs (a, b) whose scaled difference a - b is an extra input (None: plain MLP)."""
    seed: int = 0
    """Seed of SB3 and the environments."""


PRESETS: dict[str, PPOConfig] = {
    "reference_sub_agent": PPOConfig(),
    "reference_master": PPOConfig(actor_hidden=[512, 1024, 1024], critic_hidden=[128, 128], gamma=0.9,
                                  learning_rate=1e-5, batch_size=64),
    "small_sub_agent": PPOConfig(actor_hidden=[64, 64], critic_hidden=[64, 64], gamma=0.9,
                                 learning_rate=3e-4, n_epochs=10, n_steps=512, batch_size=256, n_envs=4,
                                 log_std_init=-1.0, relative_pairs=SUBTASK_PAIRS),
    "small_master": PPOConfig(actor_hidden=[64, 64], critic_hidden=[64, 64], gamma=0.99, learning_rate=3e-4,
                              n_epochs=10, n_steps=256, batch_size=256, n_envs=4, ent_coef=0.01,
                              normalize_reward=True, relative_pairs=MASTER_PAIRS),
}


def preset(name: str, **overrides) -> PPOConfig:
    """A named configuration (``reference_sub_agent``, ``reference_master``, ``small_*``) with overrides."""
    if name not in PRESETS:
        raise ValueError(f"PPO preset {name!r} unknown; choose one of {', '.join(PRESETS)}")
    return PPOConfig(**{**asdict(PRESETS[name]), **overrides})


def wrap_vec_env(cfg: PPOConfig, vec_env):
    """The vectorised environment PPO trains on (reward normalisation when configured)."""
    if not cfg.normalize_reward:
        return vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    return VecNormalize(vec_env, norm_obs=False, norm_reward=True, gamma=cfg.gamma)


def base_envs(vec_env) -> list:
    """The environments inside a (possibly wrapped) DummyVecEnv."""
    while not hasattr(vec_env, "envs"):
        vec_env = vec_env.venv
    return vec_env.envs


def make_ppo(cfg: PPOConfig, vec_env):
    """A stable-baselines3 PPO on ``vec_env`` with the networks and hyperparameters of ``cfg``."""
    from stable_baselines3 import PPO

    policy_kwargs: dict = {
        "net_arch": {"pi": list(cfg.actor_hidden), "vf": list(cfg.critic_hidden)},
        "activation_fn": {"relu": nn.ReLU, "tanh": nn.Tanh}[cfg.activation],
    }
    if isinstance(vec_env.action_space, gym.spaces.Box):
        policy_kwargs["log_std_init"] = cfg.log_std_init
    if cfg.relative_pairs:
        policy_kwargs["features_extractor_class"] = RelativeFeatures
        policy_kwargs["features_extractor_kwargs"] = {"pairs": cfg.relative_pairs}
        policy_kwargs["share_features_extractor"] = True
    return PPO("MlpPolicy", vec_env, learning_rate=cfg.learning_rate, n_steps=cfg.n_steps,
               batch_size=cfg.batch_size, n_epochs=cfg.n_epochs, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda,
               clip_range=cfg.clip_range, ent_coef=cfg.ent_coef, policy_kwargs=policy_kwargs, seed=cfg.seed,
               device="cpu", verbose=0)


def greedy_success(model, env, episodes: int, seed: int) -> tuple[float, float]:
    """Success rate and mean return of ``model`` acting greedily for ``episodes`` seeded episodes."""
    wins, returns = 0, []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        ret, done, info = 0.0, False, {}
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, terminated, truncated, info = env.step(action)
            ret += float(r)
            done = terminated or truncated
        wins += bool(info.get("success", False))
        returns.append(ret)
    return wins / max(episodes, 1), float(np.mean(returns)) if returns else 0.0
