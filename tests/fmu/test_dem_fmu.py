"""The DEM FMU: model description, scene selection, sub-steps, reset through FMU state.

    fmpy FMU2Slave ──effector pose/velocity──> dem.fmu (pythonfmu; fmu.dem_scenes -> dem.scenes.psm)
                   <──parcel pose, n_particles, dem_substeps──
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

H = 0.02  # s, communication step of these tests


def test_dem_fmus_validate(dem_fmu: Path, dem3_fmu: Path) -> None:
    for path in (dem_fmu, dem3_fmu):
        assert validate_fmu(str(path)) == []
        md = fmpy.read_model_description(str(path))
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        names = {v.name for v in md.modelVariables}
        assert {"parcel_x", "parcel_qw", "effector1_z", "effector2_vx", "scene", "particles_rate_hz"} <= names


def _init_in_subprocess(fmu: Path, start_values: dict) -> str:
    code = (
        "import fmpy\nlog = []\ntry:\n"
        f"    fmpy.simulate_fmu({str(fmu)!r}, stop_time=0.02, output_interval=0.02,\n"
        f"                      start_values={start_values!r}, debug_logging=True,\n"
        "                      logger=lambda *a: log.append(a[4].decode()))\n"
        "except Exception as exc:\n    print('FAILED', exc)\nprint('\\n'.join(log))\n"
    )
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120).stdout


def test_unknown_and_missing_scenes_fail_initialisation_with_a_clear_message(dem_fmu: Path) -> None:
    out = _init_in_subprocess(dem_fmu, {"scene": "sandpile"})
    assert "FAILED fmi2ExitInitializationMode" in out
    assert "parameter 'scene' = 'sandpile': unknown scene; choose one of psm, lifting_cylinder" in out
    out = _init_in_subprocess(dem_fmu, {"n_effectors": 3})
    assert "parameter 'n_effectors' = 3: must be 1 or 2" in out


_UNZIPPED: dict[Path, str] = {}


class Dem:
    """One DEM FMU instance stepped by hand (the master's calls, without the master).

    Instances share one extraction of the FMU, so its binary is loaded into the process once.
    """

    def __init__(self, path: Path, **parameters: float | int | str):
        md = fmpy.read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        unzipped = _UNZIPPED.setdefault(path, fmpy.extract(str(path)))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="dem")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.set(**parameters)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.t = 0.0

    def set(self, **values: float | int | str) -> None:
        for name, value in values.items():
            setter = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
                      "String": self.fmu.setString, "Boolean": self.fmu.setBoolean}[self.types[name]]
            setter([self.vr[name]], [value])

    def get(self, *names: str) -> list[float]:
        return [self.fmu.getReal([self.vr[n]])[0] if self.types[n] == "Real"
                else self.fmu.getInteger([self.vr[n]])[0] for n in names]

    def step(self, n: int, effector: tuple[float, float, float], lift_speed: float) -> np.ndarray:
        """n steps with the effector rising at ``lift_speed`` (m/s); parcel pose after each."""
        rows = []
        x, y, z = effector
        for _ in range(n):
            self.set(effector1_x=x, effector1_y=y, effector1_z=z, effector1_vz=lift_speed)
            self.fmu.doStep(self.t, H)
            self.t += H
            z += lift_speed * H
            rows.append(self.get("parcel_x", "parcel_y", "parcel_z", "parcel_vz", "parcel_qw"))
        return np.array(rows)

    def save(self) -> bytes:
        state = self.fmu.getFMUstate()
        try:
            return self.fmu.serializeFMUstate(state)
        finally:
            self.fmu.freeFMUstate(state)

    def load(self, blob: bytes) -> None:
        state = self.fmu.deSerializeFMUstate(blob)
        try:
            self.fmu.setFMUstate(state)
        finally:
            self.fmu.freeFMUstate(state)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


# --- over the PSM scene ------------------------------------------------------------------------

EFFECTOR_START = (0.15, 0.0, 1.466)  # m: the scene default effector, stroke 0 (eq. 4.18)


@pytest.fixture(scope="module")
def psm(dem_fmu: Path) -> Dem:
    dem = Dem(dem_fmu)
    yield dem
    dem.close()


def test_defaults_are_the_psm_scenes_so_the_film_cache_is_shared() -> None:
    from dem.scenes.psm import PsmParams
    from fmu.dem_scenes import default_values

    d, p = default_values(), PsmParams()
    assert d["effector1_x0"] == p.effector_x_m[0] and d["n_effectors"] == len(p.effector_x_m)
    assert (d["parcel_length"], d["parcel_width"], d["parcel_height"]) == p.parcel_size_m
    assert (d["parcel_x0"], d["parcel_mass"], d["friction_film_effector"]) == (
        p.parcel_x_m, p.parcel_mass_kg, p.film_effector_cof)
    assert (d["film_particle_diameter"], d["film_width"], d["film_edge_height"], d["film_slack"]) == (
        p.particle_diameter_m, p.film_width_m, p.film_edge_height_m, p.slack_fraction)


def test_initial_outputs_show_the_settled_parcel_on_the_film(psm: Dem) -> None:
    x, y, z, vz, qw = psm.get("parcel_x", "parcel_y", "parcel_z", "parcel_vz", "parcel_qw")
    assert x == pytest.approx(1.3, abs=0.05) and abs(y) < 1e-6
    assert abs(vz) < 1e-9  # settled: the initialisation ends at rest
    assert 1.0 < z < 2.0 and 0.9 < abs(qw) <= 1.0
    assert psm.get("n_particles")[0] > 100


def test_substeps_follow_from_the_dem_time_step(psm: Dem) -> None:
    from dem.scenes.psm import PsmParams

    psm.step(1, EFFECTOR_START, 0.0)
    assert psm.get("dem_substeps")[0] == round(H / PsmParams().dt_s)


def test_reset_through_fmu_state_restores_the_settled_film(dem_fmu: Path) -> None:
    """Same outputs after a reset as at the first start, and the same run after it, bit for bit."""
    dem = Dem(dem_fmu)
    try:
        first = dem.get("parcel_x", "parcel_y", "parcel_z", "parcel_vz", "parcel_qw")
        blob = dem.save()
        run1 = dem.step(15, EFFECTOR_START, 0.3)  # the effector rises into the film
        moved = dem.get("parcel_x", "parcel_y", "parcel_z", "parcel_vz", "parcel_qw")
        assert moved != first
        assert dem.get("effector1_fz")[0] < -1.0  # the film weighs on the rising effector (N)
        dem.load(blob)
        assert dem.get("parcel_x", "parcel_y", "parcel_z", "parcel_vz", "parcel_qw") == first
        dem.t = 0.0
        run2 = dem.step(15, EFFECTOR_START, 0.3)
        np.testing.assert_array_equal(run2, run1)
    finally:
        dem.close()
    other = Dem(dem_fmu)  # a fresh instance continues from the serialised state just the same
    try:
        other.load(blob)
        np.testing.assert_array_equal(other.step(15, EFFECTOR_START, 0.3), run1)
    finally:
        other.close()


def test_particle_frames_reach_a_zenoh_subscriber(dem_fmu: Path, free_tcp_port: int) -> None:
    """The FMU publishes from a child process (as a served DEM would); this process only views."""
    import json
    import threading

    import zenoh

    from fmu.particle_stream import decode_frame, particles_key

    endpoint = f"tcp/127.0.0.1:{free_tcp_port}"
    config = {"mode": "peer", "listen": {"endpoints": [endpoint]},
              "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}}}
    frames: list[tuple[float, np.ndarray]] = []
    keys: set[str] = set()
    got = threading.Event()
    viewer = zenoh.open(zenoh.Config.from_json5(json.dumps(config)))
    sub = viewer.declare_subscriber(particles_key("t7", "*"), lambda s: (
        keys.add(str(s.key_expr)), frames.append(decode_frame(bytes(s.payload.to_bytes()))), got.set()))
    code = (
        "import sys, zenoh, fmpy  # zenoh before the FMU (see fmu/particle_stream.py)\n"
        "r = fmpy.simulate_fmu(sys.argv[1], stop_time=2.0, output_interval=0.02, output=['n_particles'],\n"
        "    start_values={'particles_rate_hz': 25.0, 'zenoh_endpoint': sys.argv[2], 'run_id': 't7'})\n"
        "print(int(r['n_particles'][-1]))\n"
    )
    try:
        proc = subprocess.run([sys.executable, "-c", code, str(dem_fmu), endpoint], capture_output=True,
                              text=True, timeout=300)
        got.wait(2.0)
    finally:
        sub.undeclare()
        viewer.close()
    assert proc.returncode == 0, proc.stderr[-2000:]
    n = int(proc.stdout.strip().splitlines()[-1])
    assert frames, "no particle frame reached the subscriber"
    assert keys == {"cosim/t7/DemFmu/particles"}  # simulate_fmu names the instance after the model
    assert len(frames) <= 51  # at most one per 0.04 s of the 2 s (plus the one at t = 0)
    t_frame, pos = frames[-1]
    assert pos.shape == (n, 3)
    assert abs(t_frame / 0.04 - round(t_frame / 0.04)) < 1e-6  # on the 25 Hz grid
    assert 1.0 < float(np.median(pos[:, 2])) < 2.2  # film heights, not garbage


def test_fmi3_dem_fmu_steps_like_the_fmi2_one(dem_fmu: Path, dem3_fmu: Path) -> None:
    """In a subprocess: each simulate_fmu loads another copy of a pythonfmu binary, and several
    copies of pythonfmu's binaries in one process have been seen to corrupt the heap at exit."""
    import json

    code = (
        "import fmpy, json, sys\n"
        "kw = dict(stop_time=0.1, output_interval=0.02, output=['parcel_x', 'parcel_z', 'parcel_vz', "
        "'dem_substeps'], start_values={'effector1_x': 0.15, 'effector1_z': 1.466, 'effector1_vz': 0.3})\n"
        "out = {}\n"
        "for tag, path in (('two', sys.argv[1]), ('three', sys.argv[2])):\n"
        "    r = fmpy.simulate_fmu(path, **kw)\n"
        "    out[tag] = {n: r[n].tolist() for n in r.dtype.names}\n"
        "print(json.dumps(out))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(dem_fmu), str(dem3_fmu)], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    two, three = res["two"], res["three"]
    for name in ("parcel_x", "parcel_z", "parcel_vz"):
        assert three[name] == two[name]
    assert two["dem_substeps"][-1] > 1 and max(two["parcel_z"]) > min(two["parcel_z"])  # it stepped


def test_fmi3_surface_arrays_show_the_sagging_film_and_the_parcel_on_it(dem3_fmu: Path) -> None:
    """FMI 3.0 array outputs (64 Float64 each), read through fmpy: the highest particle centre per
    x bin is the film's sag between its frozen edges, with the parcel's centre in its own bin."""
    import json

    from fmu.dem_scenes import default_values

    code = (
        "import fmpy, json, sys\n"
        "r = fmpy.simulate_fmu(sys.argv[1], stop_time=0.06, output_interval=0.02,\n"
        "    output=['parcel_x', 'parcel_z', 'surface_x', 'surface_z'],\n"
        "    start_values={'effector1_x': 0.15, 'effector1_z': 1.466})\n"
        "print(json.dumps({n: r[n].tolist() for n in r.dtype.names}))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code, str(dem3_fmu)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    edge = default_values()["film_edge_height"]
    for k in range(len(r["time"])):
        x, z = np.array(r["surface_x"][k]), np.array(r["surface_z"][k])
        assert x.shape == z.shape == (64,)
        width = x[1] - x[0]
        np.testing.assert_allclose(np.diff(x), width, rtol=1e-9)
        assert z[0] == pytest.approx(edge, abs=0.01) and z[-1] == pytest.approx(edge, abs=0.01)
        assert edge - z[len(z) // 2] > 0.2  # the film sags between its edges
        i = int(np.floor((r["parcel_x"][k] - (x[0] - width / 2)) / width))
        assert z[i] == r["parcel_z"][k]  # the parcel's centre is the highest point of its bin
        assert z[i] > max(z[i - 1], z[i + 1])  # and stands above the film around it
