"""The PLC in a co-simulation run by the master: the PSM program drives an actuator FMU over S7.

    plc (soft-PLC over S7, virtual time) --unit1.*_cmd--> actuator (FMU, axis setpoints)
    actuator.s_slide --> plc.parcel_x (the camera input, closing the loop through the PLC)

The master steps every 5 ms; the participant advances the PLC 5 scans of 1 ms per step.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import pytest
from plc.plc_support import PSM_YAML

from cosim.master import Cosimulation
from cosim.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]


def _scenario(tmp_path: Path, protocol: str, stop_s: float = 1.5, where: str = "emulator: true") -> Path:
    path = tmp_path / f"lockstep_{protocol}.yaml"
    path.write_text(
        textwrap.dedent(f"""
        name: plc_lockstep_{protocol}
        start_time: 0.0
        stop_time: {stop_s}
        step_size: 0.005
        algorithm: jacobi
        participants:
          - name: plc
            kind: plc
            source: {PSM_YAML}
            start_values: {{sp: 0.8}}
            options:
              protocol: {protocol}
              {where}
              clock: virtual
              inputs: {{sp: unit1.slide_sp, camera_x: parcel_x}}
              outputs: {{slide_cmd: unit1.slide_cmd, lift_cmd: unit1.lift_cmd, camera_seen: parcel_x}}
          - name: actuator
            kind: fmu
            source: {ROOT / "fmu" / "actuator_fmu.py"}
            parameters: {{unit: 1, command_mode: 3, initial_slide: 0.5, initial_tilt: 0.0,
                          initial_stroke: 0.1}}
        connections:
          - {{from: plc.slide_cmd, to: actuator.set_slide}}
          - {{from: plc.lift_cmd, to: actuator.set_stroke}}
          - {{from: actuator.s_slide, to: plc.camera_x}}
        recording:
          variables: [plc.slide_cmd, actuator.s_slide]
    """)
    )
    return path


def _run(path: Path) -> list[tuple[float, float, float]]:
    scenario, source = load_scenario(path)
    sim = Cosimulation.from_scenario(scenario, path.parent, source, [])
    trace = []
    try:
        sim.reset()
        while not sim.done:
            sim.step()
            out = sim.outputs()
            trace.append((out["plc.slide_cmd"], out["actuator.s_slide"], out["plc.camera_seen"]))
    finally:
        sim.close()
    return trace


def test_the_psm_program_drives_the_actuator_fmu(tmp_path: Path) -> None:
    trace = _run(_scenario(tmp_path, "s7"))
    t_move = 2.0 * math.sqrt(0.3 / 1.0)  # 0.3 m at 1 m/s^2: 1.095 s
    cmd, slide, seen = zip(*trace, strict=True)
    assert cmd[-1] == pytest.approx(0.8, abs=1e-6) and slide[-1] == pytest.approx(0.8, abs=1e-3)
    i_half = round(t_move / 2 / 0.005) - 1
    assert cmd[i_half] == pytest.approx(0.65, abs=0.01)  # half way at half the move time
    assert all(b - a <= 1.0 * 0.005 + 1e-6 for a, b in zip(cmd, cmd[1:], strict=False))  # <= v_max dt
    assert seen[-1] == pytest.approx(slide[-2], abs=1e-6)  # the camera tag carried the FMU's output back


def test_two_lock_step_co_simulations_are_identical(tmp_path: Path) -> None:
    first = _run(_scenario(tmp_path, "s7", 0.6))
    second = _run(_scenario(tmp_path, "s7", 0.6))
    assert first == second and len(set(first)) > 50


def test_opcua_and_s7_give_the_same_run(tmp_path: Path) -> None:
    s7 = _run(_scenario(tmp_path, "s7", 0.15))
    ua = _run(_scenario(tmp_path, "opcua", 0.15))
    assert s7 == ua  # the same REALs travel either way: equal to the bit


@pytest.mark.parametrize("protocol", ["s7", "opcua"])
def test_the_master_snapshots_and_restores_the_plc(tmp_path: Path, protocol: str) -> None:
    scenario, source = load_scenario(_scenario(tmp_path, protocol, 1.0))
    sim = Cosimulation.from_scenario(scenario, tmp_path, source, [])
    n = 40 if protocol == "s7" else 12  # OPC UA round trips cost ~5 times more
    try:
        sim.advance(0.1)
        snap = sim.snapshot()
        first = [tuple(sim.advance(0.1 + 0.005 * i).values()) for i in range(1, n + 1)]
        sim.restore(snap)
        second = [tuple(sim.advance(0.1 + 0.005 * i).values()) for i in range(1, n + 1)]
    finally:
        sim.close()
    assert first == second
    assert first[0] != first[-1]  # the axis moved in between


def test_a_cold_restart_at_setup_makes_runs_against_a_running_plc_reproducible(tmp_path: Path) -> None:
    from plc_emulator.host import ServeOptions, SoftPlc

    with SoftPlc(PSM_YAML, ServeOptions(s7="127.0.0.1:0")) as soft:
        host, port = soft.s7_address
        path = _scenario(tmp_path, "s7", 0.4, where=f"address: {host}:{port}\n              restart: cold")
        first, second = _run(path), _run(path)
        again = _run(_scenario(tmp_path, "s7", 0.4, where=f"address: {host}:{port}"))
    assert first == second  # each run starts from the PLC's initial memory
    assert again[0][0] == pytest.approx(first[-1][0], abs=0.01)  # without a restart it goes on from there
