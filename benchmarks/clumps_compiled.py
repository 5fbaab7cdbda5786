"""Compiled four-sphere clumps against ClumpSet's NumPy update, on a settled bed of wood pellets.

The bed: wood pellets (Table 5.1: four 4 mm spheres in a row) poured into the 100 mm lifting
cylinder and settled (dem.scenes.lifting_cylinder, cached fill). The same checkpoint is stepped
with ``ClumpSet(compiled=True)`` (one compiled call per step(n): dem/kernels/clumps.py) and with
``ClumpSet(compiled=False)`` (the Python step loop and the NumPy body update), best of --repeat,
wall and process CPU time; the two end states are compared. Ends with one BENCH line.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import replace

import numpy as np

from dem.bodies_clumps import ClumpSet
from dem.calibration_materials import table_5_1
from dem.scenes import lifting_cylinder as lc
from dem.simulation import Simulation


def timed(path, compiled: bool, steps: int, repeat: int) -> tuple[float, float, Simulation]:
    """Best wall and CPU seconds per step over ``repeat`` runs of ``steps`` steps from the checkpoint."""
    best, best_cpu, sim = np.inf, np.inf, None
    for _ in range(repeat + 1):  # the first run loads (or compiles) the kernels
        sim = Simulation.load(path, interactions=[ClumpSet(compiled=compiled)])
        sim.step(2)
        t0, c0 = time.perf_counter(), time.process_time()
        sim.step(steps)
        best = min(best, (time.perf_counter() - t0) / steps)
        best_cpu = min(best_cpu, (time.process_time() - c0) / steps)
    return best, best_cpu, sim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    bulk = table_5_1("wood_pellets").with_density(1300.0)
    scene = lc.LiftingCylinder(bulk, replace(lc.live_config("wood_pellets"), heaps=1))
    sim = scene.fill()
    n, bodies = sim.n, len(sim.interactions[0])
    fast, fast_cpu, a = timed(scene.path, True, args.steps, args.repeat)
    slow, slow_cpu, b = timed(scene.path, False, args.steps, args.repeat)
    dx = float(np.abs(a.state.x - b.state.x).max())
    print(f"bed: {bodies} pellets, {n} spheres, dt {sim.dt} s, {args.steps} steps, best of {args.repeat}")
    print(f"compiled: {fast * 1e6:.1f} us/step ({fast_cpu * 1e6:.1f} CPU us); NumPy update in the Python "
          f"loop: {slow * 1e6:.1f} us/step ({slow_cpu * 1e6:.1f} CPU us); ratio {slow / fast:.1f}x")
    print(f"largest position difference after {args.steps} steps: {dx:.2e} m; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"BENCH compiled_us_step={fast * 1e6:.1f} numpy_us_step={slow * 1e6:.1f} speedup={slow / fast:.2f} "
          f"compiled_cpu_us={fast_cpu * 1e6:.1f} psps_compiled={n / fast:.3e} spheres={n} pellets={bodies} "
          f"max_dx_m={dx:.1e} load={os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
