"""Cost of triangle-mesh walls, side by side with the analytic planes they replace.

The bed of ../shared/benchmarks/lammps_bed.in (5000 spheres, d = 4 mm, rho = 2500 kg/m^3, a
0.1 x 0.1 m box), settled once with planes and cached under results/bench_cache/. Then, on the
same settled bed:

* whole steps with the five analytic planes (compiled loop) and with an open mesh box of 10
  triangles, and of 4000 triangles (each face 20 x 20 squares): particle-steps per second, on
  one thread (serial kernels) and on two;
* the mesh kernel alone (``TriangleMesh.add_forces``), ns per particle and call, for the box
  and for a moving 1280-triangle ellipsoid end-effector pressed into the bed surface;
* the same kernel on a 45,000-sphere bed (the 5k bed tiled 3 x 3): cost linear in particles.

    .venv/bin/python benchmarks/dem_mesh.py [--steps 300] [--repeats 3] [--threads 2]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numba
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dem.geometry import stl_shapes  # noqa: E402
from dem.geometry.mesh import TriangleMesh  # noqa: E402
from dem.insertion import random_in_box  # noqa: E402
from dem.materials import Materials  # noqa: E402
from dem.simulation import Simulation  # noqa: E402

CACHE = ROOT / "results" / "bench_cache"
DT = 1e-5  # s, as the LAMMPS input
R = 0.002  # m
SIDE = 0.1  # m
HEIGHT = 0.12  # m


def materials() -> Materials:
    m = Materials(default_cof=0.5, default_cor=0.5, default_corf=0.0)
    m.add_type("glass", 1e8, 0.3, 2500.0)
    m.add_type("wall", 1e8, 0.3, 2500.0)
    return m


def settled_bed(settle_steps: int) -> dict[str, np.ndarray]:
    """Positions, velocities, spins and radii of the settled 5k bed (computed once, cached)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    path = CACHE / f"mesh_bench_bed_5000_{settle_steps}.npz"
    if path.exists():
        return dict(np.load(path))
    x, r = random_in_box((0.003, 0.003, 0.003), (SIDE - 0.003, SIDE - 0.003, HEIGHT - 0.003),
                         np.full(5000, R), seed=12345)
    sim = Simulation(dt=DT, materials=materials())
    sim.add_box((0, 0, 0), (SIDE, SIDE, HEIGHT), "wall")
    sim.add_particles(x, r, 0)
    t0 = time.perf_counter()
    from tqdm import tqdm

    for _ in tqdm(range(settle_steps // 1000), desc="settling the 5k bed", unit="kstep"):
        sim.step(1000)
    print(f"  settled in {time.perf_counter() - t0:.1f} s, KE {sim.kinetic_energy():.3g} J", flush=True)
    st = sim.state
    bed = {"x": st.x.copy(), "v": st.v.copy(), "omega": st.omega.copy(), "radius": st.radius.copy()}
    np.savez(path, **bed)
    return bed


def make_sim(bed: dict[str, np.ndarray], walls: str, tiles: int = 1
             ) -> tuple[Simulation, TriangleMesh | None]:
    """The bed in a box of planes or of a mesh ('mesh10', 'mesh4000'), tiled tiles x tiles."""
    shifts = [np.array([i * SIDE, j * SIDE, 0.0]) for i in range(tiles) for j in range(tiles)]
    sim = Simulation(dt=DT, materials=materials())
    sim.add_particles(np.concatenate([bed["x"] + s for s in shifts]), np.tile(bed["radius"], tiles**2), 0,
                      v=np.tile(bed["v"], (tiles**2, 1)), omega=np.tile(bed["omega"], (tiles**2, 1)))
    side = SIDE * tiles
    if walls == "planes":
        sim.add_box((0, 0, 0), (side, side, HEIGHT), "wall")
        return sim, None
    div = 1 if walls == "mesh10" else 20
    mesh = TriangleMesh(*stl_shapes.box((0, 0, 0), (side, side, HEIGHT), open_top=True, divisions=div),
                        material_type=1, name="box")
    sim.add_geometry(mesh)
    return sim, mesh


def _clock(parallel: bool | None):
    """One thread: its CPU time (immune to being descheduled on a shared machine); two: wall time."""
    return time.perf_counter if parallel else time.thread_time


def whole_steps(bed, walls: str, steps: int, repeats: int, parallel: bool) -> float:
    """Best particle-steps per second over blocks of 50 steps (the machine is shared: best-of-N)."""
    best = 0.0
    clock = _clock(parallel)
    for _ in range(repeats):
        sim, _ = make_sim(bed, walls)
        sim.parallel = parallel
        sim.step(10)  # compile and warm up outside the timing
        for _ in range(max(steps // 50, 1)):
            t0 = clock()
            sim.step(50)
            best = max(best, sim.n * 50 / max(clock() - t0, 1e-9))
    return best


def kernel_ns(sim: Simulation, mesh: TriangleMesh, calls: int, parallel: bool | None = None) -> float:
    """Fastest single mesh.add_forces of ``calls``, ns per particle (forces accumulate; harmless)."""
    sim.parallel = parallel
    sim.compute_forces()
    mesh.add_forces(sim)
    best = float("inf")
    clock = _clock(parallel)
    for _ in range(calls):
        t0 = clock()
        mesh.add_forces(sim)
        best = min(best, clock() - t0)
    return best / sim.n * 1e9


def effector(sim: Simulation) -> TriangleMesh:
    """A 1280-triangle ellipsoid (40 x 30 x 15 mm semi-axes) sunk 5 mm into the bed, moving in x."""
    top = float(np.percentile(sim.state.x[:, 2], 99)) + R
    v, f = stl_shapes.ellipsoid((0.05, 0.05, top + 0.015 - 0.005), (0.04, 0.03, 0.015), subdivisions=3)
    eff = TriangleMesh(v, f, material_type=1, name="effector")
    eff.set_motion(velocity=(0.05, 0.0, 0.0))
    sim.add_geometry(eff)
    return eff


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--settle", type=int, default=15000)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
    print(f"threads {numba.get_num_threads()}, dt {DT} s, {args.steps} timed steps, best of {args.repeats}")
    print("(one thread: timed by its CPU time; two threads: wall time, and on a loaded shared machine a "
          "parallel region can wait a whole scheduler period for its second thread)")
    bed = settled_bed(args.settle)
    psps = {}
    for par, tag in ((False, "1t"), (True, "2t")):
        for w in ("planes", "mesh10", "mesh4000"):
            psps[w, tag] = whole_steps(bed, w, args.steps, args.repeats, par)
            print(f"5k bed, {tag}, {w:>8}: {psps[w, tag]:.3e} particle-steps/s "
                  f"({psps[w, tag] / psps['planes', tag]:.2f} of the planes' rate)", flush=True)
    calls = 40 * args.repeats
    sim, box = make_sim(bed, "mesh10")
    ns = {"box10_1t": kernel_ns(sim, box, calls, parallel=False),
          "box10_2t": kernel_ns(sim, box, calls, parallel=True)}
    eff = effector(sim)
    ns["effector_1t"] = kernel_ns(sim, eff, calls, parallel=False)
    sim4, box4 = make_sim(bed, "mesh4000")
    ns["box4000_1t"] = kernel_ns(sim4, box4, calls, parallel=False)
    big, big_box = make_sim(bed, "mesh10", tiles=3)
    ns["45k_1t"] = kernel_ns(big, big_box, max(calls // 4, 5), parallel=False)
    ns["45k_2t"] = kernel_ns(big, big_box, max(calls // 4, 5), parallel=True)
    print(f"mesh kernel ns/particle, 5k bed: box of 10 triangles {ns['box10_1t']:.1f} (1 thread), "
          f"{ns['box10_2t']:.1f} (2 threads; {box.n_contacts} contacts); box of 4000 triangles "
          f"{ns['box4000_1t']:.1f}; effector of 1280 triangles {ns['effector_1t']:.1f} "
          f"({eff.n_contacts} contacts)")
    print(f"mesh kernel ns/particle, 45k bed: {ns['45k_1t']:.1f} (1 thread, "
          f"{ns['45k_1t'] / ns['box10_1t']:.2f} of the 5k cost), {ns['45k_2t']:.1f} (2 threads)")
    print(f"BENCH psps_5k_planes_1t={psps['planes', '1t']:.4g} psps_5k_mesh10_1t={psps['mesh10', '1t']:.4g} "
          f"psps_5k_mesh4000_1t={psps['mesh4000', '1t']:.4g} "
          f"ratio_mesh_planes_1t={psps['mesh10', '1t'] / psps['planes', '1t']:.3g} "
          f"psps_5k_planes_2t={psps['planes', '2t']:.4g} psps_5k_mesh10_2t={psps['mesh10', '2t']:.4g} "
          f"ratio_mesh_planes_2t={psps['mesh10', '2t'] / psps['planes', '2t']:.3g} "
          + " ".join(f"kernel_ns_{k}={v:.3g}" for k, v in ns.items()))


if __name__ == "__main__":
    main()
