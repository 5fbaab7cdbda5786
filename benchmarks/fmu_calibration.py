"""What the DEM FMU costs over the calibration scenes: a measurement through the FMU (fmpy's
simulate_fmu, communication steps of --step s) against the scene's own ``evaluate`` (its peer),
the same fill, parameters and procedure, best of N; and what the FMI 3.0 array outputs cost.

Both start from the scene's cached fill (made once before timing). The angles must agree (the
FMU runs the scene's procedure step by step); the script says so and exits 1 if they do not.
Default scenes are the small ones of tests/fmu (proxy material, 126 and 79 spheres); --full
uses the scenes' default geometry (longer).
Ends with: BENCH static_fmu_s=... static_direct_s=... static_ratio=... dynamic_fmu_s=...
dynamic_direct_s=... dynamic_ratio=... fmi3_over_fmi2=... same_angles=1
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

SMALL = {
    "lifting_cylinder": {"container_diameter": 0.08, "fill_height": 0.06, "lift_speed": 0.05,
                         "settle_time": 0.3},
    "rotating_drum": {"container_diameter": 0.12, "drum_length": 0.04, "spin_up_time": 0.8, "snapshots": 3,
                      "snapshot_interval": 0.2},
}
PARAMS = {"cof": 0.5, "cor": 0.3, "corf": 0.1, "cohesion_j_m3": 0.0}  # Table 5.2 ranges' middle


def _scene(name: str, settings: dict, cache: Path):
    """The scene object the FMU wraps, with the FMU's settings (0 / absent = the scene's)."""
    from dem.calibration_materials import PROXY
    from fmu.dem_scenes_calibration import LiftingCylinderAdapter, RotatingDrumAdapter

    adapter = {"lifting_cylinder": LiftingCylinderAdapter, "rotating_drum": RotatingDrumAdapter}[name]
    cfg = adapter.config(settings)  # the FMU's own mapping of its parameters
    if name == "lifting_cylinder":
        from dem.scenes.lifting_cylinder import LiftingCylinder

        return LiftingCylinder(PROXY, cfg, cache)
    from dem.scenes.rotating_drum import RotatingDrum

    return RotatingDrum(PROXY, cfg, cache)


def _stop_s(scene, name: str) -> float:
    """FMU stop time that covers the longest procedure (s)."""
    c = scene.cfg
    if name == "rotating_drum":
        return c.spin_up_s + c.snapshots * c.snapshot_every_s + 0.1
    sim = scene.fill()
    top = float((sim.state.x[:, 2] + sim.state.radius).max())
    return (top + c.lift_clearance_m) / c.lift_speed_m_s + c.settle_s + 0.1


def _fmu_run(unzipped: str, name: str, settings: dict, cache: Path, stop: float, step: float,
             fmi3: bool) -> tuple[float, float]:
    import fmpy

    values = {"scene": name, "cache_dir": str(cache), "material_cof": PARAMS["cof"],
              "material_cor": PARAMS["cor"], "material_corf": PARAMS["corf"],
              "material_cohesion": PARAMS["cohesion_j_m3"], **settings}
    out = ["angle_of_repose", "calibration_phase"] + (["surface_z"] if fmi3 else [])
    t0 = time.perf_counter()
    r = fmpy.simulate_fmu(unzipped, stop_time=stop, output_interval=step, start_values=values, output=out)
    wall = time.perf_counter() - t0
    if r["calibration_phase"][-1] != 2:
        sys.exit(f"{name}: the FMU did not finish its procedure by t = {stop:.2f} s")
    return wall, math.degrees(float(r["angle_of_repose"][-1]))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--step", type=float, default=0.02, help="communication step (s)")
    ap.add_argument("--full", action="store_true", help="the scenes' default geometry, not the small one")
    args = ap.parse_args()
    import fmpy

    from fmu.build import build_fmu

    results: dict[str, tuple[float, float]] = {}
    same = True
    with tempfile.TemporaryDirectory() as tmp:
        cache = Path(tmp) / "fills"
        d2 = fmpy.extract(str(build_fmu("dem", out_dir=Path(tmp))))
        d3 = fmpy.extract(str(build_fmu("dem3", out_dir=Path(tmp))))
        fmi3_ratio = math.nan
        for name in ("lifting_cylinder", "rotating_drum"):
            settings = {} if args.full else SMALL[name]
            scene = _scene(name, settings, cache)
            scene.fill()  # cached before any timing
            stop = _stop_s(scene, name)
            direct, fmu = [], []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                angle_direct = scene.evaluate(PARAMS)
                direct.append(time.perf_counter() - t0)
                wall, angle_fmu = _fmu_run(d2, name, settings, cache, stop, args.step, fmi3=False)
                fmu.append(wall)
            same &= abs(angle_fmu - angle_direct) < 1e-9
            results[name] = (min(direct), min(fmu))
            print(f"{name} ({scene.n_particles} particles, {stop:.2f} s simulated, steps of {args.step} s), "
                  f"best of {args.repeats}:")
            print(f"  scene.evaluate   {min(direct):.3f} s   angle {angle_direct:.6f} deg")
            print(f"  DEM FMU (fmpy)   {min(fmu):.3f} s   angle {angle_fmu:.6f} deg   "
                  f"FMU / direct {min(fmu) / min(direct):.3f}")
            if name == "lifting_cylinder":
                three = min(_fmu_run(d3, name, settings, cache, stop, args.step, fmi3=True)[0]
                            for _ in range(args.repeats))
                fmi3_ratio = three / min(fmu)
                print(f"  DEM FMU 3.0 with surface_z[64] recorded every step: {three:.3f} s "
                      f"({fmi3_ratio:.3f} x the FMI 2.0 run)")
    (sd, sf), (dd, df) = results["lifting_cylinder"], results["rotating_drum"]
    print("angles: " + ("FMU == scene.evaluate" if same else "FMU DIFFERS from scene.evaluate"))
    print(f"BENCH static_fmu_s={sf:.3f} static_direct_s={sd:.3f} static_ratio={sf / sd:.3f} "
          f"dynamic_fmu_s={df:.3f} dynamic_direct_s={dd:.3f} dynamic_ratio={df / dd:.3f} "
          f"fmi3_over_fmi2={fmi3_ratio:.3f} same_angles={int(same)}")
    if not same:
        sys.exit(1)


if __name__ == "__main__":
    main()
