"""``cosim calibrate`` on a tiny scene, as a subprocess (the CLI smoke test of STYLE rule 14).

Tiny: a 60 mm cylinder with a 20 mm bed, a 150 mm drum 30 mm long, a loose tolerance, two live
evaluations: the pipeline (density adjustment, fill + cache, live evaluations, printing, results
with provenance, plots) runs end to end; the physics is tested elsewhere.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

from agents.calibration_cli import CalibrationConfig, load_config

RUNNER = textwrap.dedent("""
    import typer
    from agents.calibration_cli import register
    app = typer.Typer()
    register(app)
    @app.command("version")
    def version() -> None:
        pass
    app()
""")


def _config(tmp_path: Path, **over) -> Path:
    cfg = {"material": "plastic_granulate", "adjust_density": True, "pretrain_episodes": 20,
           "max_evaluations": 2, "validate_draw_down": False,
           "static_deg": 45.0, "dynamic_deg": 45.0, "tolerance_deg": 44.0,
           "scenes": {"static": {"diameter_m": 0.06, "fill_height_m": 0.02, "lift_speed_m_s": 0.06,
                                 "settle_s": 0.1, "fill_settle_s": 0.3},
                      "dynamic": {"diameter_m": 0.15, "length_m": 0.03, "spin_up_s": 0.3, "snapshots": 1}},
           "cache_dir": str(tmp_path / "cache"), "output_dir": str(tmp_path / "out"), **over}
    path = tmp_path / "calibrate_tiny.yaml"
    path.write_text(yaml.safe_dump(cfg))
    return path


def test_calibrate_cli_on_a_tiny_scene(tmp_path):
    cfg = _config(tmp_path)
    proc = subprocess.run([sys.executable, "-c", RUNNER, "calibrate", str(cfg)], capture_output=True,
                          text=True, timeout=600, cwd=Path(__file__).parents[2])
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "iter   0" in proc.stdout and "calibrated plastic_granulate" in proc.stdout
    res = json.loads((tmp_path / "out" / "result.json").read_text())
    assert res["success"] and res["evaluations"] == 1 and res["method"] == "model"
    s, d = res["angles_deg"]
    assert 1.0 < s < 89.0 and 1.0 < d < 89.0
    assert res["material"]["upscaling"] == 1.3  # the coarse-graining factor travels with the result
    # the density was adjusted towards Table 5.1's bulk density of 579 kg/m^3
    assert res["material"]["particle_density"] != pytest.approx(579.03 / 0.6)
    assert res["particles"]["static"] > 20 and res["particles"]["dynamic"] > 20
    assert (tmp_path / "out" / "calibration.png").stat().st_size > 1000
    assert (tmp_path / "cache").is_dir() and len(list((tmp_path / "cache").glob("*.npz"))) >= 2
    assert res["simulated"] == 1 and res["from_disk_cache"] == 0
    live = res["static_scene"]["measure"] == "outline" and res["static_scene"]["heaps"] == 2
    assert live and res["dynamic_scene"]["bed_only"]  # the live preset
    assert res["dynamic_scene"]["fill_fraction"] == 0.157  # the live drum's (Table 5.3's particle count)
    # a second run of the same scenes reads the state from the disk cache: no DEM run, but the
    # evaluation still counts for this run
    again = subprocess.run([sys.executable, "-c", RUNNER, "calibrate", str(cfg), "--output-dir",
                            str(tmp_path / "out2")], capture_output=True, text=True, timeout=600,
                           cwd=Path(__file__).parents[2])
    assert again.returncode == 0, again.stdout + again.stderr
    res2 = json.loads((tmp_path / "out2" / "result.json").read_text())
    assert res2["evaluations"] == 1 and res2["simulated"] == 0 and res2["from_disk_cache"] == 1
    assert res2["angles_deg"] == res["angles_deg"] and "(from the disk cache)" in again.stdout
    # a cut run keeps its iterations: one CSV line per iteration as it happens, and the log parses
    from agents.calibration_plots import history_from_log

    rows = (tmp_path / "out" / "history_partial.csv").read_text().splitlines()
    assert len(rows) == 2 and rows[0].startswith("iteration,cof")
    log = tmp_path / "run.log"
    log.write_text(proc.stdout)
    steps = history_from_log(log)
    assert len(steps) == 1 and steps[0].static_deg == pytest.approx(s, abs=0.01)
    assert steps[0].dynamic_deg == pytest.approx(d, abs=0.01) and steps[0].evaluations == 1


def test_config_errors_name_file_and_field(tmp_path):
    import typer

    bad = _config(tmp_path, max_evaluations=0, colour="red")
    with pytest.raises(typer.BadParameter) as e:
        load_config(bad)
    msg = str(e.value)
    assert "calibrate_tiny.yaml: max_evaluations" in msg and "colour" in msg
    with pytest.raises(typer.BadParameter, match="method 'model' needs pretrain_table"):
        load_config(_config(tmp_path, pretrain_table=None))
    assert load_config(_config(tmp_path, pretrain_table=None, method="steps")).method == "steps"


def test_shipped_scenarios_validate():
    root = Path(__file__).parents[2] / "scenarios"
    for name in ("plastic_granulate", "wood_pellets", "wet_sand"):
        cfg = load_config(root / f"calibrate_{name}.yaml")
        assert isinstance(cfg, CalibrationConfig) and cfg.material == name
