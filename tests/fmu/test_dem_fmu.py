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


@pytest.fixture(scope="module")
def dem3_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from fmu.build import build_fmu

    return build_fmu("dem3", out_dir=tmp_path_factory.mktemp("dem3_fmu"))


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


class Dem:
    """One DEM FMU instance stepped by hand (the master's calls, without the master)."""

    def __init__(self, path: Path, **parameters: float | int | str):
        md = fmpy.read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path)),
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
            setter([self.vr[name]], [value.encode() if isinstance(value, str) else value])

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
