"""The grid twin, the PLC grid env over S7 and OPC UA, and the RL-PLC pipeline in miniature.

agent (numpy actor) --S7 / OPC UA--> DB100 handshake --> soft-PLC (grid program, lock-step)
agent              ----------------> GridEnv (same task core, no noise, no PLC)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from gymnasium.utils.env_checker import check_env

from agents.envs.grid import GridEnv
from agents.envs.plc_grid import PlcGridEnv
from agents.plc_training import (
    GridAgent,
    GridPPOConfig,
    StageLog,
    TrainStop,
    load_plc_grid_config,
    run_plc_pipeline,
    train_stage,
)
from cosim.errors import ScenarioError
from plc_emulator.host import ServeOptions, SoftPlc

ROOT = Path(__file__).resolve().parents[2]
GRID_YAML = ROOT / "plc_emulator" / "programs" / "grid_task.yaml"


def _plc_yaml(tmp_path: Path, **params) -> Path:
    data = yaml.safe_load(GRID_YAML.read_text())
    data["parameters"].update(params)
    path = tmp_path / "grid.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _trace(env, seed: int, actions: list[int]) -> list[tuple]:
    obs, _ = env.reset(seed=seed)
    out = [tuple(obs)]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((tuple(obs), pytest.approx(r, rel=1e-6), term, trunc, info["success"]))
        if term or trunc:
            obs, _ = env.reset()
            out.append(tuple(obs))
    return out


def test_python_grid_env_follows_gymnasium_and_scores_the_task() -> None:
    env = GridEnv()
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=4)
    target = np.array([300, 150, 50])
    d0 = np.linalg.norm(obs - target)
    obs2, r, term, trunc, _ = env.step(0)  # +x
    assert obs2[0] == obs[0] + 1 and r == pytest.approx(-np.linalg.norm(obs2 - target) / d0)
    # walk straight to the target: it ends with +1000 and success, with every step costing < 0
    total, done = 0.0, False
    while not done:
        diff = target - env.task.pos
        axis = int(np.argmax(np.abs(diff)))
        obs2, r, term, trunc, info = env.step(2 * axis + (0 if diff[axis] > 0 else 1))
        done = term or trunc
        total += r if not done else 0.0
        assert done or r < 0
    assert term and r == 1000.0 and info["success"] and total < 0
    with pytest.raises(RuntimeError, match="call reset"):
        env.step(0)


def test_the_plc_env_over_s7_and_opcua_equals_the_python_twin_without_noise(tmp_path: Path) -> None:
    """Noise off, the PLC reached through DB100 gives the Python twin's trace element for element."""
    yaml_path = _plc_yaml(tmp_path, delay_probability=0.0, state_offset=[0.0, 0.0, 0.0], max_steps=40)
    actions = [(i * 5 + i // 7) % 6 for i in range(90)]
    twin = _trace(GridEnv(max_steps=40), 17, actions)
    opts = ServeOptions(s7="127.0.0.1:0", opcua="opc.tcp://127.0.0.1:0")
    with SoftPlc(yaml_path, opts) as plc:
        s7 = PlcGridEnv(f"127.0.0.1:{plc.s7_address[1]}", "s7")
        check_env(s7, skip_render_check=True)
        assert _trace(s7, 17, actions) == twin
        s7.close()
        ua = PlcGridEnv(plc.opcua_endpoint, "opcua")
        assert _trace(ua, 17, actions[:45]) == twin[: len(_trace(GridEnv(max_steps=40), 17, actions[:45]))]
        ua.close()


def test_the_plc_noise_offsets_the_reported_state_only(tmp_path: Path) -> None:
    yaml_path = _plc_yaml(tmp_path, delay_probability=0.0, state_offset=[3.0, -3.0, 3.0])
    with SoftPlc(yaml_path, ServeOptions(s7="127.0.0.1:0")) as plc:
        env = PlcGridEnv(f"127.0.0.1:{plc.s7_address[1]}", "s7")
        obs, _ = env.reset(seed=17)
        twin_obs, _ = GridEnv().reset(seed=17)
        np.testing.assert_array_equal(obs - twin_obs, [3.0, -3.0, 3.0])
        env.close()


def test_ppo_learns_a_small_grid() -> None:
    """One hidden layer of 64, lr 2e-3: a 40 x 20 x 20 grid is solved within a few hundred episodes."""
    env = GridEnv(size=(40, 20, 20), target=(30, 10, 10), max_steps=200)
    agent = GridAgent((40, 20, 20), GridPPOConfig(min_batch_steps=512, seed=1, ent_coef=0.0))
    log = StageLog("pretrain")
    train_stage(env, agent, log, 800, TrainStop(0.95, 50), lambda _: None, seed=0, require_safe=False)
    assert np.mean(log.successes[:50]) < 0.5  # it had to learn
    assert np.mean(log.successes[-50:]) >= 0.95 and len(log.returns) < 800


def test_short_pipeline_updates_only_in_the_plcs_safe_state(tmp_path: Path, monkeypatch) -> None:
    cfg_path = tmp_path / "plc_grid.yaml"
    cfg_path.write_text(
        yaml.safe_dump(
            {
                "kind": "plc_grid",
                "name": "tiny",
                "plc": str(GRID_YAML),
                "protocol": "s7",
                "plc_parameters": {
                    "size": [20, 10, 10],
                    "target": [15, 5, 5],
                    "max_steps": 60,
                    "state_offset": [1, -1, 1],
                },
                "ppo": {"min_batch_steps": 20},
                "pretrain": {"max_episodes": 12},
                "baseline_episodes": 4,
                "retrain": {"max_episodes": 8},
                "test_episodes": 4,
                "output_dir": str(tmp_path / "out"),
            }
        )
    )
    seen: list[tuple[bool, bool]] = []
    real_update = GridAgent.update

    live: list[PlcGridEnv] = []

    def spy(self, batch):
        if live:  # an update while the PLC env exists (re-training): the PLC must be safe, the episode over
            seen.append((live[0].safe, live[0]._done))
        return real_update(self, batch)

    init = PlcGridEnv.__init__

    def track(self, *a, **k):
        init(self, *a, **k)
        live.append(self)

    monkeypatch.setattr(PlcGridEnv, "__init__", track)
    monkeypatch.setattr(GridAgent, "update", spy)
    res = run_plc_pipeline(load_plc_grid_config(cfg_path), progress=False)
    rows = {r["stage"]: r for r in res.rows}
    assert [rows[s]["episodes"] for s in ("pretrain", "baseline", "retrain", "test")] == [12, 4, 8, 4]
    assert (
        rows["baseline"]["updates"] == 0 and rows["test"]["updates"] == 0 and rows["retrain"]["updates"] >= 1
    )
    assert len(live) == 1 and len(seen) == rows["retrain"]["updates"]
    assert all(safe and done for safe, done in seen)
    for name in ("pretrain.png", "baseline.png", "retrain.png", "test.png", "results.md", "agent.pt"):
        assert (res.out_dir / name).stat().st_size > 100
    assert "| retrain | 8 |" in (res.out_dir / "results.md").read_text()
    # resume: every stage is done, so nothing runs again and the table is the same
    again = run_plc_pipeline(load_plc_grid_config(cfg_path), resume=True, progress=False)
    assert again.rows == res.rows
    # a test stage cut after 2 episodes (a killed run) resumes with episodes 3 and 4
    import json

    stages = json.loads((res.out_dir / "stages.json").read_text())
    cut = stages["test"]
    stages["test"] = {
        **cut,
        "returns": cut["returns"][:2],
        "successes": cut["successes"][:2],
        "lengths": cut["lengths"][:2],
        "stopped": "",
    }
    (res.out_dir / "stages.json").write_text(json.dumps(stages))
    resumed = {
        r["stage"]: r
        for r in run_plc_pipeline(load_plc_grid_config(cfg_path), resume=True, progress=False).rows
    }
    assert resumed["test"]["episodes"] == 4 and resumed["retrain"] == rows["retrain"]


def test_config_errors_name_the_field(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(
        yaml.safe_dump(
            {"kind": "plc_grid", "name": "x", "protocol": "modbus", "ppo": {"lr": 1}, "plc": "nope.yaml"}
        )
    )
    with pytest.raises(ScenarioError, match="protocol"):
        load_plc_grid_config(bad)
    bad.write_text(yaml.safe_dump({"kind": "plc_grid", "name": "x", "ppo": {"lr": 1}, "plc": "nope.yaml"}))
    with pytest.raises(ScenarioError, match=r"(?s)ppo.*unknown field 'lr'.*nope.yaml"):
        load_plc_grid_config(bad)
