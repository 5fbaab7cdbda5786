"""The FMU participant: equals fmpy's own simulation, FMI 2 and 3, state save/load, failures."""

from __future__ import annotations

import ctypes
import math
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from cosim.commands import run_scenario
from cosim.errors import ParticipantError
from cosim.master import Cosimulation
from cosim.participants.fmu import FmuParticipant
from cosim.recorders import Hdf5Recorder, MemoryRecorder, read_column, read_series
from cosim.scenario import Scenario


def one_fmu(source, outputs, step, stop, parameters=None, start_values=None, name="one") -> dict:
    return {
        "name": name, "stop_time": stop, "step_size": step,
        "participants": [{"name": "p", "kind": "fmu", "source": str(source),
                          "parameters": parameters or {}, "start_values": start_values or {}}],
        "recording": {"variables": [f"p.{o}" for o in outputs]},
    }


def test_built_fmus_pass_fmpy_validation(msd_fmus, gain3_fmu, wide3_fmu):
    for path in [*msd_fmus.values(), gain3_fmu, wide3_fmu]:
        assert validate_fmu(str(path)) == []


@pytest.mark.parametrize("which", ["lag", "mass1", "gain3"])
def test_cosim_run_equals_fmpy_simulate_fmu(which, lag_fmu_path, msd_fmus, gain3_fmu, write_scenario,
                                            tmp_path):
    """Issue 2, test a: one FMU through `cosim run` equals fmpy.simulate_fmu to 1e-12 (FMI 2 and 3)."""
    if which == "gain3":
        path, outputs = gain3_fmu, ["y", "z", "count"]
        params, starts = {"gain": 3.0}, {"u": 0.25}
    elif which == "lag":
        path, outputs = lag_fmu_path, ["y", "n_steps"]
        params, starts = {"K": 2.0, "T": 0.3, "y0": 0.5}, {"u": 1.0}
    else:
        path, outputs = msd_fmus["mass1"], ["x1", "v1"]
        params, starts = {"k1": 12.0}, {"x1": 0.7, "F_c": 0.5}
    step, stop = 0.01, 1.5
    scenario = write_scenario(one_fmu(path, outputs, step, stop, params, starts, name=f"a_{which}"))
    assert run_scenario(scenario, tmp_path / "results", True, False, None, None) == 0
    (series,) = (tmp_path / "results" / f"a_{which}").glob("*/timeseries.csv")
    columns, ours = read_series(series)
    ref = fmpy.simulate_fmu(str(path), stop_time=stop, output_interval=step, output=outputs,
                            start_values={**params, **starts})
    assert len(ours) == len(ref) == 151
    np.testing.assert_allclose(ours[:, 0], ref["time"], rtol=0, atol=1e-12)
    for j, name in enumerate(outputs, start=1):
        assert columns[j] == f"p.{name}"
        np.testing.assert_allclose(ours[:, j], ref[name], rtol=0, atol=1e-12)


def test_single_mass_matches_the_damped_oscillator(msd_fmus, tmp_path):
    """Physics: m x'' + c x' + k x = 0 from x(0)=1, v(0)=0, against the closed form."""
    m, k, c = 1.0, 10.0, 0.1
    rec = MemoryRecorder()
    scenario = Scenario.model_validate(one_fmu(msd_fmus["mass1"], ["x1"], 0.01, 3.0,
                                               {"m1": m, "k1": k, "c1": c}, {"x1": 1.0}))
    Cosimulation.from_scenario(scenario, tmp_path, recorders=[rec]).run()
    zeta, wn = c / (2 * math.sqrt(k * m)), math.sqrt(k / m)
    wd = wn * math.sqrt(1 - zeta**2)
    t = rec.time
    x = np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))
    np.testing.assert_allclose(rec["p.x1"], x, rtol=0, atol=1e-9)  # RK4, 10 substeps of 1 ms


def test_fmi3_fmu_runs_through_the_fmi3_adapter(gain3_fmu, tmp_path):
    p = FmuParticipant("g", gain3_fmu)
    assert p.md.fmiVersion == "3.0"
    assert {v.name: (v.causality, v.type) for v in p.variables()} == {
        "gain": ("parameter", "Real"), "u": ("input", "Real"), "y": ("output", "Real"),
        "z": ("output", "Real"), "enable": ("input", "Boolean"), "count": ("output", "Integer"),
        "positive": ("output", "Boolean")}
    p.setup(0.0, {"gain": 3.0})
    assert p.get_outputs() == {"y": 0.0, "z": 0.0, "count": 0, "positive": False}
    for k in range(4):
        p.set_inputs({"u": 0.5, "enable": k < 2})
        p.step(k * 0.25, 0.25)
    out = p.get_outputs()
    assert out == {"y": 1.5, "z": 0.25, "count": 4, "positive": True}
    assert type(out["count"]) is int and type(out["positive"]) is bool
    p.terminate()


