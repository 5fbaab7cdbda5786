"""DEM throughput on the bed of ../shared/benchmarks/lammps_bed.in, side by side with LAMMPS.

5000 spheres (d = 4 mm, rho = 2500 kg/m^3) settled in a 0.1 x 0.1 m box, then timed steps:
Hertz-Mindlin with history; again with EPSD2 rolling and SJKR cohesion on; a 50,000-sphere bed
(same depth, a wider box); bytes per particle of our buffers; and, when the `lammps` module is
importable, the same input run by LAMMPS (gran/hertz/history, one MPI rank) in this process.
Settled beds are cached under results/bench_cache/ (checkpoints, computed once).

    .venv/bin/python benchmarks/dem_throughput.py [--steps 2000] [--repeats 3] [--no-50k]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import dem  # noqa: E402
from dem.insertion import random_in_box  # noqa: E402
from dem.materials import Materials  # noqa: E402

LAMMPS_IN = ROOT.parent / "shared" / "benchmarks" / "lammps_bed.in"
CACHE = ROOT / "results" / "bench_cache"
DT = 1e-5  # s, as the LAMMPS input
R = 0.002  # m


def materials(full: bool) -> Materials:
    # E = 1e8 Pa, nu = 0.3 (the input's granular variant), e = 0.5, mu = 0.5; full: EPSD2 + SJKR
    m = Materials(default_cof=0.5, default_cor=0.5, default_corf=0.1 if full else 0.0,
                  default_cohesion_j_m3=1e4 if full else 0.0)
    m.add_type("glass", 1e8, 0.3, 2500.0)
    m.add_type("wall", 1e8, 0.3, 2500.0)
    return m


def build_bed(n: int, side_m: float, settle_steps: int) -> Path:
    """A settled bed of n spheres in a side x side box; cached as a checkpoint."""
    CACHE.mkdir(parents=True, exist_ok=True)
    path = CACHE / f"bed_{n}_{settle_steps}.npz"
    if path.exists():
        return path
    height = 0.12 * max(1.0, n / 5000 * (0.1 / side_m) ** 2)
    x, r = random_in_box((0.003, 0.003, 0.003), (side_m - 0.003, side_m - 0.003, height - 0.003),
                         np.full(n, R), seed=12345)
    if len(r) < n:
        raise SystemExit(f"could place only {len(r)} of {n} spheres")
    sim = dem.Simulation(dt=DT, materials=materials(False), gravity=(0, 0, -9.81))
    sim.add_box((0, 0, 0), (side_m, side_m, height), "wall")
    sim.add_particles(x, r, 0)
    t0 = time.perf_counter()
    for _ in range(settle_steps // 1000):
        sim.step(1000)
    print(f"  settled {n} spheres in {settle_steps} steps, {time.perf_counter() - t0:.1f} s, "
          f"KE {sim.kinetic_energy():.3g} J", flush=True)
    sim.save(path)
    return path


def timed(path: Path, full: bool, steps: int, repeats: int, parallel: bool | None) -> dict:
    """Best-of-repeats particle-steps per second (wall clock and process CPU time) on the bed."""
    best, best_cpu, chose = 0.0, 0.0, set()
    for _ in range(repeats):
        sim = dem.Simulation.load(path)
        sim.parallel = parallel
        if full:
            sim._materials = materials(True)
        sim.step(70)  # compile, warm up and (parallel=None) time serial against parallel
        t0, c0 = time.perf_counter(), time.process_time()
        sim.step(steps)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        best = max(best, sim.n * steps / wall)
        best_cpu = max(best_cpu, sim.n * steps / cpu)
        chose.add("parallel" if sim._kern.parallel else "serial")
    return {"psps": best, "psps_cpu": best_cpu, "bpp": sim.memory_bytes() // sim.n,
            "kernels": "/".join(sorted(chose))}


def lammps_psps(steps: int, settle: int) -> tuple[float, str]:
    try:
        import ctypes

        lib = Path(sys.prefix) / "lib" / "libmpi.so.12"  # the mpich wheel's library, not on the loader path
        if lib.exists():
            ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
        from lammps import lammps
    except (ImportError, OSError):
        return 0.0, "absent"
    lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-var", "NSTEPS", "0", "-var", "NSETTLE",
                          str(settle)])
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        os.chdir(tmp)
        try:
            lmp.file(str(LAMMPS_IN))
            wall = math.inf
            for _ in range(2):  # best of two, like ours
                t0 = time.perf_counter()
                lmp.command(f"run {steps}")
                wall = min(wall, time.perf_counter() - t0)
        finally:
            os.chdir(cwd)
    n = lmp.get_natoms()
    version = str(lmp.version())
    lmp.close()
    return n * steps / wall, version


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--settle", type=int, default=15000)
    ap.add_argument("--settle-50k", type=int, default=8000)
    ap.add_argument("--no-50k", action="store_true")
    ap.add_argument("--kernels", choices=["auto", "serial", "parallel"], default="auto",
                    help="auto: the simulation times both and keeps the faster (the default)")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
    load = os.getloadavg()[0]
    print(f"threads {numba.get_num_threads()}, load average {load:.1f} on {os.cpu_count()} cores, "
          f"dt {DT} s, {args.steps} timed steps, best of {args.repeats}")
    bed5 = build_bed(5000, 0.1, args.settle)
    par = None if args.kernels == "auto" else args.kernels == "parallel"
    r5 = timed(bed5, False, args.steps, args.repeats, par)
    print(f"5k  Hertz-Mindlin + history   {r5['psps']:.3e} particle-steps/s wall ({r5['kernels']}), "
          f"{r5['psps_cpu']:.3e} per CPU second", flush=True)
    r5f = timed(bed5, True, args.steps, args.repeats, par)
    print(f"5k  + EPSD2 rolling + SJKR    {r5f['psps']:.3e} particle-steps/s wall ({r5f['kernels']}), "
          f"{r5f['psps_cpu']:.3e} per CPU second", flush=True)
    psps5, psps5f, bpp = r5["psps"], r5f["psps"], r5["bpp"]
    psps50 = 0.0
    if not args.no_50k:
        bed50 = build_bed(50000, 0.1 * math.sqrt(10), args.settle_50k)
        r50 = timed(bed50, False, args.steps // 2, max(1, args.repeats - 1), par)
        psps50, bpp = r50["psps"], r50["bpp"]
        print(f"50k Hertz-Mindlin + history   {psps50:.3e} particle-steps/s wall ({r50['kernels']}), "
              f"{r50['psps_cpu']:.3e} per CPU second; per particle {psps50 / psps5:.2f} of the 5k rate",
              flush=True)
    print(f"memory: {bpp} bytes per particle (state, neighbour rows, history, force buffers)")
    lam, version = lammps_psps(args.steps, args.settle)
    if lam:
        print(f"LAMMPS {version} gran/hertz/history, 1 rank: {lam:.3e} particle-steps/s; "
              f"ours/LAMMPS = {psps5 / lam:.2f}")
    else:
        print("LAMMPS: the `lammps` module is not installed (pip install 'lammps[mpi]' mpi4py)")
    print(f"BENCH psps_5k={psps5:.4g} psps_5k_full={psps5f:.4g} psps_50k={psps50:.4g} lammps_psps={lam:.4g} "
          f"ratio_lammps={psps5 / lam if lam else 0:.3g} bytes_per_particle={bpp}")


if __name__ == "__main__":
    main()
