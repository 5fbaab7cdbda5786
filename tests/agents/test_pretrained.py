"""The shipped policies under agents/pretrained/ and the training configs that made them.

Each policy is evaluated greedily on seeded episodes of the environment it was trained on
(a short version of `cosim evaluate agents/pretrained/NAME --episodes 100`).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from agents.config import load_train_config
from agents.evaluate import evaluate_policy_dir
from agents.policy import read_policy_meta

ROOT = Path(__file__).resolve().parents[2]
PRETRAINED = ROOT / "agents" / "pretrained"
# name -> (episodes in this test, least success rate accepted here; the 100-episode figures are in the README)
EXPECTED = {"single_actuation_simple": (30, 0.9), "single_actuation_a2c": (30, 0.9), "sub_agent_1": (20, 0.9),
            "sub_agent_2": (20, 0.9), "master_simple": (20, 0.8), "schedule_single": (30, 0.9),
            "schedule_single_a2c": (30, 0.9)}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_pretrained_policy_reaches_its_goal(name):
    path = PRETRAINED / name
    if not (path / "policy.json").exists():
        pytest.fail(f"{path} is missing: train it with `cosim train scenarios/train_{name}.yaml`")
    episodes, least = EXPECTED[name]
    res = evaluate_policy_dir(path, episodes, seed=50_000, progress=False)
    assert res.success_rate >= least, res
    meta = read_policy_meta(path)
    assert meta["trained"]["eval_success_rate"] >= 0.9  # what training measured on 100 episodes
    # the config that made it is shipped with it and still validates
    cfg_path = path / "config.yaml"
    data = yaml.safe_load(cfg_path.read_text())
    assert data["name"] == name and data["env"] == meta["env_id"]


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").glob("train_*.yaml")), ids=lambda p: p.name)
def test_training_configs_validate(path):
    cfg = load_train_config(path)
    assert cfg.name and cfg.algo in ("a2c", "acrl", "ppo", "schedule")


@pytest.mark.slow
@pytest.mark.parametrize("name", ["sub_agent_2", "single_actuation_simple", "single_actuation_a2c"])
def test_full_training_reproduces_the_acceptance(name, tmp_path):
    """`cosim train` of a shipped config, into a temporary folder (about 4 minutes each on 2 cores)."""
    from agents.train import run_training

    cfg = load_train_config(ROOT / "scenarios" / f"train_{name}.yaml")
    cfg = cfg.model_copy(update={"output_dir": str(tmp_path / "out"), "policy_dir": str(tmp_path / "policy")})
    summary = run_training(cfg, progress=False)
    assert summary.final.episodes == 100 and summary.final.success_rate >= 0.95
