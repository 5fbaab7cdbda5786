"""A2C with experience replay, distributed ACRL and the PPO presets on small problems."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from agents.algos.a2c_er import A2CConfig, A2CERAgent, ReplayBuffer
from agents.algos.acrl import EnvSpec, train_acrl
from agents.algos.nets import MLP, Adam, log_softmax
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
    obs, act, rew, *_ = buf.sample(4, np.random.default_rng(0))
    assert sorted(act.tolist()) == [2, 3, 4, 5] and np.array_equal(obs[:, 0], rew)


def test_networks_he_uniform_relu_sizes():
    net = MLP(9, [30, 30], 27, np.random.default_rng(0))
    assert net.n_parameters() == 9 * 30 + 30 + 30 * 30 + 30 + 30 * 27 + 27
    bound = np.sqrt(6.0 / 9)  # he_uniform: U(-sqrt(6 / fan_in), +sqrt(6 / fan_in))
    assert np.abs(net.W[0]).max() <= bound and np.abs(net.W[0]).max() > 0.8 * bound
    x = np.array([[1.0, -2.0, 0.5, 0, 0, 0, 0, 0, 0]])
    h = np.maximum(x @ net.W[0] + net.b[0], 0)
    h = np.maximum(h @ net.W[1] + net.b[1], 0)
    assert net.forward(x) == pytest.approx(h @ net.W[2] + net.b[2])  # ReLU hidden, linear output


def test_backward_matches_finite_differences_and_torch_adam():
    """The slow, obviously correct twin of the hand-written gradients: central differences."""
    rng = np.random.default_rng(1)
    net = MLP(4, [5, 3], 2, rng)
    x, g_out = rng.normal(size=(6, 4)), rng.normal(size=(6, 2))

    def loss() -> float:
        return float((net.forward(x) * g_out).sum())  # dloss/dout = g_out

    _, cache = net.forward_cached(x)
    grads = net.backward(cache, g_out)
    for p, g in zip(net.params, grads, strict=True):
        num = np.zeros_like(p)
        for idx in np.ndindex(p.shape):
            old = p[idx]
            p[idx] = old + 1e-6
            up = loss()
            p[idx] = old - 1e-6
            num[idx] = (up - loss()) / 2e-6
            p[idx] = old
        assert g == pytest.approx(num, abs=1e-6)
    # Adam against torch.optim.Adam on the same gradients
    w = rng.normal(size=(3, 2))
    tw = torch.tensor(w.copy(), requires_grad=True)
    ours, theirs = Adam([w], lr=1e-2), torch.optim.Adam([tw], lr=1e-2)
    for _ in range(5):
        g = rng.normal(size=(3, 2))
        ours.step([w], [g])
        tw.grad = torch.tensor(g)
        theirs.step()
    assert w == pytest.approx(tw.detach().numpy(), abs=1e-9)


def test_entropy_and_policy_gradient_of_the_actor_update():
    """One update equals the gradient of -mean(log pi(a|s) A) - c H computed by torch autograd."""
    agent = A2CERAgent(3, 4, A2CConfig(lr_actor=1e-3, lr_critic=1e-3, entropy_coef=0.1, batch_size=8,
                                       buffer_size=8, seed=2))
    rng = np.random.default_rng(3)
    for _ in range(8):
        obs, nxt = rng.normal(size=3), rng.normal(size=3)
        agent.buffer.append((obs, int(rng.integers(4)), float(rng.normal()), nxt, False))
    state = agent.rng.bit_generator.state
    obs, act, rew, nxt, term = agent.buffer.sample(8, agent.rng)
    agent.rng.bit_generator.state = state
    adv = rew + agent.cfg.gamma * agent.critic.forward(nxt)[:, 0] - agent.critic.forward(obs)[:, 0]
    Ws = [torch.tensor(p.copy(), requires_grad=True) for p in agent.actor.params]
    h = torch.tensor(obs)
    for i in range(0, len(Ws), 2):
        h = h @ Ws[i] + Ws[i + 1]
        if i < len(Ws) - 2:
            h = torch.relu(h)
    logp = torch.log_softmax(h, -1)
    ent = -(logp.exp() * logp).sum(-1).mean()
    loss = -(logp[torch.arange(8), torch.tensor(act)] * torch.tensor(adv)).mean() - 0.1 * ent
    loss.backward()
    before = [p.copy() for p in agent.actor.params]
    agent.update()
    # Adam's first step moves every parameter by lr * sign(grad) (m / sqrt(v) = g / |g|)
    for b, a, W in zip(before, agent.actor.params, Ws, strict=True):
        g = W.grad.numpy()
        big = np.abs(g) > 1e-6
        assert np.sign(b - a)[big] == pytest.approx(np.sign(g)[big])
        assert np.abs(b - a)[big] == pytest.approx(1e-3, rel=1e-3)
    assert np.exp(log_softmax(np.array([[1.0, 2.0]]))).sum() == pytest.approx(1.0)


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
    assert agent.probs(np.zeros(2))[1] > 0.9
    assert agent.value(np.zeros(2)) == pytest.approx(1.0, abs=0.25)


def test_a2c_critic_learns_a_discounted_chain():
    """Three states in a row, reward 1 at the end: V = gamma^2, gamma, 1 (the TD target of eq. 3.29)."""
    cfg = A2CConfig(lr_actor=1e-3, lr_critic=1e-2, gamma=0.9, buffer_size=30, batch_size=30, seed=1)
    agent = A2CERAgent(3, 1, cfg)
    eye = np.eye(3, dtype=np.float32)
    for _ in range(600):
        for s in range(3):
            nxt = eye[s + 1] if s < 2 else eye[s]
            agent.observe(eye[s], 0, 1.0 if s == 2 else 0.0, nxt, s == 2)
    v = agent.critic.forward(eye).ravel()
    assert v == pytest.approx([0.81, 0.9, 1.0], abs=0.05)


def test_a2c_checkpoint_round_trip_continues_identically():
    a = A2CERAgent(2, 2, A2CConfig(seed=3))
    env = TwoArmed()
    for _ in range(60):
        obs, _ = env.reset()
        act = a.act(obs)
        nxt, r, term, _, _ = env.step(act)
        a.observe(obs, act, r, nxt, term)
    blob = pickle.dumps(a.state_dict())  # as the checkpoint file does
    b = A2CERAgent(2, 2, A2CConfig(seed=99))
    b.load_state_dict(pickle.loads(blob))
    for agent in (a, b):
        agent.observe(np.zeros(2, np.float32), 1, 1.0, np.zeros(2, np.float32), True)
    for pa, pb in zip(a.actor.params, b.actor.params, strict=True):
        assert np.array_equal(pa, pb)
    assert a.act(np.zeros(2, np.float32)) == b.act(np.zeros(2, np.float32))


def test_acrl_serves_every_environment_and_updates_after_every_step():
    agent = A2CERAgent(9, 27, A2CConfig(seed=0))
    stats = train_acrl(agent, EnvSpec("PSMSingleActuationSimple-v0", {"max_steps": 8}, 0.005), k=2,
                       episodes_per_env=2, seed=0)
    assert len(stats.episodes) == 4
    assert sorted({e.env for e in stats.episodes}) == [0, 1]
    assert all(sum(e.env == i for e in stats.episodes) == 2 for i in range(2))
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
