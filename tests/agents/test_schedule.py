"""The iterative learning schedule (4.3.2): growth rules and the stage loop, with a stub and with A2C."""

from __future__ import annotations

import csv

from agents.schedule import ScheduleConfig, grow, initial_architecture, run_schedule


def test_defaults_start_at_d_wide_two_actor_one_critic_layer():
    arch = initial_architecture(ScheduleConfig(obs_dim=9))
    assert arch.actor == [9, 9] and arch.critic == [9]


def test_growth_widens_to_n_max_then_adds_a_layer_of_d():
    cfg = ScheduleConfig(obs_dim=9, width_max=15)
    arch = initial_architecture(cfg)
    seen = []
    for _ in range(6):
        arch = grow(arch, cfg)
        seen.append((list(arch.actor), list(arch.critic)))
    assert seen == [([11, 11], [11]), ([13, 13], [13]), ([15, 15], [15]),
                    ([15, 15, 9], [15, 15]), ([15, 15, 11], [15, 15]), ([15, 15, 13], [15, 15])]


def test_schedule_loops_back_on_complex_failure_and_logs_each_growth(tmp_path):
    # simple fails twice, then succeeds; complex fails once, then succeeds
    outcomes = {"simple": [False, False, True, True], "complex": [False, True]}
    calls = []

    def train_stage(agent, env_id, budget):
        stage = "simple" if env_id == "S" else "complex"
        calls.append((stage, tuple(agent), budget))
        return outcomes[stage].pop(0)

    cfg = ScheduleConfig(obs_dim=6, simple_max_episodes=7, complex_episodes=3)
    log = tmp_path / "schedule.csv"
    res = run_schedule(cfg, "S", "C", lambda a, c: a, train_stage, log_path=log)
    assert res.success and res.arch.actor == [12, 12] and res.arch.critic == [12]
    assert calls == [("simple", (6, 6), 7), ("simple", (8, 8), 7), ("simple", (10, 10), 7),
                     ("complex", (10, 10), 3), ("simple", (12, 12), 7), ("complex", (12, 12), 3)]
    rows = list(csv.DictReader(log.open()))
    assert [r["stage"] for r in rows] == ["simple", "simple", "simple", "complex", "simple", "complex"]
    assert [r["note"] for r in rows if r["success"] == "0"] == [
        "grow to actor [8, 8] critic [8]", "grow to actor [10, 10] critic [10]",
        "grow to actor [12, 12] critic [12]"]


def test_schedule_gives_up_after_max_attempts():
    cfg = ScheduleConfig(obs_dim=4, max_attempts=3)
    res = run_schedule(cfg, "S", "C", lambda a, c: a, lambda agent, env, n: False)
    assert not res.success and len(res.steps) == 3 and res.arch.actor == [10, 10]
