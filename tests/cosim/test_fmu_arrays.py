"""FMI 3.0 array outputs through cosim: recorded, connected, validated.

    dem3.fmu (surface_x, surface_z: Float64[64]) ──surface_z──> probe (Python participant, z: Real[64])
                                                 ──surface_z──> arr (pythonfmu3 FMU, profile: Float64[64];
                                                                     doubled = 2 profile, total = sum)
    cosim run -> timeseries.h5 (surface_z: 2-D, time x 64) / timeseries.csv (surface_z[0..63])

The FMU runs in `cosim run` / `cosim validate` child processes, and fmpy.simulate_fmu in another
one: several copies of pythonfmu's binaries in one process have been seen to corrupt the heap.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest
import yaml

from cosim.participant import Participant, Value, Variable
from cosim.recorders import CsvRecorder, Hdf5Recorder, read_column, read_series
from cosim.results import plot_panels

H = 0.02  # s, communication step (the DEM FMU's default output step)
STOP = 0.06  # s: three steps of the PSM scene, as tests/fmu/test_dem_fmu.py runs it
START = {"effector1_x": 0.15, "effector1_z": 1.466}  # the effector resting on the film
REPO = Path(__file__).resolve().parents[2]


ARRAY_FMU = '''"""An FMI 3.0 FMU: doubled = 2 * profile (Float64[64] arrays), total = sum, at each doStep."""

import numpy as np
from pythonfmu3 import Float64, Fmi3Causality, Fmi3Initial, Fmi3Slave, Fmi3Variability
from pythonfmu3.variables import Dimension

N = 64


class CosimTestArray3(Fmi3Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.profile = np.zeros(N)
        self.doubled = np.zeros(N)
        self.total = 0.0
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        profile = Float64("profile", causality=Fmi3Causality.input, start=0.0,
                          variability=Fmi3Variability.continuous, dimensions=[Dimension(start=str(N))])
        # pythonfmu3 0.3.4's own array setter calls np.reshape(newshape=...), gone in numpy 2.4
        profile.setter = lambda values: setattr(self, "profile", np.asarray(values, dtype=float))
        self.register_variable(profile)
        self.register_variable(Float64("doubled", causality=Fmi3Causality.output,
                                       variability=Fmi3Variability.continuous, initial=Fmi3Initial.exact,
                                       start=0.0, dimensions=[Dimension(start=str(N))]))
        self.register_variable(Float64("total", causality=Fmi3Causality.output,
                                       variability=Fmi3Variability.continuous, initial=Fmi3Initial.exact,
                                       start=0.0))

    def do_step(self, current_time, step_size):
        self.doubled = 2.0 * np.asarray(self.profile, dtype=float)
        self.total = float(np.sum(self.profile))
        return True
'''


class ArrayProbe(Participant):
    """Takes an array ``z`` (``size`` values) and outputs its lowest value one step later."""

    def __init__(self, size: int = 64):
        self.name = "probe"
        self.size = size
        self._z: list[float] = [math.nan] * size
        self._lowest = math.nan

    def variables(self) -> list[Variable]:
        return [Variable("z", "input", shape=(self.size,), start=[0.0] * self.size),
                Variable("level", "input", start=0.0),
                Variable("lowest", "output", start=math.nan),
                Variable("z_seen", "output", shape=(self.size,))]

    def setup(self, start_time: float, parameters: Mapping[str, Value]) -> None:
        self.set_inputs({k: v for k, v in parameters.items() if k == "z"})

    def set_inputs(self, values: Mapping[str, Value]) -> None:
        if "z" in values:
            self._z = list(values["z"])

    def step(self, t: float, dt: float) -> None:
        self._lowest = min(self._z)

    def get_outputs(self) -> dict[str, Value]:
        return {"lowest": self._lowest, "z_seen": list(self._z)}


@pytest.fixture(scope="module")
def dem3(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The FMI 3.0 DEM FMU, freshly built (as tests/fmu/conftest.py builds it)."""
    from fmu.build import build_fmu

    return build_fmu("dem3", out_dir=tmp_path_factory.mktemp("dem3_fmu"))


