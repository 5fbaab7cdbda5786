"""The actuator FMU (FMI 2.0 and 3.0) against hand-computed trajectories of Table 4.1's limits.

    fmpy ──set inputs──> actuator.fmu (pythonfmu, fmu.actuator inside) ──P_x, P_z, flags──> asserts
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

L0 = 0.150 + 0.966  # l_end + l_cylinder (m)
H_JOINT = 0.350  # m
X0 = 0.6  # default initial slide position (m)


@pytest.mark.parametrize("name", ["actuator", "actuator3"])
def test_fmus_validate_and_can_carry_state(fmu_dir: Path, name: str) -> None:
    path = fmu_dir / f"{name}.fmu"
    assert validate_fmu(str(path)) == []
    md = fmpy.read_model_description(str(path))
    cs = md.coSimulation
    assert md.fmiVersion == ("3.0" if name.endswith("3") else "2.0")
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate  # fmpy's names for FMI 2 and 3
    outputs = {v.name for v in md.modelVariables if v.causality == "output"}
    assert {"P_x", "P_y", "P_z", "v_slide", "v_lift", "omega_tilt", "limit_flag", "velocity_flag"} <= outputs


def _slide_analytic(t: np.ndarray) -> np.ndarray:
    """Slide at 1 m/s^2 from rest up to 1 m/s (reached at t = 1 s), then constant velocity."""
    return np.where(t <= 1.0, X0 + 0.5 * t**2, X0 + 0.5 + (t - 1.0))


def _stroke_analytic(t: np.ndarray) -> np.ndarray:
    """Lift at 0.5 m/s^2 up to 0.36 m/s (t = 0.72 s), then 0.36 m/s until the 0.55 m end stop."""
    s = np.where(t <= 0.72, 0.25 * t**2, 0.1296 + 0.36 * (t - 0.72))
    return np.minimum(s, 0.55)


def test_acceleration_mode_follows_eqs_4_9_to_4_18(fmu_dir: Path) -> None:
    res = fmpy.simulate_fmu(str(fmu_dir / "actuator.fmu"), stop_time=2.4, output_interval=0.02,
                            start_values={"a_slide": 1.0, "a_lift": 0.5},
                            output=["P_x", "P_y", "P_z", "v_slide", "v_lift", "velocity_flag", "limit_flag"])
    t = res["time"]
    np.testing.assert_allclose(res["P_x"], _slide_analytic(t), atol=1e-9)
    np.testing.assert_allclose(res["P_z"], L0 + _stroke_analytic(t) + H_JOINT, atol=1e-9)
    np.testing.assert_allclose(res["P_y"], 0.0, atol=1e-12)
    assert res["v_slide"].max() == pytest.approx(1.0, abs=1e-12)  # Table 4.1 slide limit
    assert res["v_lift"].max() == pytest.approx(0.36, abs=1e-12)  # Table 4.1 lift limit
    at = {round(x, 2): i for i, x in enumerate(t)}
    assert not res["velocity_flag"][at[0.5]] and res["velocity_flag"][at[1.5]]
    assert not res["limit_flag"][at[1.8]] and res["limit_flag"][at[2.0]]  # end stop at 1.888 s
    assert res["v_lift"][at[2.0]] == 0.0


def test_accelerations_beyond_the_limits_are_clipped_and_reported(fmu_dir: Path) -> None:
    res = fmpy.simulate_fmu(str(fmu_dir / "actuator.fmu"), stop_time=0.4, output_interval=0.02,
                            start_values={"a_slide": 5.0}, output=["P_x", "command_clipped"])
    np.testing.assert_allclose(res["P_x"], _slide_analytic(res["time"]), atol=1e-9)
    assert res["command_clipped"][1:].all()


@pytest.mark.parametrize(("unit", "d_slide", "moved"), [(1, 0.05, 0.05), (1, 0.1, 0.0625), (2, 0.1, 0.1)])
def test_relative_mode_moves_per_period_and_ends_at_rest(fmu_dir: Path, unit: int, d_slide: float,
                                                          moved: float) -> None:
    """4.5.1: each 0.5 s the unit moves by the command (clipped to eq. 4.24/4.25) and stops."""
    res = fmpy.simulate_fmu(str(fmu_dir / "actuator.fmu"), stop_time=2.0, output_interval=0.05,
                            start_values={"command_mode": 1, "unit": unit, "d_slide": d_slide},
                            output=["P_x", "v_slide", "at_rest", "command_clipped"])
    for k in range(1, 5):
        i = int(np.argmin(abs(res["time"] - 0.5 * k)))
        assert res["P_x"][i] == pytest.approx(X0 + k * moved, abs=1e-9)
    mid = int(np.argmin(abs(res["time"] - 0.25)))
    assert res["v_slide"][mid] == pytest.approx(2 * moved / 0.5, rel=1e-9)  # peak of the triangle
    assert res["command_clipped"][-1] == (d_slide > moved + 1e-12)


def test_setpoint_mode_reaches_the_effector_setpoint_time_optimally(fmu_dir: Path) -> None:
    """1 m at 1 m/s^2 and 1 m/s: accelerate 1 s, brake 1 s, arrive at t = 2 s."""
    res = fmpy.simulate_fmu(str(fmu_dir / "actuator.fmu"), stop_time=2.4, output_interval=0.02,
                            start_values={"command_mode": 2, "set_P_x": X0 + 1.0},
                            output=["P_x", "v_slide", "at_rest"])
    t = res["time"]
    at = {round(x, 2): i for i, x in enumerate(t)}
    assert res["P_x"][at[1.0]] == pytest.approx(X0 + 0.5, abs=3e-3)
    assert res["v_slide"].max() == pytest.approx(1.0, abs=2e-3)
    assert res["P_x"][at[1.9]] < X0 + 1.0 - 1e-3
    assert res["P_x"][at[2.1]] == pytest.approx(X0 + 1.0, abs=1e-12)
    assert res["at_rest"][-1]


def test_axis_setpoint_mode_tilts_and_lifts(fmu_dir: Path) -> None:
    res = fmpy.simulate_fmu(str(fmu_dir / "actuator.fmu"), stop_time=3.0, output_interval=0.05,
                            start_values={"command_mode": 3, "set_slide": X0, "set_tilt": 0.2,
                                          "set_stroke": 0.3},
                            output=["P_y", "P_z", "phi_tilt", "s_lift", "at_rest"])
    l = L0 + 0.3
    assert res["phi_tilt"][-1] == pytest.approx(0.2, abs=1e-12)
    assert res["P_y"][-1] == pytest.approx(np.sin(0.2) * l, abs=1e-12)  # eq. 4.17
    assert res["P_z"][-1] == pytest.approx(np.cos(0.2) * l + H_JOINT, abs=1e-12)  # eq. 4.18
    assert res["at_rest"][-1]


def test_fmi3_variant_gives_the_same_trajectory(fmu_dir: Path) -> None:
    kw = {"stop_time": 1.5, "output_interval": 0.02, "start_values": {"a_slide": -1.0, "alpha_tilt": 0.9},
          "output": ["P_x", "P_y", "P_z", "omega_tilt"]}
    two = fmpy.simulate_fmu(str(fmu_dir / "actuator.fmu"), **kw)
    three = fmpy.simulate_fmu(str(fmu_dir / "actuator3.fmu"), **kw)
    for name in kw["output"]:
        np.testing.assert_allclose(three[name], two[name], rtol=0, atol=1e-12)
    assert abs(two["P_y"][-1]) > 0.05  # the tilt really moved the effector sideways


def _open(path: Path) -> tuple[FMU2Slave, dict[str, int], str]:
    md = fmpy.read_model_description(str(path))
    unzip = fmpy.extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="act")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}, unzip


def _run(fmu: FMU2Slave, vr: dict[str, int], t0: float, steps: int, a: float) -> list[list[float]]:
    rows = []
    for k in range(steps):
        fmu.setReal([vr["a_slide"], vr["a_lift"]], [a, -0.5 * a])
        fmu.doStep(t0 + k * 0.02, 0.02)
        rows.append(fmu.getReal([vr["P_x"], vr["P_z"], vr["v_slide"]]))
    return rows


def test_serialised_fmu_state_restores_the_unit_exactly(fmu_dir: Path) -> None:
    fmu, vr, _ = _open(fmu_dir / "actuator.fmu")
    try:
        fmu.setReal([vr["set_stroke"]], [0.0])
        _run(fmu, vr, 0.0, 10, -0.5)  # lift up first so the later commands do not hit the stop
        _run(fmu, vr, 0.2, 15, 1.0)
        state = fmu.getFMUstate()
        blob = fmu.serializeFMUstate(state)
        fmu.freeFMUstate(state)
        first = _run(fmu, vr, 0.5, 25, 1.0)
        _run(fmu, vr, 1.0, 10, -1.0)  # wander off
        restored = fmu.deSerializeFMUstate(blob)
        fmu.setFMUstate(restored)
        fmu.freeFMUstate(restored)
        again = _run(fmu, vr, 0.5, 25, 1.0)
        assert again == first
        assert first[-1][0] > first[0][0] + 0.2  # it did move
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_bad_parameter_fails_initialisation_naming_it(fmu_dir: Path) -> None:
    """In a subprocess: a fatal FMI status must not take the test runner with it."""
    code = (
        "import fmpy, sys\n"
        "log = []\n"
        "try:\n"
        f"    fmpy.simulate_fmu({str(fmu_dir / 'actuator.fmu')!r}, stop_time=0.1, output_interval=0.02,\n"
        "                      start_values={'unit': 3}, debug_logging=True,\n"
        "                      logger=lambda *a: log.append(a[4].decode()))\n"
        "except Exception as exc:\n"
        "    print('FAILED', exc)\n"
        "print('\\n'.join(log))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert "FAILED fmi2ExitInitializationMode" in proc.stdout
    assert "parameter 'unit' = 3: must be 1 or 2" in proc.stdout


def test_follow_mode_tracks_a_drive_profile_one_step_behind(fmu_dir: Path) -> None:
    """Mode 4: a ramp within Table 4.1's limits is reached at the end of each step, exactly."""
    fmu, vr, _ = _open_with(fmu_dir / "actuator.fmu", command_mode=4)
    try:
        h, got, want = 0.02, [], []
        for k in range(100):
            t = k * h
            target = X0 + 0.5 * min(t, 0.3) ** 2 + 0.3 * max(t - 0.3, 0.0)  # 1 m/s^2 up to 0.3 m/s
            fmu.setReal([vr["set_slide"], vr["set_stroke"]], [target, 0.1])
            fmu.doStep(t, h)
            got.append(fmu.getReal([vr["s_slide"], vr["v_slide"]]))
            want.append(target)
        got = np.array(got)
        np.testing.assert_allclose(got[:, 0], want, atol=1e-12)
        assert got[-1, 1] == pytest.approx(0.3, abs=1e-12)  # the axis runs at the profile's speed
        assert not fmu.getBoolean([vr["velocity_flag"], vr["limit_flag"]])[0]
        fmu.setReal([vr["set_slide"]], [9.0])  # beyond the slide's 3.5 m end: clamped and flagged
        fmu.doStep(2.0, h)
        assert fmu.getBoolean([vr["limit_flag"]]) == [True]
    finally:
        fmu.terminate()
        fmu.freeInstance()


def _open_with(path: Path, **parameters: int) -> tuple[FMU2Slave, dict[str, int], str]:
    md = fmpy.read_model_description(str(path))
    unzip = fmpy.extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="act")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    for name, value in parameters.items():
        fmu.setInteger([vr[name]], [value])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, vr, unzip
