"""The DEM FMU over the calibration scenes (lifting cylinder, rotating drum; reference 5.4.1).

    fmpy ──scene, material_cof/cor/corf/cohesion, scene settings──> dem.fmu / dem3.fmu
         <──aor_static / aor_dynamic, calibration_progress/phase/valid, surface_z[64] (FMI 3.0)──
    (fmu.dem_scenes_calibration -> dem.scenes.lifting_cylinder / rotating_drum, dem.measure)

    cosim run (scenario: dem FMU alone, lifting cylinder) -> timeseries.csv: dem.aor_static

Tiny scenes on the proxy material (126 spheres in the cylinder, 79 in the drum), their fills
cached in a temporary folder. The FMUs run in one child process (calibration_fmu_runner.py).
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu


def _runner() -> Any:
    """The child process's module (tests/fmu is no package: load it by path)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("calibration_fmu_runner",
                                                  Path(__file__).with_name("calibration_fmu_runner.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


runner = _runner()


@pytest.fixture(scope="module")
def cache(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("calibration_fills")


@pytest.fixture(scope="module")
def runs(dem_fmu: Path, dem3_fmu: Path, cache: Path) -> dict[str, Any]:
    proc = subprocess.run([sys.executable, runner.__file__, str(dem_fmu), str(dem3_fmu), str(cache)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _final(series: dict[str, list], name: str) -> Any:
    return series[name][-1]


def test_both_dem_fmus_validate_and_declare_the_calibration_interface(dem_fmu: Path, dem3_fmu: Path) -> None:
    for path in (dem_fmu, dem3_fmu):
        assert validate_fmu(str(path)) == []
        md = fmpy.read_model_description(str(path))
        names = {v.name: v for v in md.modelVariables}
        assert {"material", "material_cof", "material_cor", "material_corf", "material_cohesion",
                "aor_static", "aor_dynamic", "calibration_progress", "calibration_valid"} <= set(names)
        assert names["material_cohesion"].causality == "parameter"
        assert md.defaultExperiment is not None and md.defaultExperiment.stepSize == "0.02"
    three = {v.name: v for v in fmpy.read_model_description(str(dem3_fmu)).modelVariables}
    two = {v.name for v in fmpy.read_model_description(str(dem_fmu)).modelVariables}
    assert three["surface_z"].shape == (64,) and three["surface_x"].shape == (64,)
    assert "surface_z" not in two  # FMI 2.0 has no arrays
    assert set(three) - {"time", "surface_x", "surface_z"} == two  # one table, both versions


def test_static_angle_is_measured_and_rises_with_friction(runs: dict[str, Any]) -> None:
    """COF 0.05: the bed runs out nearly flat; COF 0.5: a heap (the tiny heap scatters by several
    degrees between neighbouring COFs, so the pair is far apart)."""
    low, high = runs["static"]
    assert _final(high, "calibration_valid")  # a heap was fitted
    for r in (low, high):
        assert _final(r, "calibration_phase") == 2
        assert _final(r, "calibration_progress") == 1.0 and _final(r, "aor_dynamic") == 0.0
        assert _final(r, "angle_of_repose") == _final(r, "aor_static")
        progress = np.array(r["calibration_progress"])
        assert np.all(np.diff(progress) >= 0) and 0 < progress[5] < 1
        assert r["dem_substeps"][1] == round(runner.H / 5e-5)  # the scene's dt: 2000 sub-steps a step
        assert r["dem_substeps"][-1] == 0  # measured: the heap holds still
    lo, hi = math.degrees(_final(low, "aor_static")), math.degrees(_final(high, "aor_static"))
    assert 0.05 < lo < 10.0 and lo + 5.0 < hi < 50.0, (lo, hi)


def test_dynamic_angle_is_measured_and_rises_with_friction(runs: dict[str, Any]) -> None:
    low, high = runs["drum"]
    for r in (low, high):
        assert _final(r, "calibration_phase") == 2 and _final(r, "calibration_valid")
        assert _final(r, "angle_of_repose") == _final(r, "aor_dynamic") and _final(r, "aor_static") == 0.0
    lo, hi = math.degrees(_final(low, "aor_dynamic")), math.degrees(_final(high, "aor_dynamic"))
    assert 10.0 < lo < hi - 3.0 and hi < 70.0, (lo, hi)


def test_the_fmu_measures_what_the_scenes_own_evaluation_measures(runs: dict[str, Any], cache: Path) -> None:
    """Same fill, same steps, same measurement: if this fails, dem.scenes.*.evaluate changed its
    procedure and fmu/dem_scenes_calibration.py must follow it."""
    from dem.calibration_materials import PROXY
    from dem.scenes.lifting_cylinder import LiftingCylinder, LiftingCylinderConfig
    from dem.scenes.rotating_drum import RotatingDrum, RotatingDrumConfig

    s, d = runner.STATIC, runner.DRUM
    cylinder = LiftingCylinder(PROXY, LiftingCylinderConfig(
        diameter_m=s["container_diameter"], fill_height_m=s["fill_height"], lift_speed_m_s=s["lift_speed"],
        settle_s=s["settle_time"], directions=s["aor_directions"]), cache)
    drum = RotatingDrum(PROXY, RotatingDrumConfig(
        diameter_m=d["container_diameter"], length_m=d["drum_length"], spin_up_s=d["spin_up_time"],
        snapshots=d["snapshots"], snapshot_every_s=d["snapshot_interval"], measure=d["aor_measure"]), cache)
    params = {"cor": 0.3, "corf": 0.1, "cohesion_j_m3": 0.0}
    assert cylinder.evaluate({**params, "cof": runner.STATIC_COFS[1]}) == pytest.approx(
        math.degrees(_final(runs["static"][1], "aor_static")), abs=1e-9)
    assert drum.evaluate({**params, "cof": runner.DRUM_COFS[0]}) == pytest.approx(
        math.degrees(_final(runs["drum"][0], "aor_dynamic")), abs=1e-9)


def test_fmi3_arrays_carry_the_heaps_outline(runs: dict[str, Any]) -> None:
    r = runs["static3"]
    x, z = np.array(r["surface_x"][-1]), np.array(r["surface_z"][-1])
    assert x.shape == z.shape == (64,)
    np.testing.assert_allclose(x, -x[::-1], atol=1e-12)  # bins symmetric about the cylinder's axis
    assert np.all(np.diff(x) > 0) and x[-1] - x[0] == pytest.approx(0.32 * 63 / 64)  # +-2 diameters
    filled = np.array(r["surface_z"][0])  # after initialisation: the bed inside the cylinder
    radius = 0.5 * runner.STATIC["container_diameter"]
    assert np.all(filled[np.abs(x) > radius + 0.005] == 0.0) and np.max(filled) > 0.03
    centre, rim = z[np.abs(x) < 0.01], z[np.abs(x) > 0.12]
    assert np.max(centre) > 0.01 and np.all(rim == 0.0)  # a heap in the middle, nothing beyond it
    assert np.max(z) < 0.06  # centres below the bed's fill height
    assert _final(r, "aor_static") == _final(runs["static"][1], "aor_static")  # the FMI 2.0 twin's run


def test_a_reset_through_fmu_state_repeats_the_measurement_exactly(runs: dict[str, Any]) -> None:
    r = runs["reset"]
    assert 0.1 < r["progress_at_save"] < 0.9 and r["progress_after_reset"] == r["progress_at_save"]
    assert r["first"][2] == 2 and r["first"][0] > 0.0  # measured
    assert r["again"] == r["first"]  # bit for bit after setFMUstate
    assert r["elsewhere"] == r["first"]  # and in a new instance from the serialised state


def test_bad_parameters_fail_initialisation_naming_them(runs: dict[str, Any]) -> None:
    assert runs["bad_material"].startswith("FAILED")
    assert "parameter 'material' = 'sand': choose one of proxy, plastic_granulate" in runs["bad_material"]
    assert runs["bad_cor"].startswith("FAILED")
    assert "parameter 'material_cor' = 1.5: must be >= 0 and a restitution in (0, 1]" in runs["bad_cor"]


def test_parameters_map_onto_the_scene_configs_and_bad_ones_are_named() -> None:
    """In-process: the parameter -> config mapping alone (no DEM run)."""
    from dem.scenes.lifting_cylinder import LiftingCylinderConfig
    from dem.scenes.lifting_cylinder import live_config as live_static
    from dem.scenes.rotating_drum import RotatingDrumConfig
    from fmu.dem_scenes_calibration import LiftingCylinderAdapter, RotatingDrumAdapter, calibration_defaults

    defaults = calibration_defaults()
    assert LiftingCylinderAdapter.config(defaults) == LiftingCylinderConfig()  # 0 = the scene's own
    live = LiftingCylinderAdapter.config({**defaults, "scene_preset": "live", "material": "wet_sand"})
    assert live == live_static("wet_sand")
    live = LiftingCylinderAdapter.config({**defaults, "scene_preset": "live",
                                          "material": "plastic_granulate"})
    assert live == live_static("plastic_granulate") and live.measure == "outline"  # session 6's reading
    tuned = LiftingCylinderAdapter.config({**defaults, "lift_speed": 0.02, "aor_measure": "surface",
                                           "fill_seed": 3, "dem_dt": 4e-5})
    assert (tuned.lift_speed_m_s, tuned.measure, tuned.seed, tuned.dt_s) == (0.02, "surface", 3, 4e-5)
    drum = RotatingDrumAdapter.config({**defaults, "drum_omega": 2 * math.pi / 3, "snapshots": 7,
                                       "drum_bed_only": True})
    assert drum.rpm == pytest.approx(20.0) and drum.snapshots == 7 and drum.bed_only
    assert RotatingDrumAdapter.config(defaults) == RotatingDrumConfig()
    for bad, message in (({"aor_measure": "faces"}, "parameter 'aor_measure' = 'faces': scene 'lifting_cyl"),
                         ({"lift_speed": -1.0}, "parameter 'lift_speed' = -1.0: must be > 0"),
                         ({"scene_preset": "fast"}, "parameter 'scene_preset' = 'fast'"),
                         ({"aor_directions": 2}, "parameter 'aor_directions' = 2")):
        with pytest.raises(ValueError, match=message.replace("(", r"\(")):
            LiftingCylinderAdapter.config({**defaults, **bad})
    with pytest.raises(ValueError, match="parameter 'fill_fraction' = 1.5"):
        RotatingDrumAdapter.config({**defaults, "fill_fraction": 1.5})


def test_two_heaps_are_averaged_as_the_scene_does_and_a_state_crosses_the_heap_boundary(cache: Path) -> None:
    """In-process (the adapter alone): aor_heaps = 2 measures the fills of seeds 0 and 1 one after
    the other; the mean equals LiftingCylinder.evaluate with heaps = 2, and a state saved during
    the second heap finishes the same."""
    from dem.calibration_materials import PROXY
    from dem.scenes.lifting_cylinder import LiftingCylinder
    from fmu.dem_scenes import default_values
    from fmu.dem_scenes_calibration import LiftingCylinderAdapter, calibration_defaults, open_dem_scene

    params = {**default_values(), **calibration_defaults(), **runner.STATIC, "aor_heaps": 2,
              "aor_measure": "outline", "material_cof": 0.5, "cache_dir": str(cache)}
    scene = open_dem_scene(params)
    blob, heaps_at_save = None, 0
    while scene.phase < 2:
        scene.advance(0.1, 0)
        if blob is None and scene.outputs()["calibration_progress"] > 0.6:
            blob, heaps_at_save = scene.save_state(), len(scene._samples)
    done = scene.outputs()
    assert heaps_at_save == 1 and len(scene._samples) == 2  # saved while the second heap was lifted
    assert done["aor_static"] == pytest.approx(math.radians(float(np.mean(scene._samples))), abs=1e-15)
    scene.load_state(blob)
    while scene.phase < 2:
        scene.advance(0.1, 0)
    assert scene.outputs() == done
    cylinder = LiftingCylinder(PROXY, LiftingCylinderAdapter.config(params), cache)
    assert (cylinder.cfg.heaps, cylinder.cfg.measure) == (2, "outline")
    expected = cylinder.evaluate({"cof": 0.5, "cor": 0.3, "corf": 0.1, "cohesion_j_m3": 0.0})
    assert math.degrees(done["aor_static"]) == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("measure", ["sides", "outline", "surface"])
def test_the_adapter_reads_a_cone_of_known_slope_by_each_measure(measure: str) -> None:
    """The FMU's lifting cylinder dispatches to the dem.measure reading its config names: each
    reads a synthetic 30 deg cone of 2 mm particles within 1 deg (the live preset reads 'outline')."""
    from types import SimpleNamespace

    from dem.measure import static_angle, static_angle_outline, static_angle_surface
    from dem.scenes.lifting_cylinder import LiftingCylinderConfig
    from fmu.dem_scenes_calibration import LiftingCylinderAdapter

    rng, r_p, base = np.random.default_rng(1), 2e-3, 0.06
    slope = math.tan(math.radians(30.0))
    q = rng.uniform([-base, -base, 0.0], [base, base, base * slope], (60000, 3))
    cone_r = (base * slope - q[:, 2]) / slope  # the cone's radius at each height
    inside = np.hypot(q[:, 0], q[:, 1]) + r_p / math.sin(math.radians(30.0)) <= cone_r
    x = q[inside][:15000] + [0.0, 0.0, r_p]
    fake = SimpleNamespace(sim=SimpleNamespace(state=SimpleNamespace(x=x, radius=np.full(len(x), r_p))),
                           cfg=LiftingCylinderConfig(measure=measure, directions=16))
    deg, fitted = LiftingCylinderAdapter._measure(fake)  # type: ignore[arg-type]
    assert fitted and abs(deg - 30.0) < 1.0, (measure, deg)
    readings = {"sides": lambda: static_angle(x, r_p, floor_z=0.0, center_xy=(0.0, 0.0), directions=16),
                "outline": lambda: static_angle_outline(x, r_p, 0.0, 16),
                "surface": lambda: static_angle_surface(x, r_p, 0.0, (0.0, 0.0))}
    assert deg == readings[measure]().angle_deg  # the reading named, not another one


def test_cosim_run_measures_the_static_angle_through_the_dem_fmu(runs: dict[str, Any], cache: Path,
                                                                 tmp_path: Path) -> None:
    """`cosim run` of a one-participant scenario (the DEM FMU's lifting cylinder, as a calibration
    in a co-simulation would run it): the recorded angle is the one simulate_fmu measured."""
    import csv
    import os

    import yaml

    repo = Path(__file__).resolve().parents[2]
    scenario = {
        "name": "dem_fmu_lifting_cylinder", "start_time": 0.0, "stop_time": runner.STATIC_STOP,
        "step_size": runner.H, "algorithm": "jacobi",
        "participants": [{"name": "dem", "kind": "fmu", "source": str(repo / "fmu" / "dem_fmu.py"),
                          "options": {"project_files": [str(repo / "fmu" / "dem_scenes.py"),
                                                        str(repo / "fmu" / "fmu_vars.py")]},
                          "parameters": {**runner.STATIC, "material_cof": runner.STATIC_COFS[1],
                                         "cache_dir": str(cache)}}],
        "connections": [],
        "recording": {"variables": ["dem.aor_static", "dem.calibration_progress", "dem.calibration_phase"],
                      "every": 1, "format": "csv"},
    }
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(scenario))
    results = tmp_path / "results"
    env = {**os.environ, "COSIM_CACHE_DIR": str(tmp_path / "fmu_cache")}  # a fresh build of the script
    proc = subprocess.run([sys.executable, "-m", "cosim.cli", "run", str(path), "--results", str(results),
                           "--quiet"], capture_output=True, text=True, timeout=600, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (run_dir,) = (results / "dem_fmu_lifting_cylinder").iterdir()
    rows = list(csv.DictReader((run_dir / "timeseries.csv").open()))
    progress = [float(r["dem.calibration_progress"]) for r in rows]
    assert progress[-1] == 1.0 and float(rows[-1]["dem.calibration_phase"]) == 2
    angle = _final(runs["static"][1], "aor_static")  # rad, by simulate_fmu
    assert float(rows[-1]["dem.aor_static"]) == pytest.approx(angle, abs=1e-12)
