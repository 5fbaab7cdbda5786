"""The PSM scenarios end to end through the master (issue 5).

    single:   wave (python) --axis setpoints--> actuator (FMU) --pose, velocity--> dem (FMU, psm)
    remote:   the same, with dem served by `cosim serve` in another process over zenoh
    vc:       hmi (python) --setpoints--> plc (S7, soft-PLC) --drive setpoints--> actuator1, actuator2
              --> dem; dem.parcel_x --> plc camera tag parcel_x
"""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from transport.served import start_server, write_yaml

from cosim.master import Cosimulation
from cosim.recorders import MemoryRecorder
from fmu.dem_scenes import default_values

REPO = Path(__file__).resolve().parents[2]
SCENARIOS = REPO / "scenarios"
SCENE_DEFAULTS = default_values()  # the film the scenarios run on (they keep its geometry)


def _copy(name: str, tmp_path: Path, stop_time: float | None = None, **changes: object) -> tuple[dict, Path]:
    """scenarios/<name>.yaml with absolute sources, written to tmp_path (optionally shortened)."""
    data = yaml.safe_load((SCENARIOS / f"{name}.yaml").read_text())
    for p in data["participants"]:
        where, _, attr = p["source"].partition(":")
        p["source"] = str((SCENARIOS / where).resolve()) + (f":{attr}" if attr else "")
        if "project_files" in p.get("options", {}):
            files = p["options"]["project_files"]
            p["options"]["project_files"] = [str((SCENARIOS / f).resolve()) for f in files]
    if stop_time is not None:
        data["stop_time"] = stop_time
    data.update(changes)
    path = tmp_path / f"{name}.yaml"
    return data, write_yaml(path, data)


