"""`cosim validate` on every file under scenarios/: scenarios, training, RL-PLC and calibration configs.

    scenarios/msd_*.yaml, psm_*.yaml   -> a co-simulation scenario (built and initialised at t=0)
    scenarios/train_*.yaml  (algo:)    -> agents.config.TrainConfig
    scenarios/plc_grid_task.yaml (kind: plc_grid) -> agents.plc_training.PlcGridTrainConfig
    scenarios/calibrate_*.yaml (material:) -> agents.calibration_cli.CalibrationConfig
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import yaml

from cosim.configs import document_kind

REPO = Path(__file__).resolve().parents[2]
FILES = sorted((REPO / "scenarios").glob("*.yaml"))


def _validate(*paths: Path, shared_cache: bool = False) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if shared_cache:
        # the PSM scenarios' DEM and actuator FMUs take ~40 s to build: use the user's build cache
        # (keyed by the scripts' content, shared with `make demo`) instead of this session's empty one
        env.pop("COSIM_CACHE_DIR", None)
    return subprocess.run([sys.executable, "-m", "cosim.cli", "validate", *map(str, paths)],
                          capture_output=True, text=True, timeout=600, cwd=REPO, env=env)


def test_every_file_under_scenarios_validates():
    kinds = {path.name: document_kind(yaml.safe_load(path.read_text())) for path in FILES}
    assert {"scenario", "train", "plc_grid", "calibration"} <= set(kinds.values()), kinds
    assert all(kinds[p.name] == "train" for p in FILES if p.name.startswith("train_"))
    proc = _validate(*(path.relative_to(REPO) for path in FILES), shared_cache=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    ok = [line for line in proc.stdout.splitlines() if ": ok" in line]
    assert [line.split(": ok")[0] for line in ok] == [str(p.relative_to(REPO)) for p in FILES]
    assert all("initialised at t=0" in line for line in ok if "participants" in line)


def test_bad_training_and_calibration_configs_name_the_field(tmp_path):
    train = yaml.safe_load((REPO / "scenarios" / "train_sub_agent_1.yaml").read_text())
    train["ppo"]["total_steps"] = -5
    train["episodez"] = 10
    (tmp_path / "train_bad.yaml").write_text(yaml.safe_dump(train))
    calib = yaml.safe_load((REPO / "scenarios" / "calibrate_wet_sand.yaml").read_text())
    calib["material"] = "gravel"
    (tmp_path / "calibrate_bad.yaml").write_text(yaml.safe_dump(calib))
    good = REPO / "scenarios" / "train_single_actuation_a2c.yaml"
    proc = _validate(tmp_path / "train_bad.yaml", tmp_path / "calibrate_bad.yaml", good)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    assert any(line.startswith(f"{tmp_path / 'train_bad.yaml'}: ppo.total_steps") for line in lines), lines
    assert any(line.startswith(f"{tmp_path / 'train_bad.yaml'}: episodez") for line in lines), lines
    assert any(line.startswith(f"{tmp_path / 'calibrate_bad.yaml'}: material (line")
               and "'gravel' is not a material of Table 5.1; choose one of" in line for line in lines), lines
    assert any(line.startswith(f"{good}: ok, a training config, a2c") for line in lines), lines
    assert lines[-1].startswith("2 of 3 files have errors")
