"""One live calibration evaluation (static + dynamic angle) of plastic granulate, wall time.

Fills both scenes once (cached checkpoints, density adjusted by the cylinder fill, 5.2.1), then
times ``evaluate`` of one parameter set (best of --repeat) in the scenes of the live calibration
(dem.scenes.*.live_config; --preset default: the config classes' defaults). Wall time on this
shared machine depends on the load, so the process CPU time is printed too. The reference: 3021 and 2347
particles, dt = 1e-5 s, 30 s and 15 s simulated (in LIGGGHTS on 32 cores); the goal here is at
most 60 s of wall time on this 2-core machine. Ends with one BENCH line.
"""

from __future__ import annotations

import argparse
import os

from agents.calibration_live import LiveEvaluator
from dem.calibration_materials import table_5_1
from dem.scenes import lifting_cylinder as lc
from dem.scenes import rotating_drum as rd
from dem.scenes.lifting_cylinder import LiftingCylinder, adjust_density
from dem.scenes.rotating_drum import RotatingDrum

PARAMS = {"cof": 0.1, "cor": 0.4, "corf": 0.4, "cohesion_j_m3": 1e4}  # Table 5.4's plastic granulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--material", default="plastic_granulate")
    ap.add_argument("--preset", choices=["live", "default"], default="live")
    ap.add_argument("--serial", action="store_true", help="the drum after the heaps in this process")
    args = ap.parse_args()
    live = args.preset == "live"
    sc = lc.live_config(args.material) if live else lc.LiftingCylinderConfig()
    dc = rd.live_config(args.material) if live else rd.RotatingDrumConfig()
    bulk, dens = adjust_density(table_5_1(args.material), sc)
    print(f"bulk density fills: {[round(d, 1) for d in dens]} kg/m^3 (target {bulk.bulk_density}); "
          f"particle density {bulk.density:.1f} kg/m^3, up-scaling {bulk.upscaling}")
    static, drum = LiftingCylinder(bulk, sc), RotatingDrum(bulk, dc)
    static.fill()
    drum.fill()
    ev = LiveEvaluator(static, drum, use_cache=False, concurrent=not args.serial)
    best, best_cpu = float("inf"), float("inf")
    for k in range(args.repeat):  # the first run also starts the drum's process and loads its kernels
        s, d = ev(PARAMS)
        t = ev.last_times
        best, best_cpu = min(best, t["wall_s"]), min(best_cpu, t["static_cpu_s"] + t["drum_cpu_s"])
        how = "concurrently" if ev.concurrent else "one after the other"
        print(f"run {k}: static {s:.2f} deg in {t['static_s']:.1f} s (CPU {t['static_cpu_s']:.1f} s), "
              f"dynamic {d:.2f} deg in {t['drum_s']:.1f} s (CPU {t['drum_cpu_s']:.1f} s), {how}: "
              f"{t['wall_s']:.1f} s", flush=True)
    simulated_s = (static.cfg.fill_height_m * 1.2 + static.cfg.lift_clearance_m) / static.cfg.lift_speed_m_s
    drum_s = drum.cfg.spin_up_s + drum.cfg.snapshots * drum.cfg.snapshot_every_s
    print(f"static: {static.n_particles} particles, ~{simulated_s:.1f} s simulated + settling; dynamic: "
          f"{drum.n_particles} particles, {drum_s:.1f} s simulated; dt {static.cfg.dt_s} s; "
          "reference: 3021/2347 particles, dt 1e-5 s, 30 s/15 s")
    print(f"scenes: {sc}\n        {dc}\nload average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores "
          f"(wall time under load is CPU time / share of a core; cpu_s is both scenes' own)")
    print(f"BENCH eval_s={best:.1f} cpu_s={best_cpu:.1f} particles_static={static.n_particles} "
          f"heaps={static.cfg.heaps} concurrent={int(ev.concurrent)} "
          f"particles_dynamic={drum.n_particles} dt={static.cfg.dt_s} material={args.material} "
          f"load={os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
