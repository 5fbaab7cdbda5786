"""Cost of one state of the pre-training table (both angles): the proxy of dem.scenes.proxy against
the previous proxy (dem.scenes.lifting_cylinder and rotating_drum with 6 mm spheres, dt 8e-5 s).

Both are timed on the same states (the first --states of the sweep's order), in this process,
by the process CPU time (the wall time on this shared machine depends on the others' load; it is
printed too). Prints the projected CPU hours for the whole grid of 10,648 states and ends with
one BENCH line.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from agents.calibration import GRID
from agents.pretraining import sweep_order


def _old_proxy(cache: Path):
    from dem.calibration_materials import PROXY
    from dem.scenes.lifting_cylinder import LiftingCylinder, LiftingCylinderConfig
    from dem.scenes.rotating_drum import RotatingDrum, RotatingDrumConfig

    sc = LiftingCylinderConfig(diameter_m=0.08, fill_height_m=0.06, lift_speed_m_s=0.06, dt_s=8e-5,
                               fill_settle_s=0.6, settle_s=0.3)
    static = LiftingCylinder(PROXY, sc, cache)
    drum = RotatingDrum(PROXY, RotatingDrumConfig(length_m=0.048, dt_s=8e-5, spin_up_s=1.0, snapshots=3),
                        cache)
    static.fill()
    drum.fill()
    return static, drum, static.n_particles, drum.n_particles, 8e-5


def _new_proxy(cache: Path):
    from dem.scenes.proxy import proxy_scenes

    static, drum = proxy_scenes(cache)
    return static, drum, static.start().n, drum.start().n, static.material.dt_s


def _time(scenes, states: list[int]) -> tuple[list[float], list[float]]:
    static, drum = scenes[:2]
    static.evaluate(GRID.params(GRID.unflat(states[0])))  # compile outside the timing
    cpu, wall = [], []
    for k in states:
        p = GRID.params(GRID.unflat(k))
        c0, w0 = time.process_time(), time.perf_counter()
        static.evaluate(p)
        drum.evaluate(p)
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - w0)
    return cpu, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--states", type=int, default=8)
    args = ap.parse_args()
    states = [int(k) for k in sweep_order()[:args.states]]
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        new = _new_proxy(Path(tmp))
        old = _old_proxy(Path(tmp))
        c_new, w_new = _time(new, states)
        c_old, w_old = _time(old, states)
    m_new, m_old = float(np.median(c_new)), float(np.median(c_old))
    print(f"load average at start: {load:.2f} (2 cores)")
    print(f"{'proxy':<10} {'particles':>16} {'dt (s)':>9} {'CPU s/state':>12} {'wall s/state':>13} "
          f"{'grid CPU h':>11}")
    for name, sc, c, w in (("new", new, c_new, w_new), ("previous", old, c_old, w_old)):
        print(f"{name:<10} {sc[2]:>7d} + {sc[3]:<6d} {sc[4]:>9.2e} {np.median(c):>12.3f} "
              f"{np.median(w):>13.3f} {np.median(c) * GRID.size / 3600:>11.2f}")
    print(f"speed-up (CPU, median over {len(states)} states): {m_old / m_new:.1f}x")
    print(f"BENCH proxy_cpu_s_per_state={m_new:.3f} previous_cpu_s_per_state={m_old:.3f} "
          f"speedup={m_old / m_new:.2f} grid_cpu_h={m_new * GRID.size / 3600:.2f} "
          f"particles_static={new[2]} particles_dynamic={new[3]} "
          f"dt={new[4]:.3g} load={load:.2f}")


if __name__ == "__main__":
    main()
