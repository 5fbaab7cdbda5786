"""The PLC in a co-simulation run by the master: the PSM program drives an actuator FMU over S7.

    plc (soft-PLC over S7, virtual time) --unit1.*_cmd--> actuator (FMU, axis setpoints)
    actuator.s_slide --> plc.parcel_x (the camera input, closing the loop through the PLC)

The master steps every 5 ms; the participant advances the PLC 5 scans of 1 ms per step.
"""

from __future__ import annotations

import math

import pytest
from plc.plc_support import PSM_YAML

from cosim.master import Cosimulation
from cosim.plc_lockstep import PlcActuatorLoop


def _loop(protocol: str, stop_s: float = 1.5, **where: object) -> Cosimulation:
    """The lock-step loop of cosim.plc_lockstep with the camera tag read back as plc.camera_seen."""
    loop = PlcActuatorLoop(protocol=protocol, plc=dict(where) or {"emulator": True}, stop_time_s=stop_s,
                           extra_outputs={"camera_seen": "parcel_x"})
    return loop.cosimulation(f"plc_lockstep_{protocol}")


def _run(sim: Cosimulation) -> list[tuple[float, float, float]]:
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


def test_the_psm_program_drives_the_actuator_fmu() -> None:
    trace = _run(_loop("s7"))
    t_move = 2.0 * math.sqrt(0.3 / 1.0)  # 0.3 m at 1 m/s^2: 1.095 s
    cmd, slide, seen = zip(*trace, strict=True)
    assert cmd[-1] == pytest.approx(0.8, abs=1e-6) and slide[-1] == pytest.approx(0.8, abs=1e-3)
    i_half = round(t_move / 2 / 0.005) - 1
    assert cmd[i_half] == pytest.approx(0.65, abs=0.01)  # half way at half the move time
    assert all(b - a <= 1.0 * 0.005 + 1e-6 for a, b in zip(cmd, cmd[1:], strict=False))  # <= v_max dt
    assert seen[-1] == pytest.approx(slide[-2], abs=1e-6)  # the camera tag carried the FMU's output back


def test_two_lock_step_co_simulations_are_identical() -> None:
    first = _run(_loop("s7", 0.6))
    second = _run(_loop("s7", 0.6))
    assert first == second and len(set(first)) > 50


def test_opcua_and_s7_give_the_same_run() -> None:
    s7 = _run(_loop("s7", 0.15))
    ua = _run(_loop("opcua", 0.15))
    assert s7 == ua  # the same REALs travel either way: equal to the bit


@pytest.mark.parametrize("protocol", ["s7", "opcua"])
def test_the_master_snapshots_and_restores_the_plc(protocol: str) -> None:
    sim = _loop(protocol, 1.0)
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


def test_a_cold_restart_at_setup_makes_runs_against_a_running_plc_reproducible() -> None:
    from plc_emulator.host import ServeOptions, SoftPlc

    with SoftPlc(PSM_YAML, ServeOptions(s7="127.0.0.1:0")) as soft:
        host, port = soft.s7_address
        cold = {"address": f"{host}:{port}", "restart": "cold"}
        first, second = _run(_loop("s7", 0.4, **cold)), _run(_loop("s7", 0.4, **cold))
        again = _run(_loop("s7", 0.4, address=f"{host}:{port}"))
    assert first == second  # each run starts from the PLC's initial memory
    assert again[0][0] == pytest.approx(first[-1][0], abs=0.01)  # without a restart it goes on from there
