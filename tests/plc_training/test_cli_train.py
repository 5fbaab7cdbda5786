"""`cosim train` dispatches a `kind: plc_grid` config to the RL-PLC pipeline (a subprocess, tiny budget)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]


def test_cosim_train_runs_the_plc_pipeline(tmp_path: Path) -> None:
    cfg = tmp_path / "plc_grid_tiny.yaml"
    cfg.write_text(
        yaml.safe_dump(
            {
                "kind": "plc_grid",
                "name": "tiny",
                "plc": str(ROOT / "plc_emulator/programs/grid_task.yaml"),
                "plc_parameters": {"size": [20, 10, 10], "target": [15, 5, 5], "max_steps": 40},
                "pretrain": {"max_episodes": 3},
                "baseline_episodes": 2,
                "retrain": {"max_episodes": 2},
                "test_episodes": 2,
            }
        )
    )
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "cosim.cli", "train", str(cfg), "--no-progress", "--output-dir", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    last = proc.stdout.strip().splitlines()[-1]
    m = re.fullmatch(
        r"RESULT pretrain_success=([\d.]+) baseline_success=([\d.]+) retrain_success=([\d.]+) "
        r"test_success=([\d.]+) total_wall_s=\d+",
        last,
    )
    assert m and all(0.0 <= float(v) <= 1.0 for v in m.groups())
    assert "| test | 2 |" in proc.stdout and (out / "test.png").is_file()