def test_fmi3_64_bit_integers_go_through_their_own_calls(wide3_fmu):
    # through fmi3GetInt32 these values would be cut to 32 bits
    p = FmuParticipant("w", wide3_fmu)
    assert {v.name: v.type for v in p.variables()} == {
        "wide_in": "Integer", "wide_out": "Integer", "counter_in": "Integer", "counter_out": "Integer"}
    p.setup(0.0, {})
    wide, counter = -3_000_000_123, 2**63 + 5
    p.set_inputs({"wide_in": wide, "counter_in": counter})
    p.step(0.0, 0.1)
    assert p.get_outputs() == {"wide_out": 2 * wide, "counter_out": counter + 1}
    with pytest.raises(ParticipantError, match=r"-1 is outside the range of 'counter_in' \(UInt64: 0 to "):
        p.set_inputs({"wide_in": 1, "counter_in": -1})
    with pytest.raises(ParticipantError, match=r"'wide_in' \(Int64: -9223372036854775808 to "):
        p.set_inputs({"wide_in": 2**63})
    p.terminate()


def test_fmi3_adapter_takes_each_fmi_type_through_its_own_c_type():
    from cosim.participants.fmu import _Fmi2, _Fmi3

    assert _Fmi3.ctypes["Float32"] is ctypes.c_float and _Fmi3.cname["Float32"] == "Float32"
    assert {t: ctypes.sizeof(_Fmi3.ctypes[t]) for t in ("Int8", "UInt16", "Int32", "UInt64")} == {
        "Int8": 1, "UInt16": 2, "Int32": 4, "UInt64": 8}
    assert _Fmi3.cname["Enumeration"] == "Int64" and _Fmi2.cname["Enumeration"] == "Integer"


@pytest.mark.parametrize("which", ["mass1", "gain3"])
def test_save_and_load_state_roll_back(which, msd_fmus, gain3_fmu):
    path = gain3_fmu if which == "gain3" else msd_fmus["mass1"]
    p = FmuParticipant("p", path)
    assert p.can_save_state
    p.setup(0.0, {})
    drive = {"u": 1.0} if which == "gain3" else {"F_c": 1.0}
    p.set_inputs(drive)
    p.step(0.0, 0.1)
    saved, before = p.save_state(), p.get_outputs()
    for k in range(1, 4):
        p.step(0.1 * k, 0.1)
    assert p.get_outputs() != before
    p.load_state(saved)
    assert p.get_outputs() == before
    p.step(0.1, 0.1)
    again = p.get_outputs()
    p.load_state(saved)
    p.step(0.1, 0.1)
    assert p.get_outputs() == again  # the rolled-back state steps the same way
    p.terminate()


def test_failed_do_step_names_participant_call_status_and_time(lag_fmu_path, tmp_path):
    scenario = Scenario.model_validate(one_fmu(lag_fmu_path, ["y"], 0.1, 2.0, {"fail_at": 0.5}))
    rec = MemoryRecorder()
    sim = Cosimulation.from_scenario(scenario, tmp_path, recorders=[rec])
    with pytest.raises(ParticipantError) as info:
        sim.run()
    err = info.value
    assert (err.participant, err.call) == ("p", "fmi2DoStep")
    assert err.time == pytest.approx(0.5)
    assert "status error; the FMU logged: doStep failed on purpose (t >= fail_at)" in str(err)
    assert sim.summary.status == "failed" and sim.summary.steps == 5
    np.testing.assert_allclose(rec.time, [0.0, 0.1, 0.2, 0.3, 0.4, 0.5])  # the steps before are kept


def test_unknown_parameter_fails_before_t0_not_in_fmi(msd_fmus, tmp_path):
    from cosim.errors import ScenarioError

    scenario = Scenario.model_validate(one_fmu(msd_fmus["mass1"], ["x1"], 0.1, 1.0, {"k9": 1.0}))
    with pytest.raises(ScenarioError, match=r"participants\[0\]\.parameters\.k9.*no parameter 'k9'.*k1"):
        Cosimulation.from_scenario(scenario, tmp_path)


def test_setting_an_unknown_variable_names_what_can_be_set(msd_fmus):
    p = FmuParticipant("m", msd_fmus["mass1"])
    with pytest.raises(ParticipantError, match=r"'m': set failed at t=0 s: no variable 'zz' "
                                               r"\(inputs and parameters: m1, k1, c1, n_sub, F_c\)"):
        p.setup(0.0, {"zz": 1.0})
    p.terminate()


def test_pythonfmu_state_handling_only_when_the_script_defines_it(fmu_cache, msd_fmus):
    """pythonfmu's default state is the registered variables: a script must declare that it is complete."""
    from cosim.build import build_fmu_from_script

    script = Path(__file__).resolve().parent / "fmus" / "cosim_test_nostate.py"
    hidden = FmuParticipant("h", build_fmu_from_script(script))
    assert not hidden.can_save_state
    assert FmuParticipant("m", msd_fmus["mass1"]).can_save_state


