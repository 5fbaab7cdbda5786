"""Trained policies on disk: one directory per policy, read by ``cosim evaluate`` and the agent participant.

A policy directory holds ``policy.json`` (what it is and which environment it was trained on)
and the weights it names::

    {"algo": "a2c" | "ppo", "env_id": "PSMSubTask1-v0", "env_kwargs": {...},
     "weights": "model.zip" | "actor.npz", "net": {...}, "trained": {...}}

``load_policy(dir)`` returns a ``Policy`` whose ``act(obs)`` gives the greedy action.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

POLICY_FILE = "policy.json"


class PolicyError(Exception):
    """A policy directory is missing, incomplete or of an unknown kind."""


@dataclass
class Policy:
    """A trained policy: greedy (``deterministic=True``) or sampled actions for observations."""

    algo: str
    env_id: str
    env_kwargs: dict[str, Any]
    path: Path
    meta: dict[str, Any] = field(default_factory=dict)
    _impl: Any = None

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray | int:
        """The action for one observation."""
        return self._impl.act(np.asarray(obs, dtype=np.float32), deterministic)

    def make_env(self, **overrides):
        """The environment the policy was trained on (``gymnasium.make`` of env_id with env_kwargs)."""
        import gymnasium as gym

        import agents.envs  # noqa: F401  (registers the environments)

        return gym.make(self.env_id, **{**self.env_kwargs, **overrides})


class _SB3Impl:
    def __init__(self, model):
        self.model = model

    def act(self, obs, deterministic):
        action, _ = self.model.predict(obs, deterministic=deterministic)
        return int(action) if np.ndim(action) == 0 else action


class _ActorImpl:
    """A softmax actor (agents.algos.nets.MLP): argmax, or a sample from its distribution."""

    def __init__(self, actor):
        self.actor = actor
        self.rng = np.random.default_rng()

    def act(self, obs, deterministic):
        logits = self.actor.forward(obs[None])[0]
        if deterministic:
            return int(np.argmax(logits))
        p = np.exp(logits - logits.max())
        return int(self.rng.choice(len(p), p=p / p.sum()))


def write_policy_meta(path: Path, meta: dict[str, Any]) -> None:
    """Write ``policy.json`` into ``path`` (created when missing)."""
    path.mkdir(parents=True, exist_ok=True)
    (path / POLICY_FILE).write_text(json.dumps(meta, indent=2, default=str) + "\n")


def read_policy_meta(path: str | Path) -> dict[str, Any]:
    """The ``policy.json`` of a policy directory, or a PolicyError saying what is missing."""
    path = Path(path)
    meta_file = path / POLICY_FILE
    if not meta_file.is_file():
        raise PolicyError(f"{path}: no {POLICY_FILE}; a policy directory is written by `cosim train` "
                          "(see agents/pretrained/* for examples)")
    meta = json.loads(meta_file.read_text())
    missing = [k for k in ("algo", "env_id", "weights") if k not in meta]
    if missing:
        raise PolicyError(f"{meta_file}: missing field(s) {', '.join(missing)}")
    return meta


def load_policy(path: str | Path) -> Policy:
    """Load the policy in directory ``path`` (see the module docstring for the layout)."""
    path = Path(path)
    meta = read_policy_meta(path)
    weights = path / meta["weights"]
    if not weights.is_file():
        raise PolicyError(f"{path / POLICY_FILE}: weights: file {weights} does not exist")
    algo = meta["algo"]
    if algo == "ppo":
        import torch
        from stable_baselines3 import PPO

        torch.set_num_threads(1)

        impl: Any = _SB3Impl(PPO.load(weights, device="cpu"))
    elif algo in ("a2c", "acrl"):
        from agents.algos.nets import MLP

        net = meta["net"]
        actor = MLP(net["obs_dim"], net["actor"], net["n_actions"], np.random.default_rng(0))
        with np.load(weights) as arrays:
            actor.load(arrays)
        impl = _ActorImpl(actor)
    else:
        raise PolicyError(f"{path / POLICY_FILE}: algo: unknown kind {algo!r} (known: a2c, acrl, ppo)")
    return Policy(algo=algo, env_id=meta["env_id"], env_kwargs=dict(meta.get("env_kwargs", {})),
                  path=path, meta=meta, _impl=impl)
