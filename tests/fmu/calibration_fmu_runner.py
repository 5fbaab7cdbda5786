"""Child process of test_dem_fmu_calibration.py: runs the DEM FMUs over the calibration scenes.

    python calibration_fmu_runner.py DEM.fmu DEM3.fmu CACHE_DIR  ->  one JSON line on stdout

Its own process because pythonfmu binaries share the host interpreter and several of them in
one process have been seen to corrupt the heap at exit; each FMU is extracted once here, so
its binary is loaded once however often it runs.
"""

from __future__ import annotations

import json
import sys

import fmpy
from fmpy.fmi2 import FMU2Slave

H = 0.1  # s, communication step
STATIC = {"scene": "lifting_cylinder", "container_diameter": 0.08, "fill_height": 0.06, "lift_speed": 0.05,
          "settle_time": 0.3, "aor_directions": 16}
STATIC_STOP = 2.0  # s: lift ~1.4 s, settling <= 0.3 s
# A 79-particle drum is chaotic: three end-face snapshots scattered 25-53 deg between fills and flipped
# the friction trend after round-off changes of the engine; five whole-surface snapshots kept a gap of
# 6.7-18.5 deg between COF 0.1 and 0.9 over three fill seeds.
DRUM = {"scene": "rotating_drum", "container_diameter": 0.12, "drum_length": 0.04, "spin_up_time": 0.8,
        "snapshots": 5, "snapshot_interval": 0.2, "aor_measure": "surface"}
DRUM_STOP = 1.8  # s: 0.8 s spin-up and 5 snapshots 0.2 s apart
STATIC_COFS = (0.05, 0.5)  # particle-particle COF: a bed that runs out flat, a heap
DRUM_COFS = (0.1, 0.9)
OUTPUTS = ["angle_of_repose", "aor_static", "aor_dynamic", "calibration_progress", "calibration_phase",
           "calibration_valid", "dem_substeps", "n_particles"]


def simulate(unzipped: str, settings: dict, stop: float, cache: str, fmi3: bool = False, **values) -> dict:
    """fmpy.simulate_fmu; every output's series as a list."""
    out = OUTPUTS + (["surface_x", "surface_z"] if fmi3 else [])
    r = fmpy.simulate_fmu(unzipped, stop_time=stop, output_interval=H, output=out,
                          start_values={**settings, "cache_dir": cache, **values})
    return {n: r[n].tolist() for n in r.dtype.names}


def reset_run(unzipped: str, cache: str) -> dict:
    """Step by hand, save the FMU state mid-lift, finish, restore, finish again; and in a new instance."""
    md = fmpy.read_model_description(unzipped)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    types = {v.name: v.type for v in md.modelVariables}

    def make() -> FMU2Slave:
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, instanceName="dem",
                        modelIdentifier=md.coSimulation.modelIdentifier)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        for name, value in {**STATIC, "cache_dir": cache, "material_cof": 0.6}.items():
            {"Real": fmu.setReal, "String": fmu.setString, "Integer": fmu.setInteger}[types[name]](
                [vr[name]], [value])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        return fmu

    def finish(fmu: FMU2Slave, t: float) -> list[float]:
        while t < STATIC_STOP - 1e-9:
            fmu.doStep(t, H)
            t += H
        return fmu.getReal([vr["angle_of_repose"], vr["calibration_progress"]]) + fmu.getInteger(
            [vr["calibration_phase"], vr["dem_substeps"]])

    fmu = make()
    t = 0.0
    for _ in range(5):
        fmu.doStep(t, H)
        t += H
    at_save = fmu.getReal([vr["calibration_progress"]])[0]
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)
    first = finish(fmu, t)
    fmu.setFMUstate(state)
    after_reset = fmu.getReal([vr["calibration_progress"]])[0]
    again = finish(fmu, t)
    fmu.freeFMUstate(state)
    fmu.terminate()
    fmu.freeInstance()
    other = make()
    restored = other.deSerializeFMUstate(blob)
    other.setFMUstate(restored)
    other.freeFMUstate(restored)
    elsewhere = finish(other, t)
    other.terminate()
    other.freeInstance()
    return {"progress_at_save": at_save, "progress_after_reset": after_reset, "first": first,
            "again": again, "elsewhere": elsewhere}


def refused(unzipped: str, cache: str, **values) -> str:
    """The log of an initialisation that must fail."""
    log: list[str] = []
    try:
        simulate_logged(unzipped, cache, log, values)
    except Exception as exc:  # fmpy raises on fmi2Error; the message is in the log
        return f"FAILED {exc} " + " | ".join(log)
    return "INITIALISED " + " | ".join(log)


def simulate_logged(unzipped: str, cache: str, log: list[str], values: dict) -> None:
    fmpy.simulate_fmu(unzipped, stop_time=H, output_interval=H, debug_logging=True,
                      logger=lambda *a: log.append(a[4].decode()),
                      start_values={**STATIC, "cache_dir": cache, **values})


def main() -> None:
    fmu2, fmu3, cache = sys.argv[1:4]
    d2, d3 = fmpy.extract(fmu2), fmpy.extract(fmu3)
    out = {
        "static": [simulate(d2, STATIC, STATIC_STOP, cache, material_cof=cof) for cof in STATIC_COFS],
        "drum": [simulate(d2, DRUM, DRUM_STOP, cache, material_cof=cof) for cof in DRUM_COFS],
        "static3": simulate(d3, STATIC, STATIC_STOP, cache, fmi3=True, material_cof=STATIC_COFS[1]),
        "reset": reset_run(d2, cache),
        "bad_material": refused(d2, cache, material="sand"),
        "bad_cor": refused(d2, cache, material_cor=1.5),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