def test_hdf5_keeps_the_steps_before_a_failure(lag_fmu_path, tmp_path):
    from cosim.recorders import Hdf5Recorder

    scenario = Scenario.model_validate(one_fmu(lag_fmu_path, ["y"], 0.1, 2.0, {"fail_at": 0.5}))
    path = tmp_path / "series.h5"
    sim = Cosimulation.from_scenario(scenario, tmp_path, recorders=[Hdf5Recorder(path, flush_every=100)])
    with pytest.raises(ParticipantError):
        sim.run()
    columns, table = read_series(path)  # rows buffered at the failure were written by close()
    assert columns == ["time", "p.y"]
    np.testing.assert_allclose(table[:, 0], [0.0, 0.1, 0.2, 0.3, 0.4, 0.5], atol=1e-12)


def test_string_variables_pass_through(fmu_cache, tmp_path):
    from cosim.build import build_fmu_from_script

    path = build_fmu_from_script(Path(__file__).resolve().parent / "fmus" / "cosim_test_text.py")
    assert validate_fmu(str(path)) == []
    data = {"name": "text", "stop_time": 0.3, "step_size": 0.1,
            "participants": [{"name": "t", "kind": "fmu", "source": str(path),
                              "start_values": {"who": "world"}}],
            "events": [{"time": 0.2, "variable": "t.who", "action": "set", "value": "cosim"}],
            "recording": {"variables": ["t.greeting", "t.n", "t.who"]}}
    rec = MemoryRecorder()
    h5 = Hdf5Recorder(tmp_path / "text.h5", flush_every=3)  # one flush mid-run, the rest at close
    Cosimulation.from_scenario(Scenario.model_validate(data), tmp_path, recorders=[rec, h5]).run()
    assert list(rec["t.greeting"]) == ["", "hello world", "hello world", "hello cosim"]
    assert list(rec["t.n"]) == [0, 1, 2, 3] and rec["t.who"][-1] == "cosim"
    # HDF5 keeps String variables as text (variable-length UTF-8), numbers as float64
    assert list(read_column(tmp_path / "text.h5", "t.greeting")) == list(rec["t.greeting"])
    assert list(read_column(tmp_path / "text.h5", "t.who")) == ["world", "world", "world", "cosim"]
    np.testing.assert_array_equal(read_column(tmp_path / "text.h5", "t.n"), [0.0, 1.0, 2.0, 3.0])
    columns, table = read_series(tmp_path / "text.h5")  # the float table: text columns are NaN there
    assert columns == ["time", "t.greeting", "t.n", "t.who"]
    assert np.isnan(table[:, 1]).all() and list(table[:, 2]) == [0.0, 1.0, 2.0, 3.0]


def test_hdf5_without_types_takes_text_columns_from_the_first_row(tmp_path):
    rec = Hdf5Recorder(tmp_path / "untyped.h5")
    rec.open(["a.s", "a.x"])
    rec.record(0.0, ["α", 1.5])
    rec.record(0.1, ["b", 2.5])
    rec.close()
    assert list(read_column(tmp_path / "untyped.h5", "a.s")) == ["α", "b"]
    np.testing.assert_array_equal(read_column(tmp_path / "untyped.h5", "a.x"), [1.5, 2.5])
    with pytest.raises(KeyError, match=r"no column 'a.y' \(columns: time, a.s, a.x\)"):
        read_column(tmp_path / "untyped.h5", "a.y")


def test_state_tokens_when_the_fmu_cannot_serialize(tmp_path):
    """canGetAndSetFMUstate without canSerializeFMUstate: save_state gives a token for a kept state."""
    import subprocess
    import sys

    script = Path(__file__).resolve().parent / "fmus" / "cosim_test_handles.py"
    subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", str(script), "-d", str(tmp_path),
                    "--handle-state"], check=True, capture_output=True, cwd=tmp_path)
    p = FmuParticipant("h", tmp_path / "CosimTestHandles.fmu")
    assert p.can_save_state and not p.md.coSimulation.canSerializeFMUstate
    p.setup(0.0, {})
    p.step(0.0, 0.5)
    token = p.save_state()
    assert token.startswith(b"cosim-fmu-state:")
    p.step(0.5, 0.5)
    assert p.get_outputs() == {"x": 1.0}
    p.load_state(token)
    assert p.get_outputs() == {"x": 0.5}
    p.terminate()
    p.setup(0.0, {})  # a new instance: the old token is refused, clearly
    with pytest.raises(ParticipantError, match="loads only states it saved since its last setup"):
        p.load_state(token)
    p.terminate()
