"""A2C with experience replay, distributed ACRL and the PPO presets on small problems."""

from __future__ import annotations

import io

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from agents.algos.a2c_er import A2CConfig, A2CERAgent, ReplayBuffer
from agents.algos.acrl import EnvSpec, train_acrl
from agents.algos.nets import count_parameters, mlp
from agents.algos.ppo import PRESETS, RelativeFeatures, preset


class TwoArmed(gym.Env):
    """One step: action 1 pays 1, action 0 pays 0; the observation says nothing."""

    observation_space = spaces.Box(-1, 1, (2,), np.float32)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, np.float32), {}

    def step(self, action):
        return np.zeros(2, np.float32), float(action == 1), True, False, {"success": action == 1}


def test_replay_buffer_is_fifo_and_samples_distinct():
    buf = ReplayBuffer(size=4, obs_dim=1)
    for i in range(6):
        buf.append((np.array([i]), i, float(i), np.array([i + 1]), False))
    assert len(buf) == 4
    assert sorted(buf.act.tolist()) == [2, 3, 4, 5]  # 0 and 1 were overwritten first
    obs, act, rew, *_ = buf.sample(4, __import__("random").Random(0))
    assert sorted(act.tolist()) == [2, 3, 4, 5] and torch.equal(obs[:, 0], rew)


def test_networks_he_uniform_relu_sizes():
    net = mlp(9, [30, 30], 27)
    assert count_parameters(net) == 9 * 30 + 30 + 30 * 30 + 30 + 30 * 27 + 27
    w = net[0].weight.detach().numpy()
    bound = np.sqrt(6.0 / 9)  # he_uniform: U(-sqrt(6 / fan_in), +sqrt(6 / fan_in))
    assert np.abs(w).max() <= bound and np.abs(w).max() > 0.8 * bound
    assert isinstance(net[1], torch.nn.ReLU)


def test_a2c_reference_defaults():
    c = A2CConfig()
    assert (c.buffer_size, c.batch_size, c.gamma, c.lr_actor, c.lr_critic) == (100, 50, 0.99, 5e-5, 5e-5)


def test_a2c_learns_the_better_arm():
    agent = A2CERAgent(2, 2, A2CConfig(lr_actor=2e-2, lr_critic=2e-2, seed=0))
    env = TwoArmed()
    for _ in range(150):
        obs, _ = env.reset()
        a = agent.act(obs)
        nxt, r, term, _, _ = env.step(a)
        agent.observe(obs, a, r, nxt, term)
    probs = torch.softmax(agent.actor(torch.zeros(1, 2)), -1)[0]
    assert probs[1] > 0.9
    assert agent.critic(torch.zeros(1, 2)).item() == pytest.approx(1.0, abs=0.25)


def test_a2c_critic_learns_a_discounted_chain():
    """Three states in a row, reward 1 at the end: V = gamma^2, gamma, 1 (the TD target of eq. 3.29)."""
    cfg = A2CConfig(lr_actor=1e-3, lr_critic=1e-2, gamma=0.9, buffer_size=30, batch_size=30, seed=1)
    agent = A2CERAgent(3, 1, cfg)
    eye = np.eye(3, dtype=np.float32)
    for _ in range(250):
        for s in range(3):
            nxt = eye[s + 1] if s < 2 else eye[s]
            agent.observe(eye[s], 0, 1.0 if s == 2 else 0.0, nxt, s == 2)
    v = agent.critic(torch.as_tensor(eye)).detach().numpy().ravel()
    assert v == pytest.approx([0.81, 0.9, 1.0], abs=0.05)


def test_a2c_checkpoint_round_trip_continues_identically():
    a = A2CERAgent(2, 2, A2CConfig(seed=3))
    env = TwoArmed()
    for _ in range(60):
        obs, _ = env.reset()
        act = a.act(obs)
        nxt, r, term, _, _ = env.step(act)
        a.observe(obs, act, r, nxt, term)
    blob = io.BytesIO()
    torch.save(a.state_dict(), blob)  # as the checkpoint file does
    blob.seek(0)
    b = A2CERAgent(2, 2, A2CConfig(seed=99))
    b.load_state_dict(torch.load(blob, weights_only=False))
    for agent in (a, b):
        agent.observe(np.zeros(2, np.float32), 1, 1.0, np.zeros(2, np.float32), True)
    for pa, pb in zip(a.actor.parameters(), b.actor.parameters(), strict=True):
        assert torch.equal(pa, pb)
    assert a.act(np.zeros(2, np.float32)) == b.act(np.zeros(2, np.float32))


def test_acrl_serves_every_environment_and_updates_after_every_step():
    agent = A2CERAgent(9, 27, A2CConfig(seed=0))
    stats = train_acrl(agent, EnvSpec("PSMSingleActuationSimple-v0", {"max_steps": 8}, 0.005), k=3,
                       episodes_per_env=2, seed=0)
    assert len(stats.episodes) == 6
    assert sorted({e.env for e in stats.episodes}) == [0, 1, 2]
    assert all(sum(e.env == i for e in stats.episodes) == 2 for i in range(3))
    assert stats.env_steps == sum(e.length for e in stats.episodes)
    assert agent.updates == stats.env_steps  # the agent, which knows nothing of k, learnt from all
    assert len(agent.buffer) == min(stats.env_steps, 100)


def test_acrl_stops_when_asked():
    agent = A2CERAgent(9, 27)
    stats = train_acrl(agent, EnvSpec("PSMSingleActuationSimple-v0", {"max_steps": 5}), k=1,
                       episodes_per_env=50, on_episode=lambda log: True)
    assert len(stats.episodes) == 1


def test_ppo_presets_reference_networks():
    sub, master = PRESETS["reference_sub_agent"], PRESETS["reference_master"]
    assert sub.actor_hidden == [512, 1024, 512] and sub.critic_hidden == [256, 256]
    hyper = (sub.gamma, sub.learning_rate, sub.clip_range, sub.n_epochs, sub.n_steps)
    assert hyper == (0.9, 1e-5, 0.2, 7, 500)
    assert master.actor_hidden == [512, 1024, 1024] and master.critic_hidden == [128, 128]
    assert master.batch_size == 64
    with pytest.raises(ValueError, match="unknown; choose one of"):
        preset("huge")


def test_relative_features_append_scaled_differences():
    space = spaces.Box(-5, 5, (6,), np.float32)
    f = RelativeFeatures(space, pairs=[[3, 0], [4, 1], [5, 2]], scale=10.0)
    obs = torch.tensor([[1.0, 0.0, 0.5, 1.2, 0.01, 0.4]])
    out = f(obs)
    assert out.shape == (1, 9)
    assert out[0, 6:].tolist() == pytest.approx([2.0, 0.1, -1.0], abs=1e-5)


def test_ppo_small_preset_runs_and_improves_on_the_bandit():
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.algos.ppo import greedy_success, make_ppo

    cfg = preset("small_master", relative_pairs=None, n_envs=1, n_steps=64, batch_size=32, seed=0)
    model = make_ppo(cfg, DummyVecEnv([TwoArmed]))
    model.learn(640)
    rate, ret = greedy_success(model, TwoArmed(), 10, seed=0)
    assert rate == 1.0 and ret == 1.0
