"""The simplified PSM environments: gymnasium conformance, seeding and the reward rules of 4.4.2 and 4.5.1."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import agents.envs  # noqa: F401
from agents.envs.psm_master import PSMMasterSimple
from agents.envs.psm_single import PSMSingleActuationSimple, decode_action, encode_action
from agents.envs.psm_subtask import PSMSubTask, sub_task_reward
from agents.hrl import default_options

IDS = ["PSMSingleActuationSimple-v0", "PSMSingleActuationComplex-v0", "PSMSubTask1-v0", "PSMSubTask2-v0"]


def heuristic_single(obs) -> int:
    """A scripted wave: follow 200 mm behind the parcel, lifted 120 mm under its centre."""
    x, _, z, v_slide, v_lift, _, px, _, pz = obs

    def axis(err, v, a_max, v_max, k=2.0):
        dv = np.clip(k * err, -0.8 * v_max, 0.8 * v_max) - v
        return int(np.sign(dv)) if abs(dv) > a_max * 0.1 else 0

    return encode_action(axis(px - 0.2 - x, v_slide, 1.0, 1.0), 0, axis(pz - 0.12 - z, v_lift, 0.5, 0.36))


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_and_seeded_reproducibility(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    runs = []
    for _ in range(2):
        obs, _ = env.reset(seed=7)
        env.action_space.seed(7)
        traj = [obs]
        for _ in range(30):
            obs, r, term, trunc, _ = env.step(env.action_space.sample())
            traj.append(np.append(obs, r))
            if term or trunc:
                break
        runs.append(np.concatenate(traj))
    assert np.array_equal(runs[0], runs[1])
    other, _ = env.reset(seed=8)
    if env_id.startswith("PSMSub"):  # the parcel is random
        assert not np.allclose(other[3:], runs[0][3:6])


def test_master_check_env_with_reach_controllers():
    env = PSMMasterSimple(sub_agents="reach_control")
    check_env(env, skip_render_check=True)
    assert env.observation_space.shape == (9,) and env.action_space.n == 4


def test_single_start_state_and_action_coding():
    env = PSMSingleActuationSimple()
    obs, _ = env.reset(seed=0)
    assert obs == pytest.approx([0.6, -0.1, 1.25, 0, 0, 0, 1.3, 0.0, 1.45], abs=1e-6)
    assert {decode_action(a) for a in range(27)} == {(s, t, l) for s in (-1, 0, 1) for t in (-1, 0, 1)
                                                     for l in (-1, 0, 1)}
    assert all(encode_action(*decode_action(a)) == a for a in range(27))


def test_single_violation_costs_10_and_ends():
    env = PSMSingleActuationSimple()
    env.reset(seed=0)
    for _ in range(3):  # lift accelerates 3 x 0.1 m/s: fine
        _, r, term, _, info = env.step(encode_action(0, 0, 1))
        assert not term
    _, r, term, trunc, info = env.step(encode_action(0, 0, 1))  # 0.4 m/s > 0.36 m/s
    assert (r, term, trunc, info["violation"]) == (-10.0, True, False, True)


def test_single_push_reward_and_success():
    env = PSMSingleActuationSimple()
    env.reset(seed=3)
    env.unit.pos[0] = 1.3 - 0.2  # 200 mm behind the parcel, lifted into the film
    env.unit.pos[2] += 0.1
    _, r, term, _, info = env.step(encode_action(0, 0, 0))
    moved = info["parcel_x_m"] - 1.3
    assert r == 1.0 and not term and 0.055 <= moved <= 0.25
    env.parcel[0] = 2.99
    env.unit.pos[0] = 2.99 - 0.2
    _, r, term, _, info = env.step(encode_action(0, 0, 0))
    assert info["success"] and term and r == 11.0  # +1 moved, +10 past 3000 mm


def test_single_no_push_outside_the_zone_and_step_limit():
    env = PSMSingleActuationSimple(max_steps=5)
    env.reset(seed=0)
    rewards = []
    for _ in range(5):
        _, r, term, trunc, info = env.step(encode_action(0, 0, 0))
        rewards.append(r)
    assert rewards == [0, 0, 0, 0, -10.0] and trunc and not term and info["parcel_x_m"] == 1.3


def test_single_task_is_solvable_by_a_scripted_wave():
    env = PSMSingleActuationSimple()
    wins, lengths = 0, []
    for k in range(30):
        obs, _ = env.reset(seed=k)
        for _ in range(200):
            obs, _, term, trunc, info = env.step(heuristic_single(obs))
            if term or trunc:
                break
        wins += info["success"]
        lengths.append(env.steps)
    assert wins == 30 and max(lengths) < 60


def test_sub_task_reward_eqs_4_26_to_4_32():
    far, near = np.array([0.3, 0.2, 0.1]), np.array([0.2, 0.1, 0.05])
    assert sub_task_reward(far, near, False, False) == 1.0  # -3 + 4: closer on all three axes
    assert sub_task_reward(far, np.array([0.2, 0.3, 0.2]), False, False) == -1.0  # one axis closer
    assert sub_task_reward(far, far, False, False) == -2.0  # no axis closer
    assert sub_task_reward(far, near, True, False) == -10.0
    assert sub_task_reward(far, near, True, True) == 100.0


@pytest.mark.parametrize("unit,x0,slide_range", [(1, 0.5, 0.0625), (2, 3.0, 0.125)])
def test_sub_task_start_ranges_and_buffer(unit, x0, slide_range):
    env = PSMSubTask(unit=unit, parcel_noise_m=0.0)
    obs, _ = env.reset(seed=1, options={"parcel_m": (1.5, 0.0, 1.02)})
    assert obs[:3] == pytest.approx([x0, 0.0, 0.5], abs=1e-9)
    assert obs[3:] == pytest.approx([1.2, 0.0, 1.02], abs=1e-6)
    obs, r, term, _, _ = env.step(np.array([np.sign(1.2 - x0), 0.0, 1.0]))
    assert obs[0] - x0 == pytest.approx(np.sign(1.2 - x0) * slide_range, abs=1e-9)
    assert r == 0.0  # closer in x and z, y unchanged: -3 + (1 + 2)
    # put the unit just inside the buffer zone (half edges 15, 5, 15 mm)
    env.unit.command_setpoint((1.2 + 0.01, 0.003, 1.02 - 0.01))
    env.unit.step(10.0)
    _, r, term, _, info = env.step(np.zeros(3))
    assert term and info["success"] and r == 100.0


def test_sub_task_parcels_are_reachable_and_within_eq_4_23():
    env = PSMSubTask(unit=1)
    env.reset(seed=0)
    for _ in range(200):
        p = env.draw_parcel()
        assert -0.8 <= p[0] <= 3.0 and -0.5 <= p[1] <= 0.5 and 1.0 <= p[2] <= 1.3
        assert env.geometry.reachable(p + np.array([-0.3, 0, 0]))


def test_sub_task_limit_costs_10():
    env = PSMSubTask(unit=1, parcel_noise_m=0.0)
    env.reset(seed=0, options={"parcel_m": (1.5, 0.0, 1.02)})
    _, r, term, _, info = env.step(np.array([0.0, 0.0, -1.0]))  # below zero stroke
    assert r == -10.0 and info["limit"] and not term


def _master_heuristic(env, obs) -> int:
    if not env.reversed and obs[6] < 1.5:
        return 2 if env.in_buffer(1) else 0
    return 3 if env.in_buffer(2) else 1


def test_master_scripted_hand_over_succeeds_without_collision():
    env = PSMMasterSimple(sub_agents="reach_control")
    wins = 0
    for k in range(20):
        obs, _ = env.reset(seed=k)
        for _ in range(500):
            obs, r, term, trunc, info = env.step(_master_heuristic(env, obs))
            if term or trunc:
                break
        wins += info["success"]
        assert not info["collision"]
    assert wins == 20


def test_master_rewards_reverse_and_collision():
    env = PSMMasterSimple(options=default_options("reach_control"))
    env.reset(seed=0, options={"parcel_m": (1.45, 0.0, 1.02)})
    _, r, *_ = env.step(2)  # sub-control 1 while not in the buffer zone: nothing transported
    assert r == -2.0
    for _ in range(60):
        env.step(0)
        if env.in_buffer(1):
            break
    assert env.in_buffer(1)
    x1 = env.units[1].effector_position()[0]
    _, r, *_ = env.step(2)  # carries the parcel 62.5 mm past 1.5 m: the reverse function fires
    assert r == 1.0 and env.reversed
    assert env.units[1].effector_position()[0] == pytest.approx(x1 + 0.0625 - 0.5, abs=1e-6)
    # unit 2 waits 0.55 m ahead of unit 1; one forward move of unit 1 (62.5 mm) collides
    env.units[2].command_axes_setpoint((env.units[1].axes()[0] + 0.55, 0.0, 0.0))
    env.units[2].step(10.0)
    _, r, term, _, info = env.step(2)
    assert info["collision"] and r == -10.0 and term
    assert not info["success"]


def test_single_exploration_phase_continues_after_violations_but_ends_at_the_step_limit():
    env = PSMSingleActuationSimple(violation_ends_episode=False, max_steps=12)
    env.reset(seed=0)
    rewards = []
    for _ in range(12):
        _, r, term, trunc, info = env.step(encode_action(0, 0, 1))  # lift keeps accelerating
        rewards.append(r)
        if term or trunc:
            break
    assert rewards[3:] == [-10.0] * 9 and not term and trunc  # violations from the 4th step on
