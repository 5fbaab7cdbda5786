"""What wrapping the PSM twin in an FMU costs: the DEM FMU stepped by fmpy against the PSM scene
stepped directly (its peer), on the same effector motion, plus the price of a reset through
FMI get/set FMU state against building the scene (from its settled-film cache).

Both sides run the same 0.02 s communication steps of the scripted lift (the effector rises
under the film behind the parcel), from the same settled state, best of N repeats.
Ends with: BENCH fmu_rtf=... direct_rtf=... fmu_over_direct=... reset_ms=... build_s=...
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

H = 0.02  # s, communication step
LIFT = 0.36  # m/s, Table 4.1 lift speed


def _direct(seconds: float, repeats: int) -> tuple[list[float], float]:
    from dem.scenes.psm import PsmParams, PsmScene

    t0 = time.perf_counter()
    scene = PsmScene.build(PsmParams())
    build_s = time.perf_counter() - t0
    blob = scene.save_state()
    x0, z0 = scene.params.effector_x_m[0], scene.params.effector_z_m
    walls = []
    for _ in range(repeats + 1):  # the first repeat compiles nothing but warms caches; dropped
        scene.load_state(blob)
        t0 = time.perf_counter()
        for k in range(round(seconds / H)):
            scene.set_effector_pose(0, (x0, 0.0, z0 + LIFT * k * H), (0.0, 0.0, LIFT))
            scene.advance(H)
        walls.append(time.perf_counter() - t0)
    return walls[1:], build_s


def _fmu(path: Path, seconds: float, repeats: int) -> tuple[list[float], list[float]]:
    import fmpy
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="dem")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    state = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(state)
    fmu.freeFMUstate(state)
    x0, z0 = fmu.getReal([vr["parcel_x"]])[0] - 0.3, 1.466
    ins = [vr[f"effector1_{c}"] for c in ("x", "y", "z", "vx", "vy", "vz")]
    walls, resets = [], []
    try:
        for _ in range(repeats + 1):
            t0 = time.perf_counter()
            restored = fmu.deSerializeFMUstate(blob)
            fmu.setFMUstate(restored)
            fmu.freeFMUstate(restored)
            resets.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            for k in range(round(seconds / H)):
                fmu.setReal(ins, [x0, 0.0, z0 + LIFT * k * H, 0.0, 0.0, LIFT])
                fmu.doStep(k * H, H)
                fmu.getReal([vr["parcel_x"], vr["parcel_z"]])
            walls.append(time.perf_counter() - t0)
    finally:
        fmu.terminate()
        fmu.freeInstance()
    return walls[1:], resets[1:]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per repeat")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    from fmu.build import build_fmu

    with tempfile.TemporaryDirectory() as tmp:
        path = build_fmu("dem", out_dir=Path(tmp))
        direct, build_s = _direct(args.seconds, args.repeats)
        wrapped, resets = _fmu(path, args.seconds, args.repeats)
    d, f = min(direct), min(wrapped)
    reset_ms = 1e3 * statistics.median(resets)
    print(f"PSM scene, {args.seconds:g} s simulated in steps of {H} s, best of {args.repeats}:")
    print(f"  scene directly   {d:.3f} s  (rtf {args.seconds / d:.2f})  all {[round(w, 3) for w in direct]}")
    print(f"  DEM FMU (fmpy)   {f:.3f} s  (rtf {args.seconds / f:.2f})  all {[round(w, 3) for w in wrapped]}")
    print(f"  FMU / direct     {f / d:.3f}")
    print(f"reset through FMU state: {reset_ms:.1f} ms (median); building the scene from its cache: "
          f"{build_s:.2f} s (a full initialisation without the cache takes tens of seconds)")
    print(f"BENCH fmu_rtf={args.seconds / f:.3f} direct_rtf={args.seconds / d:.3f} "
          f"fmu_over_direct={f / d:.3f} reset_ms={reset_ms:.2f} build_s={build_s:.2f}")


if __name__ == "__main__":
    main()
