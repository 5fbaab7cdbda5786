"""Real-time factor of the single-actuation PSM twin (simulated s per wall s) at the default resolution.

The effector runs the scripted wave (lift behind the parcel, slide forward) so that the film,
parcel and effector contacts are all active. Best of N repeats from the same checkpoint, with
the stepper on one thread and as a team of two (bitwise equal results), interleaved so that
both see the same machine load; ``rtf`` is the faster, the one the scene's automatic choice
keeps (``rtf_1t``, ``rtf_2t``: each; ``rtf_cpu``: one thread per CPU second of this process). For
comparison: the reference needed ~3 h of wall time for a 250 s episode of the two-actuator
twin on a 32-core Xeon (rtf ~ 1/43), and the cost per particle-step measured here gives the
rtf the reference's full 5 mm film (280,000 spheres, dt = 5e-5 s) would have on this machine.

Ends with: BENCH rtf=... film_particles=... dt=...
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np

from dem.scenes.psm import PsmParams, PsmScene
from dem.scenes.psm_wave import ScriptedWave, run_wave

REFERENCE_RTF = 250.0 / (3 * 3600.0)  # two-actuator twin, 32-core Xeon (issue 4)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds per repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--burners", type=int, default=0,
                    help="start this many busy-looping processes (nice 5) to emulate a loaded machine")
    args = ap.parse_args()
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"], preexec_fn=lambda: os.nice(5))
               for _ in range(args.burners)]
    try:
        run(args)
    finally:
        for b in burners:
            b.kill()


def run(args: argparse.Namespace) -> None:
    """The timing and the report (main without the load emulation)."""

    params = PsmParams()
    t0 = time.perf_counter()
    base = PsmScene.build(params)
    print(f"scene ready in {time.perf_counter() - t0:.1f} s (cached after the first run)")
    blob = base.save_state()
    wave = ScriptedWave()
    scenes = {th: PsmScene(params, threads=th) for th in (1, 2)}
    for scene in scenes.values():  # compile outside the timing
        scene.load_state(blob)
        run_wave(scene, wave, 0.1)
    walls: dict[int, list[float]] = {1: [], 2: []}
    cpus: dict[int, list[float]] = {1: [], 2: []}
    for _ in range(args.repeats):
        for th, scene in scenes.items():
            scene.load_state(blob)
            t0, c0 = time.perf_counter(), time.process_time()
            run_wave(scene, wave, args.seconds)
            walls[th].append(time.perf_counter() - t0)
            cpus[th].append(time.process_time() - c0)
    rtf_t = {th: args.seconds / min(w) for th, w in walls.items()}
    best = max(rtf_t, key=rtf_t.get)
    wall = min(walls[best])
    rtf_cpu = args.seconds / min(cpus[1])  # one thread per CPU second of this process: what it would be alone
    rtf = rtf_t[best]
    scene = scenes[1]
    n = scene.n_film
    steps = args.seconds / params.dt_s
    cost = wall / (steps * n)  # s per particle-step
    full_ref = 5e-5 / (280_000 * cost)
    d_mm = params.particle_diameter_m * 1e3
    print(f"film: {scene.shape[0]} x {scene.shape[1]} = {n} spheres of {d_mm:.0f} mm "
          f"({params.film_length_m} x {params.film_width_m} m section), {len(scene.bonds.pairs)} bonds, "
          f"dt = {params.dt_s:g} s")
    print(f"machine load average (1 min): {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (shared); "
          f"{args.burners} busy-looping burner process(es) started by this benchmark")
    print("uptime:", subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip())
    for th in (1, 2):
        print(f"{th} thread(s): wall per simulated {args.seconds} s: best {min(walls[th]):.2f} s, all "
              f"{np.round(walls[th], 2).tolist()}; real-time factor {rtf_t[th]:.2f}")
    print(f"real-time factor: {rtf:.2f} with {best} thread(s) (goal >= 1.0); 2 threads / 1 thread = "
          f"{rtf_t[2] / rtf_t[1]:.2f}; one thread per CPU second of this process {rtf_cpu:.2f}; "
          f"{steps / wall:,.0f} steps/s, {cost * 1e9:.0f} ns per particle-step")
    print(f"reference (LIGGGHTS, 2 actuators, 32 cores): rtf {REFERENCE_RTF:.4f}; ours / reference = "
          f"{rtf / REFERENCE_RTF:.0f}")
    print(f"the reference's full 5 mm film (280,000 spheres, dt 5e-5 s) at this cost: rtf {full_ref:.5f}")
    print(f"BENCH rtf={rtf:.3f} film_particles={n} dt={params.dt_s:g} rtf_cpu={rtf_cpu:.3f} "
          f"load={os.getloadavg()[0]:.1f} burners={args.burners} rtf_1t={rtf_t[1]:.3f} rtf_2t={rtf_t[2]:.3f} "
          f"threads={best} "
          f"bonds={len(scene.bonds.pairs)} "
          f"ns_per_particle_step={cost * 1e9:.1f} rtf_reference={REFERENCE_RTF:.4f}")


if __name__ == "__main__":
    main()