def _run(path: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    rec = MemoryRecorder()
    sim = Cosimulation.from_file(path, recorders=[rec])
    assert sim.run().status == "ok"
    return sim.recorded_names, np.asarray(rec.time), np.column_stack([rec[n] for n in sim.recorded_names])


# The on-film bounds below use the scenario's own film parameters (the scene's defaults unless set).
def test_single_actuation_carries_the_parcel_past_3000_mm(tmp_path: Path) -> None:
    """`cosim run` as `make demo` runs it: the parcel passes x = 3.0 m within the 10 s, on the film."""
    results = tmp_path / "results"
    cmd = [sys.executable, "-m", "cosim.cli", "run", str(SCENARIOS / "psm_single_actuation.yaml"),
           "--results", str(results), "--quiet"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    (run_dir,) = (results / "psm_single_actuation").iterdir()
    assert (run_dir / "plot.png").stat().st_size > 10_000
    rows = list(csv.DictReader((run_dir / "timeseries.csv").open()))
    x = np.array([float(r["dem.parcel_x"]) for r in rows])
    y = np.array([float(r["dem.parcel_y"]) for r in rows])
    z = np.array([float(r["dem.parcel_z"]) for r in rows])
    assert x[0] == pytest.approx(1.3, abs=0.05)
    assert x.max() > 3.0, f"the parcel got only to x = {x.max():.3f} m"
    # on the film all the way, not off it sideways nor through it: the centre stays inside the
    # simulated section across and never sinks more than 0.8 m below the frozen edges
    scenario = yaml.safe_load((SCENARIOS / "psm_single_actuation.yaml").read_text())
    (dem,) = [q for q in scenario["participants"] if q["name"] == "dem"]
    film = {**SCENE_DEFAULTS, **dem["parameters"]}
    half_width, edge = film["film_width"] / 2, film["film_edge_height"]
    y_max, z_min = float(np.abs(y).max()), float(z.min())
    assert y_max < half_width, f"the parcel left the section at |y| = {y_max:.3f} m"
    assert z_min > edge - 0.8, f"the parcel fell to z = {z_min:.3f} m"
    # when it passes 3.0 m it rides on the rising film near the edge, not in free fall
    k = int(np.argmax(x > 3.0))
    assert float(z[k]) > edge - 0.6, f"z = {z[k]:.3f} m at x = {x[k]:.3f} m"


def test_dem_served_over_zenoh_gives_the_same_trajectory(tmp_path: Path, free_tcp_port: int) -> None:
    endpoint = f"tcp/127.0.0.1:{free_tcp_port}"
    local, local_path = _copy("psm_single_actuation", tmp_path, stop_time=0.6)
    remote = yaml.safe_load(yaml.safe_dump(local))
    remote["name"] = "psm_single_actuation_remote"
    dem = next(p for p in remote["participants"] if p["name"] == "dem")
    dem["transport"] = {"kind": "zenoh", "endpoint": endpoint, "timeout_s": 120.0}
    served = write_yaml(tmp_path / "dem.yaml", {k: dem[k] for k in ("name", "kind", "source")})
    remote_path = write_yaml(tmp_path / "remote.yaml", remote)
    server = start_server(served, endpoint, ready_timeout_s=180.0)
    try:
        names_r, t_r, values_r = _run(remote_path)
    finally:
        assert server.stop() == 0
    names_l, t_l, values_l = _run(local_path)
    assert names_r == names_l and np.array_equal(t_r, t_l) and len(t_r) == 7  # every 5 steps of 0.02 s
    np.testing.assert_allclose(values_r, values_l, rtol=0, atol=1e-9)
    px = names_l.index("dem.parcel_x")
    assert np.ptp(values_l[:, names_l.index("actuator.P_z")]) > 0.01  # the effector rose meanwhile
    assert np.ptp(values_l[:, px]) > 1e-4  # and the parcel felt it: the coupling crossed the wire


def test_virtual_commissioning_plc_drives_the_actuators_and_sees_the_parcel(tmp_path: Path) -> None:
    data, path = _copy("psm_virtual_commissioning", tmp_path, stop_time=2.2)
    plc = next(p for p in data["participants"] if p["name"] == "plc")
    plc["options"]["outputs"]["camera_x"] = "parcel_x"  # read the camera tag back from the PLC
    data["recording"] = {"variables": ["plc.u1_slide_cmd", "plc.u1_lift_cmd", "actuator1.s_slide",
                                       "actuator1.s_lift", "dem.parcel_x", "plc.camera_x", "plc.u1_status"],
                         "every": 1}
    write_yaml(path, data)
    names, t, v = _run(path)
    col = {n: v[:, i] for i, n in enumerate(names)}
    # the PLC ramps unit 1 towards the HMI's setpoints (0.5 -> 1.0 m, lift 0.1 -> 0.55 m in 1.97 s) ...
    assert col["plc.u1_slide_cmd"][-1] > 0.9 and col["plc.u1_lift_cmd"][-1] == pytest.approx(0.55, abs=1e-6)
    # ... and the actuator FMU (mode 4) follows the drive setpoints it gets over S7, one step behind
    np.testing.assert_allclose(col["actuator1.s_slide"][1:], col["plc.u1_slide_cmd"][:-1], atol=1e-4)
    np.testing.assert_allclose(col["actuator1.s_lift"][1:], col["plc.u1_lift_cmd"][:-1], atol=1e-4)
    # the camera tag holds the DEM's parcel x of the step before (REAL: float32)
    np.testing.assert_allclose(col["plc.camera_x"][2:], col["dem.parcel_x"][1:-1], atol=1e-6)
    assert int(col["plc.u1_status"][-1]) & 1  # unit 1 enabled, no E-stop


@pytest.mark.slow
def test_multi_actuation_unit_2_carries_the_parcel_past_3000_mm(tmp_path: Path) -> None:
    """4.5.1 with a scripted two-unit wave: unit 1 lifts the film, unit 2 comes back under it,
    the units swap heights and unit 2 carries the parcel past 3.0 m, on the film."""
    _, path = _copy("psm_multi_actuation", tmp_path)
    names, t, v = _run(path)
    col = {n: v[:, i] for i, n in enumerate(names)}
    x, y = col["dem.parcel_x"], col["dem.parcel_y"]
    assert x[0] == pytest.approx(1.3, abs=0.05)
    assert x.max() > 3.0, f"the parcel got only to x = {x.max():.3f} m"
    assert np.abs(y).max() < SCENE_DEFAULTS["film_width"] / 2  # on the section all the way
    assert col["dem.parcel_z"].min() > SCENE_DEFAULTS["film_edge_height"] - 0.8
    back = np.argmax(col["actuator2.P_x"] < 1.0)  # unit 2 got behind the parcel ...
    assert back > 0 and x[back] > col["actuator2.P_x"][back] + 0.15
    assert (col["actuator2.P_x"] - col["actuator1.P_x"]).min() > 0.3  # ... and the units never met