@pytest.fixture(scope="module")
def array_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small pythonfmu3 FMU with an array input, built from ARRAY_FMU."""
    from fmpy.validation import validate_fmu

    from cosim.build import build_fmu_from_script

    script = tmp_path_factory.mktemp("array_fmu") / "cosim_test_array3.py"
    script.write_text(ARRAY_FMU)
    path = build_fmu_from_script(script)
    assert validate_fmu(str(path)) == []
    return path


def _scenario(dem3: Path, connections: list[dict], fmt: str = "csv", probe_size: int = 64,
              arr: Path | None = None) -> dict:
    return {
        "name": "dem3_arrays", "start_time": 0.0, "stop_time": STOP, "step_size": H, "algorithm": "jacobi",
        "participants": [
            {"name": "dem", "kind": "fmu", "source": str(dem3), "start_values": START},
            {"name": "probe", "kind": "python", "source": f"{Path(__file__).resolve()}:ArrayProbe",
             "options": {"size": probe_size}},
        ] + ([{"name": "arr", "kind": "fmu", "source": str(arr)}] if arr else []),
        "connections": connections,
        "recording": {"variables": ["dem.parcel_z", "dem.surface_z", "probe.lowest", "probe.z_seen"]
                      + (["arr.doubled", "arr.total"] if arr else []),
                      "every": 1, "format": fmt},
    }


def _cosim(command: str, scenario: dict, tmp_path: Path, tag: str) -> subprocess.CompletedProcess:
    path = tmp_path / f"{tag}.yaml"
    path.write_text(yaml.safe_dump(scenario))
    extra = ["--results", str(tmp_path / tag), "--quiet"] if command == "run" else []
    return subprocess.run([sys.executable, "-m", "cosim.cli", command, str(path), *extra],
                          capture_output=True, text=True, timeout=300, cwd=REPO)


@pytest.fixture(scope="module")
def by_fmpy(dem3: Path) -> dict[str, list]:
    """surface_z and parcel_z as fmpy.simulate_fmu records them on the same step grid."""
    code = (
        "import fmpy, json, sys\n"
        f"r = fmpy.simulate_fmu(sys.argv[1], stop_time={STOP}, output_interval={H},\n"
        f"    output=['parcel_z', 'surface_z'], start_values={START!r})\n"
        "print(json.dumps({n: r[n].tolist() for n in r.dtype.names}))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(dem3)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


CONNECT = [{"from": "dem.surface_z", "to": "probe.z"}]


@pytest.mark.parametrize("fmt", ["hdf5", "csv"])
def test_cosim_run_records_and_connects_surface_z_as_fmpy_reads_it(dem3: Path, array_fmu: Path, by_fmpy: dict,
                                                                    fmt: str, tmp_path: Path) -> None:
    connections = [*CONNECT, {"from": "dem.surface_z", "to": "arr.profile"}]
    proc = _cosim("run", _scenario(dem3, connections, fmt, arr=array_fmu), tmp_path, fmt)
    assert proc.returncode == 0, proc.stderr[-3000:]
    (run_dir,) = (tmp_path / fmt / "dem3_arrays").iterdir()
    series = run_dir / ("timeseries.h5" if fmt == "hdf5" else "timeseries.csv")
    expected = np.array(by_fmpy["surface_z"])
    assert expected.shape == (round(STOP / H) + 1, 64)
    if fmt == "hdf5":
        import h5py

        with h5py.File(series, "r") as f:  # one 2-D dataset under the variable's name
            assert f["dem.surface_z"].shape == expected.shape and f["time"].shape == (expected.shape[0],)
    else:
        header = series.read_text().splitlines()[0].split(",")
        k = header.index("dem.surface_z[0]")
        assert header[k:k + 64] == [f"dem.surface_z[{i}]" for i in range(64)]
        assert header[k + 64] == "probe.lowest" and "dem.surface_z" not in header
        assert header[-65:] == [f"arr.doubled[{i}]" for i in range(64)] + ["arr.total"]
    surface = read_column(series, "dem.surface_z")
    assert surface.shape == expected.shape
    np.testing.assert_allclose(surface, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(read_column(series, "dem.parcel_z"), by_fmpy["parcel_z"], rtol=0, atol=1e-12)
    assert np.ptp(expected[-1]) > 0.2  # a film profile (edges above the sag), not a constant
    # the probe saw the array connected: in each step (Jacobi) the FMU's outputs at its start
    seen = read_column(series, "probe.z_seen")
    np.testing.assert_array_equal(seen[1:], surface[:-1])
    np.testing.assert_array_equal(read_column(series, "probe.lowest")[1:], surface[:-1].min(axis=1))
    # and the FMU with an array input: fmi3SetFloat64 of 64 values, doubled in its doStep
    np.testing.assert_array_equal(read_column(series, "arr.doubled")[1:], 2.0 * surface[:-1])
    np.testing.assert_allclose(read_column(series, "arr.total")[1:], surface[:-1].sum(axis=1), rtol=1e-12)
    columns, table = read_series(series)
    assert table.shape == (expected.shape[0], len(columns)) and len(columns) == 1 + 1 + 64 + 1 + 64 + 64 + 1
    # plot.png: one panel per array (its 64 columns), not one per element
    panels = plot_panels(columns)
    assert [label for label, _ in panels] == ["dem.parcel_z", "dem.surface_z[]", "probe.lowest",
                                              "probe.z_seen[]", "arr.doubled[]", "arr.total"]
    assert panels[1][1] == list(range(2, 66)) and (run_dir / "plot.png").stat().st_size > 1000


def test_arrays_cross_zenoh_from_a_served_dem_fmu(dem3: Path, by_fmpy: dict, tmp_path: Path,
                                                  free_tcp_port: int) -> None:
    """The DEM FMU served by `cosim serve`: its array's shape and values travel over zenoh."""
    from transport.served import start_server

    endpoint = f"tcp/127.0.0.1:{free_tcp_port}"
    served_yaml = tmp_path / "dem.yaml"
    served_yaml.write_text(yaml.safe_dump({"name": "dem", "kind": "fmu", "source": str(dem3)}))
    served = start_server(served_yaml, endpoint)
    try:
        scenario = _scenario(dem3, CONNECT, "hdf5")
        scenario["participants"][0]["transport"] = {"kind": "zenoh", "endpoint": endpoint, "timeout_s": 60.0}
        proc = _cosim("run", scenario, tmp_path, "remote")
    finally:
        served.stop()
    assert proc.returncode == 0, proc.stderr[-3000:]
    (run_dir,) = (tmp_path / "remote" / "dem3_arrays").iterdir()
    surface = read_column(run_dir / "timeseries.h5", "dem.surface_z")
    np.testing.assert_allclose(surface, by_fmpy["surface_z"], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(read_column(run_dir / "timeseries.h5", "probe.z_seen")[1:], surface[:-1])


def test_validate_refuses_array_connections_of_another_size_or_to_a_scalar(dem3: Path,
                                                                           tmp_path: Path) -> None:
    bad = [{"from": "dem.surface_z", "to": "probe.z"},  # 64 -> 32
           {"from": "dem.surface_x", "to": "probe.level"},  # array -> scalar
           {"from": "dem.parcel_z", "to": "dem.effector1_z"}]  # scalars: fine
    proc = _cosim("validate", _scenario(dem3, bad, probe_size=32), tmp_path, "bad")
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert ("size mismatch: 'dem.surface_z' is an array of 64 Real (shape [64]) but 'probe.z' is an array "
            "of 32 Real (shape [32])") in out
    assert "'dem.surface_x' is an array of 64 Real (shape [64]) but 'probe.level' is a scalar Real" in out
    assert "connections[0]" in out and "connections[1]" in out and "connections[2]" not in out
    ok = _cosim("validate", _scenario(dem3, CONNECT), tmp_path, "good")
    assert ok.returncode == 0, ok.stdout + ok.stderr


def test_an_array_input_takes_its_start_values_as_a_list(array_fmu: Path, tmp_path: Path) -> None:
    profile = [0.25 * i for i in range(64)]
    scenario = {
        "name": "array_start", "start_time": 0.0, "stop_time": 0.3, "step_size": 0.1,
        "participants": [{"name": "arr", "kind": "fmu", "source": str(array_fmu),
                          "start_values": {"profile": profile}}],
        "recording": {"variables": ["arr.doubled", "arr.total"], "format": "hdf5"},
    }
    proc = _cosim("run", scenario, tmp_path, "start")
    assert proc.returncode == 0, proc.stderr[-3000:]
    (run_dir,) = (tmp_path / "start" / "array_start").iterdir()
    doubled = read_column(run_dir / "timeseries.h5", "arr.doubled")
    assert doubled.shape == (4, 64)
    np.testing.assert_array_equal(doubled[0], 0.0)  # before the first doStep
    np.testing.assert_array_equal(doubled[1:], [[2.0 * v for v in profile]] * 3)
    assert list(read_column(run_dir / "timeseries.h5", "arr.total")[1:]) == [sum(profile)] * 3
    scenario["participants"][0]["start_values"] = {"profile": profile[:10], "total": [1.0, 2.0]}
    bad = _cosim("validate", scenario, tmp_path, "bad_start")
    out = bad.stdout + bad.stderr
    assert bad.returncode == 1, out
    assert "'arr.profile' is an array of 64 Real; 10 values is not" in out
    assert "'arr.total' is Real; [1.0, 2.0] is not" in out


def test_recorders_keep_arrays_and_refuse_a_row_of_the_wrong_size(tmp_path: Path) -> None:
    rows = [(0.0, [1.0, [0.5, 1.5, 2.5]]), (0.1, [2.0, [float("nan")] * 3]), (0.2, [3.0, [4.0, 5.0, 6.0]])]
    for rec, path in ((CsvRecorder(tmp_path / "a.csv"), tmp_path / "a.csv"),
                      (Hdf5Recorder(tmp_path / "a.h5", flush_every=2), tmp_path / "a.h5")):
        rec.open(["p.s", "p.a"], ["Real", "Real"], [(), (3,)])
        for t, values in rows:
            rec.record(t, values)
        with pytest.raises(ValueError, match=r"array 'p.a' has 2 values in this row; its shape says 3"):
            rec.record(0.3, [4.0, [1.0, 2.0]])
        rec.close()
        a = read_column(path, "p.a")
        np.testing.assert_array_equal(a[[0, 2]], [[0.5, 1.5, 2.5], [4.0, 5.0, 6.0]])
        assert a.shape == (3, 3) and np.isnan(a[1]).all()
        columns, table = read_series(path)
        assert columns == ["time", "p.s", "p.a[0]", "p.a[1]", "p.a[2]"] and table.shape == (3, 5)
