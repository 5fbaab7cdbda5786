"""Training runs end to end with tiny budgets: configs, logs, curves, checkpoints, resume, policies, CLI."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from agents.config import load_train_config
from agents.policy import PolicyError, load_policy
from agents.train import run_training
from cosim.errors import ScenarioError

ROOT = Path(__file__).resolve().parents[2]


def write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "train_tiny.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_bad_config_reports_every_problem_with_its_field(tmp_path):
    path = write(tmp_path, {"name": "x", "algo": "dqn", "env": "NoSuchEnv-v0", "episodes": -1,
                            "ppo": {"preset": "small_sub_agent", "bogus": 1}})
    with pytest.raises(ScenarioError) as err:
        load_train_config(path)
    text = str(err.value)
    for field in ("algo", "episodes", "ppo.bogus"):
        assert f"{path}: {field}:" in text
    path = write(tmp_path, {"name": "x", "algo": "a2c", "env": "NoSuchEnv-v0"})
    with pytest.raises(ScenarioError, match="env: unknown environment 'NoSuchEnv-v0'.*PSMSubTask1-v0"):
        load_train_config(path)


def test_a2c_run_logs_checkpoints_resumes_and_writes_a_policy(tmp_path):
    data = {"name": "tiny_a2c", "algo": "a2c", "env": "PSMSingleActuationSimple-v0",
            "env_kwargs": {"max_steps": 20}, "episodes": 4, "checkpoint_every": 2,
            "explore_episodes": 2, "explore_env_kwargs": {"violation_ends_episode": False},
            "eval": {"episodes": 2, "every": 2, "final_episodes": 3},
            "output_dir": str(tmp_path / "out"), "a2c": {"actor_hidden": [8, 8], "critic_hidden": [8]}}
    cfg = load_train_config(write(tmp_path, data))
    summary = run_training(cfg, progress=False)
    out = tmp_path / "out"
    rows = list(csv.DictReader((out / "log.csv").open()))
    assert len(rows) == 4 and summary.episodes == 4
    assert int(rows[0]["length"]) == 20  # the exploration phase does not stop at a violation
    assert summary.env_steps == sum(int(r["length"]) for r in rows)
    assert (out / "reward_curve.png").stat().st_size > 10_000
    evals = list(csv.DictReader((out / "eval.csv").open()))
    assert [e["stage"] for e in evals] == ["train", "train", "final"] and evals[-1]["episodes"] == "3"
    policy = load_policy(out / "policy")
    assert policy.algo == "a2c" and policy.meta["net"]["actor"] == [8, 8]
    assert 0 <= policy.act(np.zeros(9, np.float32)) < 27
    # resume: two more episodes continue the log and the checkpoint's counter
    cfg2 = cfg.model_copy(update={"episodes": 6})
    summary2 = run_training(cfg2, resume=True, progress=False)
    rows = list(csv.DictReader((out / "log.csv").open()))
    assert len(rows) == 6 and summary2.episodes == 6
    assert [int(r["episode"]) for r in rows] == list(range(6))


def test_ppo_run_writes_a_loadable_policy(tmp_path):
    data = {"name": "tiny_ppo", "algo": "ppo", "env": "PSMSubTask1-v0", "env_kwargs": {"max_steps": 30},
            "ppo": {"preset": "small_sub_agent", "total_steps": 256,
                    "overrides": {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1}},
            "eval": {"episodes": 1, "every": 1000, "final_episodes": 2}, "output_dir": str(tmp_path / "o")}
    summary = run_training(load_train_config(write(tmp_path, data)), progress=False)
    assert summary.env_steps >= 256 and (tmp_path / "o" / "checkpoint.zip").exists()
    policy = load_policy(tmp_path / "o" / "policy")
    action = policy.act(np.array([0.5, 0, 0.5, 1.0, 0.1, 1.0], np.float32))
    assert action.shape == (3,) and np.all(np.abs(action) <= 1)
    assert policy.meta["trained"]["env_steps"] == summary.env_steps


def test_schedule_run_logs_growth_steps(tmp_path):
    data = {"name": "tiny_schedule", "algo": "schedule", "env": "PSMSingleActuationSimple-v0",
            "env_kwargs": {"max_steps": 5}, "stop_at_success": True,
            "schedule": {"simple_max_episodes": 2, "complex_episodes": 1, "max_attempts": 2},
            "eval": {"episodes": 1, "every": 100, "final_episodes": 1}, "output_dir": str(tmp_path / "s")}
    summary = run_training(load_train_config(write(tmp_path, data)), progress=False)
    rows = list(csv.DictReader((tmp_path / "s" / "schedule.csv").open()))
    # five steps cannot transport the parcel: each attempt fails in the simple stage and grows
    assert [(r["stage"], r["actor"], r["success"]) for r in rows] == [("simple", "9-9", "0"),
                                                                       ("simple", "11-11", "0")]
    assert rows[0]["note"] == "grow to actor [11, 11] critic [11]"
    assert load_policy(summary.policy_dir).meta["schedule"]["growth_steps"] == 2


def test_missing_policy_says_what_to_do(tmp_path):
    with pytest.raises(PolicyError, match="no policy.json; a policy directory is written by `cosim train`"):
        load_policy(tmp_path)


def test_cosim_evaluate_cli_prints_the_result_line():
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "evaluate", "agents/pretrained/sub_agent_2",
                           "--episodes", "5", "--no-progress"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith("RESULT success_rate=") and "episodes=5 " in last
    rate = float(last.split()[1].split("=")[1])
    assert rate >= 0.8


def test_acrl_run_trains_one_agent_from_k_processes(tmp_path):
    data = {"name": "tiny_acrl", "algo": "acrl", "env": "PSMSingleActuationSimple-v0",
            "env_kwargs": {"max_steps": 6}, "episodes": 2, "acrl": {"k": 2, "episodes_per_env": 2},
            "eval": {"episodes": 1, "every": 100, "final_episodes": 2}, "output_dir": str(tmp_path / "a")}
    summary = run_training(load_train_config(write(tmp_path, data)), progress=False)
    rows = list(csv.DictReader((tmp_path / "a" / "log.csv").open()))
    assert len(rows) == 4 and sorted({r["env"] for r in rows}) == ["0", "1"]
    assert any("acrl k=2" in n for n in summary.notes)
    assert load_policy(summary.policy_dir).algo == "acrl"
