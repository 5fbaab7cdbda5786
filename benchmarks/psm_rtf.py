"""Real-time factor of the single-actuation PSM twin (simulated s per wall s) at the default resolution.

The effector runs the scripted wave (lift behind the parcel, slide forward) so that the film,
parcel and effector contacts are all active. Best of N repeats from the same checkpoint. For
comparison: the reference needed ~3 h of wall time for a 250 s episode of the two-actuator
twin on a 32-core Xeon (rtf ~ 1/43), and the cost per particle-step measured here gives the
rtf the reference's full 5 mm film (280,000 spheres, dt = 5e-5 s) would have on this machine.

Ends with: BENCH rtf=... film_particles=... dt=...
"""

from __future__ import annotations

import argparse
import os
import subprocess
import time

import numpy as np

from dem.scenes.psm import PsmParams, PsmScene
from dem.scenes.psm_wave import ScriptedWave, run_wave

REFERENCE_RTF = 250.0 / (3 * 3600.0)  # two-actuator twin, 32-core Xeon (issue 4)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per repeat")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    params = PsmParams()
    t0 = time.perf_counter()
    base = PsmScene.build(params)
    print(f"scene ready in {time.perf_counter() - t0:.1f} s (cached after the first run)")
    blob = base.save_state()
    scene = PsmScene(params)
    scene.load_state(blob)
    wave = ScriptedWave()
    run_wave(scene, wave, 0.1)  # compile outside the timing
    walls, cpus = [], []
    for _ in range(args.repeats):
        scene.load_state(blob)
        t0, c0 = time.perf_counter(), time.process_time()
        run_wave(scene, wave, args.seconds)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    wall = min(walls)
    rtf_cpu = args.seconds / min(cpus)  # per CPU second of this process: what it would be alone
    rtf = args.seconds / wall
    n = scene.n_film
    steps = args.seconds / params.dt_s
    cost = wall / (steps * n)  # s per particle-step
    full_ref = 5e-5 / (280_000 * cost)
    d_mm = params.particle_diameter_m * 1e3
    print(f"film: {scene.shape[0]} x {scene.shape[1]} = {n} spheres of {d_mm:.0f} mm "
          f"({params.film_length_m} x {params.film_width_m} m section), {len(scene.bonds.pairs)} bonds, "
          f"dt = {params.dt_s:g} s")
    print(f"machine load average (1 min): {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (shared)")
    print("uptime:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    print(f"wall per simulated {args.seconds} s: best {wall:.2f} s, all {np.round(walls, 2).tolist()}")
    print(f"real-time factor: {rtf:.2f} (goal >= 1.0); per CPU second of this process {rtf_cpu:.2f}; "
          f"{steps / wall:,.0f} steps/s, "
          f"{cost * 1e9:.0f} ns per particle-step")
    print(f"reference (LIGGGHTS, 2 actuators, 32 cores): rtf {REFERENCE_RTF:.4f}; ours / reference = "
          f"{rtf / REFERENCE_RTF:.0f}")
    print(f"the reference's full 5 mm film (280,000 spheres, dt 5e-5 s) at this cost: rtf {full_ref:.5f}")
    print(f"BENCH rtf={rtf:.3f} film_particles={n} dt={params.dt_s:g} rtf_cpu={rtf_cpu:.3f} "
          f"load={os.getloadavg()[0]:.1f} bonds={len(scene.bonds.pairs)} "
          f"ns_per_particle_step={cost * 1e9:.1f} rtf_reference={REFERENCE_RTF:.4f}")


if __name__ == "__main__":
    main()
