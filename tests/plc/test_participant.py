"""The PLC participant: scenario variables to tags, over S7 and OPC UA, lock-step and errors."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest
from plc.plc_support import PSM_YAML

from cosim.errors import ParticipantError
from cosim.participants.plc import PlcParticipant

MAP = {
    "inputs": {"sp": "unit1.slide_sp", "estop_ok": "estop_ok"},
    "outputs": {"x": "unit1.slide_cmd", "v": "unit1.slide_vel", "status": "unit1.status"},
}


def _spec(**options: object) -> SimpleNamespace:
    return SimpleNamespace(name="plc", source=str(PSM_YAML), start_values={}, options={**MAP, **options})


@pytest.mark.parametrize("protocol", ["s7", "opcua"])
def test_lock_step_move_matches_the_ramp(protocol: str) -> None:
    plc = PlcParticipant.from_spec(_spec(protocol=protocol, emulator=True), Path("."))
    variables = {v.name: v for v in plc.variables()}
    assert (variables["sp"].causality, variables["sp"].unit, variables["status"].type) == (
        "input",
        "m",
        "Integer",
    )
    plc.setup(0.0, {})
    try:
        plc.set_inputs({"sp": 0.6, "estop_ok": True})  # 0.1 m from 0.5 m: 2 sqrt(0.1) = 0.632 s
        dt, t, xs = 0.02, 0.0, []
        for _ in range(35):
            plc.step(t, dt)
            t += dt
            xs.append(plc.get_outputs()["x"])
        assert plc.cycles == 700  # 20 scans of 1 ms per 20 ms communication step
        assert xs[-1] == pytest.approx(0.6, abs=1e-6) and max(xs) <= 0.6 + 1e-6
        assert xs[15] == pytest.approx(0.5 + 0.5 * 0.32**2, abs=1e-4)  # x = a t^2 / 2 at t = 0.32 s
        assert plc.get_outputs()["v"] == 0.0
    finally:
        plc.terminate()


def test_unknown_and_read_only_tags_are_refused_before_the_run() -> None:
    with pytest.raises(ValueError) as info:
        PlcParticipant.from_spec(_spec(inputs={"a": "unit1.slide_spp", "b": "unit1.slide_pos"}), Path("."))
    text = str(info.value)
    assert "options.inputs.a: no tag 'unit1.slide_spp'" in text and "similar: unit1.slide_sp" in text
    assert "options.inputs.b: tag 'unit1.slide_pos' (DB10.DBD16:REAL) is read-only" in text
    with pytest.raises(ValueError, match=r"unknown option\(s\) \['colour'\]"):
        PlcParticipant.from_spec(_spec(colour="red"), Path("."))


def test_no_plc_listening_names_the_address() -> None:
    plc = PlcParticipant.from_spec(_spec(address="127.0.0.1:1"), Path("."))
    with pytest.raises(
        ParticipantError, match=r"participant 'plc': connect failed.*127.0.0.1:1.*cosim plc serve"
    ):
        plc.setup(0.0, {})


def test_a_plc_in_stop_is_reported_at_setup() -> None:
    from plc_emulator.host import ServeOptions, SoftPlc

    with SoftPlc(PSM_YAML, ServeOptions(s7="127.0.0.1:0", run=False)) as soft:
        host, port = soft.s7_address
        plc = PlcParticipant.from_spec(_spec(address=f"{host}:{port}"), Path("."))
        with pytest.raises(ParticipantError, match=r"is in STOP; start it"):
            plc.setup(0.0, {})
        plc.terminate()


def test_a_plc_that_stops_mid_run_fails_the_step_with_its_reason() -> None:
    plc = PlcParticipant.from_spec(_spec(emulator=True), Path("."))
    plc.setup(0.0, {})
    try:
        plc.step(0.0, 0.002)
        plc._emulator.runtime.stop("test: operator pressed STOP")
        with pytest.raises(ParticipantError, match=r"advance failed at t=0.002 s"):
            plc.step(0.002, 0.002)
    finally:
        plc.terminate()


def test_real_time_paces_to_the_wall_clock_while_the_plc_runs_free() -> None:
    import time

    plc = PlcParticipant.from_spec(_spec(emulator=True, clock="realtime"), Path("."))
    plc.setup(0.0, {})
    try:
        plc.set_inputs({"sp": 0.7, "estop_ok": True})
        t0 = time.perf_counter()
        for i in range(40):
            plc.step(i * 0.01, 0.01)
        wall = time.perf_counter() - t0
        scans = plc._emulator.runtime.cycle_count
    finally:
        plc.terminate()
    assert wall >= 0.4 - 1e-3  # never ahead of the wall clock
    assert wall < 2.0
    assert scans >= 200  # about 400 scans of 1 ms ran on their own in 0.4 s
    assert plc.cycles == 0  # the participant did not advance anything
    assert plc.get_outputs()["x"] > 0.5  # and the axis moved on the PLC's clock


def test_inputs_without_a_value_keep_the_plc_s_own() -> None:
    spec = _spec(emulator=True)
    spec.options["inputs"] = {"sp": "unit1.slide_sp", "tilt": "unit1.tilt_sp", "lift": "unit1.lift_sp"}
    spec.options["outputs"] = {"lift_cmd": "unit1.lift_cmd"}
    plc = PlcParticipant.from_spec(spec, Path("."))
    plc.setup(0.0, {})
    try:
        plc.set_inputs({"sp": 0.6})  # one write covers all three setpoints (DB10.DBD0..DBD8)
        for i in range(20):
            plc.step(i * 0.01, 0.01)
        assert plc._emulator.runtime.image["unit1.lift_sp"] == pytest.approx(0.1)  # not zeroed
        assert plc.get_outputs()["lift_cmd"] == pytest.approx(0.1)
        assert plc._emulator.runtime.image["unit1.slide_sp"] == pytest.approx(0.6)
    finally:
        plc.terminate()


def test_a_write_the_plc_refuses_names_the_tag(tmp_path: Path) -> None:
    """The participant's tag table says writable, the PLC's says read-only: the PLC decides."""
    from plc_emulator.host import ServeOptions, SoftPlc

    mine = tmp_path / "psm_edited.yaml"
    mine.write_text(
        PSM_YAML.read_text().replace(
            "{name: unit1.slide_pos, address: DB10.DBD16:REAL, access: read,",
            "{name: unit1.slide_pos, address: DB10.DBD16:REAL, access: readwrite,",
        )
    )
    with SoftPlc(PSM_YAML, ServeOptions(s7="127.0.0.1:0")) as soft:
        host, port = soft.s7_address
        spec = SimpleNamespace(
            name="plc",
            source=str(mine),
            start_values={},
            options={"address": f"{host}:{port}", "inputs": {"pos": "unit1.slide_pos"}, "outputs": {}},
        )
        plc = PlcParticipant.from_spec(spec, Path("."))
        plc.setup(0.0, {})
        try:
            plc.set_inputs({"pos": 1.0})
            with pytest.raises(ParticipantError) as info:
                plc.step(0.0, 0.001)
        finally:
            plc.terminate()
    text = str(info.value)
    assert "write of tag(s) unit1.slide_pos, sys.advance failed at t=0 s" in text
    assert "item 0: Accessing the object not allowed (0x03)" in text and "read-only in the PLC" in text
    assert soft.runtime.image["unit1.slide_pos"] == pytest.approx(0.5)  # unchanged


def test_a_value_that_does_not_fit_its_tag_is_named() -> None:
    spec = _spec(emulator=True)
    spec.options["inputs"] = {"status_in": "unit1.enable", "recipe_count": "rl.seed"}
    plc = PlcParticipant.from_spec(spec, Path("."))
    plc.setup(0.0, {})
    try:
        plc.set_inputs({"recipe_count": 2**40})
        with pytest.raises(
            ParticipantError, match=r"1099511627776 does not fit tag 'rl.seed' \(DB100.DBD12:DINT"
        ):
            plc.step(0.0, 0.001)
    finally:
        plc.terminate()


def test_lock_step_against_a_wall_clock_plc_says_what_to_set() -> None:
    from plc_emulator.host import ServeOptions, SoftPlc

    with SoftPlc(PSM_YAML, ServeOptions(s7="127.0.0.1:0", clock="realtime")) as soft:
        host, port = soft.s7_address
        plc = PlcParticipant.from_spec(_spec(address=f"{host}:{port}", clock="virtual"), Path("."))
        with pytest.raises(ParticipantError, match=r"runs on the wall clock.*set options.clock: realtime"):
            plc.setup(0.0, {})
        plc.terminate()


def test_load_state_of_a_lost_snapshot_is_an_error() -> None:
    import pickle

    plc = PlcParticipant.from_spec(_spec(emulator=True), Path("."))
    plc.setup(0.0, {})
    try:
        assert plc.can_save_state
        plc.step(0.0, 0.003)
        state = pickle.loads(plc.save_state())
        assert state["cycles"] == 3
        plc.step(0.003, 0.003)
        state["slot"] = 999  # never saved
        with pytest.raises(
            ParticipantError, match=r"did not return to snapshot slot 999 \(cycle 6, expected 3\)"
        ):
            plc.load_state(pickle.dumps(state))
    finally:
        plc.terminate()


@pytest.mark.parametrize("protocol", ["s7", "opcua"])
def test_array_elements_map_to_scalar_variables(protocol: str) -> None:
    spec = SimpleNamespace(
        name="plc",
        source=str(PSM_YAML),
        start_values={},
        options={
            "protocol": protocol,
            "emulator": True,
            "inputs": {},
            "outputs": {"r0": "hmi.recipe[0]", "r5": "hmi.recipe[5]", "s3": "rl.state[3]"},
        },
    )
    plc = PlcParticipant.from_spec(spec, Path("."))
    assert {v.name: v.type for v in plc.variables()} == {"r0": "Real", "r5": "Real", "s3": "Real"}
    plc.setup(0.0, {})
    try:
        img = plc._emulator.runtime.image
        img["hmi.recipe"] = [float(i) * 1.5 for i in range(16)]
        plc.step(0.0, 0.001)
        assert plc.get_outputs()["r0"] == 0.0 and plc.get_outputs()["r5"] == 7.5
    finally:
        plc.terminate()


def test_bad_array_elements_are_refused() -> None:
    with pytest.raises(ValueError) as info:
        PlcParticipant.from_spec(
            SimpleNamespace(
                name="plc",
                source=str(PSM_YAML),
                start_values={},
                options={
                    "inputs": {},
                    "outputs": {"a": "hmi.recipe[16]", "b": "hmi.recipe[x]", "c": "hmi.recipe"},
                },
            ),
            Path("."),
        )
    text = str(info.value)
    assert "'hmi.recipe[16]': hmi.recipe (DB20.DBD0:REAL[16]) has elements 0..15" in text
    assert "'hmi.recipe[x]': the index must be an integer" in text
    assert "is an array of 16; map one element of it, e.g. hmi.recipe[0]" in text
