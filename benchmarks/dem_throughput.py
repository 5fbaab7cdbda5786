"""DEM throughput on the bed of ../shared/benchmarks/lammps_bed.in, side by side with LAMMPS.

5000 spheres (d = 4 mm, rho = 2500 kg/m^3) settled in a 0.1 x 0.1 m box, then timed steps:
Hertz-Mindlin with history; again with EPSD2 rolling and SJKR cohesion on; a 50,000-sphere bed
(same depth, a wider box); bytes per particle of our buffers; and, when the `lammps` module is
importable, the same input run by LAMMPS (gran/hertz/history, one MPI rank) in this process.
The 5000 bed also runs on one thread (serial kernels; its CPU-time rate against LAMMPS's is
the per-core comparison that a loaded machine distorts least) and on two threads with the
parallel kernels forced (the other runs let the simulation time both and keep the faster).
The load average of each round is printed (2 cores shared by a team: wall rates of the
2-thread runs drop first). The beds are renumbered in cell order (Simulation.sort_particles, as LAMMPS
sorts its atoms by default); the 50,000 bed also runs unsorted, to show what order costs.
Settled beds are cached under results/bench_cache/ (checkpoints, computed once).
The 2-thread 5k run is traced (TSC stamps of each thread's phases: Simulation.team_trace) and
printed as the barriers' gaps (load imbalance) and wake-up latencies; it also runs with the
team's threads not pinned. When the lammps wheel's executables are there, LAMMPS also runs as
subprocesses: one rank (in this process LAMMPS ran 10-40 % slower after our runs, so the better
of the two is the one-core peer), 2 MPI ranks and 2 OpenMP threads (-sf omp): the best two-core
figure is the peer of our 2-thread figure (lammps_2core_psps, ratio_lammps_2core). At the end the
timing probe's pinned/unpinned choice is checked against longer alternating runs of both modes
(--probe-trials, default 3: probe_right of probe_trials).

    .venv/bin/python benchmarks/dem_throughput.py [--steps 2000] [--repeats 3] [--no-50k]
        [--burners K] [--no-lammps-2core] [--probe-trials K]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numba
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import dem  # noqa: E402
from dem.errors import DemWarning  # noqa: E402
from dem.insertion import random_in_box  # noqa: E402
from dem.kernels import driver  # noqa: E402
from dem.kernels import sync as team_sync  # noqa: E402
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


def build_bed(n: int, side_m: float, settle_steps: int, sort: bool = True) -> Path:
    """A settled bed of n spheres in a side x side box; cached as a checkpoint. ``sort``: the same
    bed with its particles renumbered in cell order (as LAMMPS sorts its atoms by default)."""
    CACHE.mkdir(parents=True, exist_ok=True)
    path = CACHE / f"bed_{n}_{settle_steps}{'_sorted' if sort else ''}.npz"
    if path.exists():
        return path
    if sort:
        sim = dem.Simulation.load(build_bed(n, side_m, settle_steps, sort=False))
        sim.sort_particles()
        sim.save(path)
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


def timed(path: Path, full: bool, steps: int, parallel: bool | None, threads: int, team: bool = True,
          pin: bool | None = None, trace: bool = False) -> dict:
    """One timed run on the cached bed: particle-steps per second (wall clock, process CPU time).
    ``team``: the parallel loop as one region per call (driver.advance_team) or two per step;
    ``pin``: the team's threads bound to a CPU each (None: as the simulation's probe chooses);
    ``trace``: TSC stamps of the team's steps."""
    with warnings.catch_warnings():  # a bed saved with 2 chunks, run with 1: fine for timing
        warnings.simplefilter("ignore", DemWarning)
        sim = dem.Simulation.load(path, threads=abs(threads))
    # 1 thread: the serial kernels; -2: the parallel ones on 2 threads whatever the load
    sim.parallel = False if threads == 1 else (True if threads < 0 else parallel)
    sim.thread_team = team
    sim.team_pin = pin
    if full:
        sim._materials = materials(True)
    sim.step(200)  # compile, warm up and time serial against parallel, pinned against not (the probe's
    # turns: 3 x (1 + 9-15) steps per mode in the first half of this call)
    builds = int(sim.ctl[driver.C_NBUILD])
    if trace:
        sim.team_trace = np.zeros((sim.nchunks, steps, driver.TRACE_WIDTH), dtype=np.int64)
    t0, c0 = time.perf_counter(), time.process_time()
    sim.step(steps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    builds = int(sim.ctl[driver.C_NBUILD]) - builds
    team_on = sim._kern.parallel and team
    alone = team_on and sim._team_sync[team_sync.GATE] == -1  # the partner never started: chunk 0 ran all
    pinned = sim._auto_pin if sim.team_pin is None else sim.team_pin
    label = ("thread team" + ("" if pinned else ", not pinned") + (" (partner never started: ran alone)"
                                                                 if alone else "")) if team_on else \
        "parallel, 2 regions/step"
    return {"psps": sim.n * steps / wall, "psps_cpu": sim.n * steps / cpu, "bpp": sim.memory_bytes() // sim.n,
            "kernels": label if sim._kern.parallel else "serial",
            "wait": max(sim.team_wait_fraction()) if team_on else 0.0, "alone": alone,
            "steps_per_build": steps / max(builds, 1),
            "trace": sim.team_trace.copy() if trace and team_on and not alone else None}


@numba.njit
def _tsc() -> int:
    return team_sync.cycles()


def tsc_hz() -> float:
    """The time-stamp counter's rate (Hz), against perf_counter over 0.2 s."""
    a, t0 = _tsc(), time.perf_counter()
    time.sleep(0.2)
    return (_tsc() - a) / (time.perf_counter() - t0)


def team_breakdown(tr: np.ndarray, hz: float) -> dict:
    """Where a 2-thread team's step goes (driver.T_* stamps, us): the median step; per barrier the
    gap between the two arrivals (load imbalance) and the early thread's delay after the late
    one arrived (wake-up latency: ~0.2 us spinning, 10-50 us from a futex sleep); futex sleeps
    per step; the time of the rebuild steps beyond a median step, per step."""
    us = 1e6 / hz
    a1, l1, pa, a2, l2 = (tr[:2, :, k] for k in (driver.T_ARRIVE1, driver.T_LEAVE1, driver.T_PAIR,
                                                   driver.T_ARRIVE2, driver.T_LEAVE2))
    steps = tr.shape[1]
    period = np.diff(a1[0]) * us
    rebuild = (pa - l1).max(axis=0) * us > 100.0
    sleeps = float(tr[:2, :, driver.T_SLEEPS].sum(axis=0).mean())
    out = {"step_us": float(np.median(period)), "sleeps": sleeps}
    for name, a, lv in (("b1", a1, l1), ("b2", a2, l2)):
        late, early = a.max(axis=0), a.argmin(axis=0)
        m = ~rebuild
        out[f"{name}_gap_us"] = float(np.median((late - a.min(axis=0))[m]) * us)
        lat = (lv[early, np.arange(steps)] - late)[m] * us
        out[f"{name}_wake_us"] = float(np.median(lat))
        out[f"{name}_wake_p90_us"] = float(np.percentile(lat, 90))
    extra = period[rebuild[:-1]] - out["step_us"]
    out["rebuild_us_per_step"] = float(extra.sum() / max(len(period), 1))
    return out


def start_burners(k: int, nice: int = 0) -> list[subprocess.Popen]:
    """k busy-looping processes at niceness ``nice`` (0: normal priority): the loaded machine of a
    shared team, on purpose (19: the team's niced background runs)."""
    return [subprocess.Popen([sys.executable, "-c", f"import os; os.nice({nice})\nwhile True: pass"])
            for _ in range(k)]


def probe_trials(path: Path, trials: int, steps: int = 300) -> dict:
    """How often the timing probe (Simulation.team_pin=None, 2 threads) picks the faster team mode:
    per trial a fresh simulation probes (step(200): 3 turns of 1 + 15 steps per mode), then the team
    runs pinned and not pinned in alternation (3 x ``steps`` each, medians); the probe is right
    when its choice is the faster of the two, or within 5 % (the probe's own margin)."""
    right, picks = 0, []
    for _ in range(trials):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DemWarning)
            sim = dem.Simulation.load(path, threads=2)
        sim.parallel, sim.team_pin = True, None
        sim.step(200)
        choice = sim._auto_pin
        rate: dict[bool, list[float]] = {True: [], False: []}
        for r in range(6):
            pin = r % 2 == 0
            sim.team_pin = pin
            t0 = time.perf_counter()
            sim.step(steps)
            rate[pin].append((time.perf_counter() - t0) / steps)
        med = {p: float(np.median(v)) for p, v in rate.items()}
        ok = med[choice] <= 1.05 * min(med.values())
        right += ok
        us = f"{1e6 * med[True]:.0f} / {1e6 * med[False]:.0f} us"
        picks.append(f"{'pinned' if choice else 'unpinned'} ({us}{'' if ok else ', wrong'})")
    print(f"probe trials (5k, 2 threads; pick (pinned / unpinned step, medians)): {'; '.join(picks)}")
    return {"probe_right": right, "probe_trials": trials}


def lammps_setup(settle: int):
    """The LAMMPS input with its bed settled, or None when the wheel is absent."""
    try:
        import ctypes

        lib = Path(sys.prefix) / "lib" / "libmpi.so.12"  # the mpich wheel's library, not on the loader path
        if lib.exists():
            ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
        from lammps import lammps
    except (ImportError, OSError):
        return None
    lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-var", "NSTEPS", "0", "-var", "NSETTLE",
                          str(settle)])
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        os.chdir(tmp)
        try:
            t0 = time.perf_counter()
            lmp.file(str(LAMMPS_IN))
            print(f"  LAMMPS settled its bed in {time.perf_counter() - t0:.1f} s", flush=True)
        finally:
            os.chdir(cwd)
    return lmp


LAMMPS_2CORE = {"lammps_mpi2": ["mpiexec", "-n", "2", "lmp"],
                "lammps_omp2": ["lmp", "-sf", "omp", "-pk", "omp", "2"]}
LAMMPS_CLI = {**LAMMPS_2CORE, "lammps_cli": ["lmp"]}  # + one rank in its own process


def lammps_cli(key: str, steps: int, settle: int) -> dict | None:
    """LAMMPS on two cores (the executables of the lammps wheel, when present) in a temp dir: 2 MPI
    ranks, or 2 OpenMP threads; particle-steps/s from the last "Loop time of T on N procs for S
    steps with A atoms". libgomp's default spin (our GOMP_SPINCOUNT is not passed on)."""
    exe = {name: Path(sys.prefix) / "bin" / name for name in ("mpiexec", "lmp")}
    if not all(p.exists() for p in exe.values()):
        return None
    cmd = [str(exe.get(a, a)) for a in LAMMPS_CLI[key]]
    env = {k: v for k, v in os.environ.items() if k != "GOMP_SPINCOUNT"}
    with tempfile.TemporaryDirectory() as tmp:
        args = [*cmd, "-in", str(LAMMPS_IN), "-log", "log.txt", "-screen", "none",
                "-var", "NSTEPS", str(steps), "-var", "NSETTLE", str(settle)]
        try:
            subprocess.run(args, cwd=tmp, env=env, check=True, timeout=240, capture_output=True)
            log = (Path(tmp) / "log.txt").read_text().splitlines()
            lines = [ln for ln in log if ln.startswith("Loop time of")]
        except (OSError, subprocess.SubprocessError) as exc:
            print(f"  {key}: LAMMPS failed ({exc}); its figure is 0", flush=True)
            return None
    w = lines[-1].split()  # Loop time of T on N procs for S steps with A atoms
    psps = int(w[11]) * int(w[8]) / float(w[3])
    return {"psps": psps, "psps_cpu": psps if key == "lammps_cli" else 0.0}  # one rank: CPU ~ wall


def lammps_run(lmp, steps: int) -> dict:
    t0, c0 = time.perf_counter(), time.process_time()
    lmp.command(f"run {steps}")
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"psps": lmp.get_natoms() * steps / wall, "psps_cpu": lmp.get_natoms() * steps / cpu}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--settle", type=int, default=15000)
    ap.add_argument("--settle-50k", type=int, default=15000)
    ap.add_argument("--no-50k", action="store_true")
    ap.add_argument("--no-lammps-2core", action="store_true",
                    help="skip LAMMPS as subprocesses (lmp, mpiexec of the wheel): 1 rank, 2 MPI ranks, "
                         "2 OpenMP threads")
    ap.add_argument("--kernels", choices=["auto", "serial", "parallel"], default="auto",
                    help="auto: the simulation times both and keeps the faster (the default)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--burners", type=int, default=0,
                    help="busy-loop processes during the rounds (a loaded machine)")
    ap.add_argument("--burner-nice", type=int, default=0, help="the burners' niceness (0: normal priority)")
    ap.add_argument("--probe-trials", type=int, default=3,
                    help="also check the timing probe's pinned/unpinned choice this many times (~6 s each)")
    args = ap.parse_args()
    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
    load = os.getloadavg()[0]
    print(f"threads {numba.get_num_threads()}, load average {load:.1f} on {os.cpu_count()} cores, "
          f"dt {DT} s, {args.steps} timed steps, best of {args.repeats}")
    print(f"threading: numba layer {numba.config.THREADING_LAYER!r}, GOMP_SPINCOUNT="
          f"{os.environ.get('GOMP_SPINCOUNT')}, thread team: pinned, barrier spins "
          f"{team_sync.SPIN_CYCLES} TSC cycles, then a futex sleep; {args.burners} burner processes "
          f"at nice {args.burner_nice}")
    bed5 = build_bed(5000, 0.1, args.settle)
    bed50 = None if args.no_50k else build_bed(50000, 0.1 * math.sqrt(10), args.settle_50k)
    bed50u = None if args.no_50k else build_bed(50000, 0.1 * math.sqrt(10), args.settle_50k, sort=False)
    lmp = lammps_setup(args.settle)
    par = None if args.kernels == "auto" else args.kernels == "parallel"
    # rounds interleave ours and LAMMPS, so a neighbour's load hits both alike; best of the rounds
    best: dict[str, dict] = {}
    loads = []
    burners = start_burners(args.burners, args.burner_nice)
    try:
        for rnd in range(args.repeats):
            loads.append(os.getloadavg()[0])
            nt = args.threads
            runs = {"5k": (bed5, False, args.steps, nt, True), "5k_full": (bed5, True, args.steps, nt, True),
                    "5k_1t": (bed5, False, args.steps, 1, True), "5k_2t": (bed5, False, args.steps, -2, True),
                    "5k_2t_regions": (bed5, False, args.steps, -2, False),
                    "5k_2t_pinned": (bed5, False, args.steps, -2, "pinned"),
                    "5k_2t_unpinned": (bed5, False, args.steps, -2, "unpinned")}
            if bed50 is not None:
                runs["50k"] = (bed50, False, args.steps // 2, nt, True)
                runs["50k_unsorted"] = (bed50u, False, args.steps // 4, nt, True)
            for key, (bed, full, steps, threads, team) in runs.items():
                pin = {"pinned": True, "unpinned": False}.get(team)
                r = timed(bed, full, steps, par, threads, bool(team), pin=pin, trace=key == "5k_2t_pinned")
                if key not in best or r["psps"] > best[key]["psps"]:
                    best[key] = r
            if lmp is not None:
                r = lammps_run(lmp, args.steps)
                if "lammps" not in best or r["psps"] > best["lammps"]["psps"]:
                    best["lammps"] = r
            for key in LAMMPS_CLI if not args.no_lammps_2core else ():
                r = lammps_cli(key, args.steps, args.settle)
                if r is not None and (key not in best or r["psps"] > best[key]["psps"]):
                    best[key] = r
            print(f"  round {rnd + 1}: " + ", ".join(f"{k} {v['psps']:.3g}" for k, v in best.items()),
                  flush=True)
    finally:
        for b in burners:
            b.kill()
    labels = {"5k": "5k  Hertz-Mindlin + history ", "5k_full": "5k  + EPSD2 rolling + SJKR  ",
              "5k_1t": "5k  Hertz-Mindlin, 1 thread ", "5k_2t": "5k  Hertz-Mindlin, 2 threads",
              "5k_2t_regions": "5k  2 threads, 2 regions/step",
              "5k_2t_pinned": "5k  2 threads, team pinned  ",
              "5k_2t_unpinned": "5k  2 threads, team not pinned",
              "50k": "50k Hertz-Mindlin + history ",
              "50k_unsorted": "50k, particles not sorted   "}
    for key, label in labels.items():
        if key in best:
            r = best[key]
            wait = f", waits {100 * r['wait']:.0f}% at barriers" if r["wait"] else ""
            print(f"{label} {r['psps']:.3e} particle-steps/s wall ({r['kernels']}{wait}), "
                  f"{r['psps_cpu']:.3e} per CPU second, a list rebuild every {r['steps_per_build']:.0f} "
                  "steps")
    two, regions = best["5k_2t"]["psps"], best["5k_2t_regions"]["psps"]
    pinned, unpinned = best["5k_2t_pinned"]["psps"], best["5k_2t_unpinned"]["psps"]
    print(f"2 threads / 1 thread (5k, wall): thread team {two / best['5k_1t']['psps']:.2f} (pinned "
          f"{pinned / best['5k_1t']['psps']:.2f}, not pinned {unpinned / best['5k_1t']['psps']:.2f}), "
          f"two regions per step {regions / best['5k_1t']['psps']:.2f}")
    tr = best["5k_2t_pinned"]["trace"]
    tb = team_breakdown(tr, tsc_hz()) if tr is not None else None
    if tb:
        print(f"team trace (5k, 2 threads pinned, best round): median step {tb['step_us']:.0f} us; "
              f"barrier after the drift: arrivals {tb['b1_gap_us']:.1f} us apart, the early thread leaves "
              f"{tb['b1_wake_us']:.2f} us (p90 {tb['b1_wake_p90_us']:.1f}) after the late one arrives; after "
              f"the forces: {tb['b2_gap_us']:.1f} us apart, {tb['b2_wake_us']:.2f} us (p90 "
              f"{tb['b2_wake_p90_us']:.1f}); {tb['sleeps']:.2f} futex sleeps per step; rebuilds "
              f"{tb['rebuild_us_per_step']:.1f} us per step")
    psps5, psps5f = best["5k"]["psps"], best["5k_full"]["psps"]
    psps50 = best["50k"]["psps"] if "50k" in best else 0.0
    bpp = best["50k" if "50k" in best else "5k"]["bpp"]
    if psps50:
        print(f"50k per-particle rate / 5k: {psps50 / psps5:.2f}")
    print(f"memory: {bpp} bytes per particle (state, neighbour rows, history, force buffers)")
    lam = best.get("lammps", {"psps": 0.0})["psps"]
    lam_cli = best.get("lammps_cli", {"psps": 0.0})["psps"]
    if lam_cli:  # in this process LAMMPS ran 10-40 % slower after our runs (pinned or not)
        print(f"LAMMPS one rank in its own process: {lam_cli:.3e} particle-steps/s wall (in this "
              f"process: {lam:.3e}); the better of the two is the peer below")
        lam = max(lam, lam_cli)
    if lam:
        lam_cpu = max(best.get(k, {"psps_cpu": 0.0})["psps_cpu"] for k in ("lammps", "lammps_cli"))
        print(f"LAMMPS gran/hertz/history, 1 MPI rank: {lam:.3e} particle-steps/s wall, "
              f"{lam_cpu:.3e} per CPU second; ours/LAMMPS = {psps5 / lam:.2f} wall, "
              f"{best['5k']['psps_cpu'] / lam_cpu:.2f} per CPU second")
        if lmp is not None:
            lmp.close()
    else:
        print("LAMMPS: the `lammps` module is not installed (pip install 'lammps[mpi]' mpi4py)")
    lam2 = max(best.get(k, {"psps": 0.0})["psps"] for k in LAMMPS_2CORE)
    if lam2:
        how = ", ".join(f"{k.split('_')[1]} {best[k]['psps']:.3e}" for k in LAMMPS_2CORE if k in best)
        print(f"LAMMPS on two cores ({how}): best {lam2:.3e} particle-steps/s wall; ours (5k, 2 threads) / "
              f"LAMMPS's best two-core = {psps5 / lam2:.2f}")
    one = best["5k_1t"]
    pt = probe_trials(bed5, args.probe_trials) if args.probe_trials else {"probe_right": 0, "probe_trials": 0}
    lam_cpu = max(best.get(k, {"psps_cpu": 0.0})["psps_cpu"] for k in ("lammps", "lammps_cli"))
    print(f"load average during the rounds: {', '.join(f'{x:.1f}' for x in loads)} (2 cores)")
    print(f"BENCH psps_5k={psps5:.4g} psps_5k_full={psps5f:.4g} psps_50k={psps50:.4g} lammps_psps={lam:.4g} "
          f"ratio_lammps={psps5 / lam if lam else 0:.3g} bytes_per_particle={bpp} "
          f"psps_5k_1t={one['psps']:.4g} psps_5k_1t_cpu={one['psps_cpu']:.4g} lammps_psps_cpu={lam_cpu:.4g} "
          f"psps_5k_2t={best['5k_2t']['psps']:.4g} "
          f"ratio_lammps_1t_cpu={one['psps_cpu'] / lam_cpu if lam_cpu else 0:.3g} "
          f"psps_50k_unsorted={best.get('50k_unsorted', {'psps': 0.0})['psps']:.4g} "
          f"psps_5k_2t_regions={regions:.4g} scaling_2t={two / one['psps']:.3g} "
          f"team_wait={best['5k_2t']['wait']:.3g} team_alone={int(best['5k_2t']['alone'])} "
          f"lammps_cli_psps={lam_cli:.4g} lammps_2core_psps={lam2:.4g} "
          f"ratio_lammps_2core={psps5 / lam2 if lam2 else 0:.3g} "
          f"psps_5k_2t_pinned={pinned:.4g} psps_5k_2t_unpinned={unpinned:.4g} "
          f"team_step_us={tb['step_us'] if tb else 0:.4g} "
          f"team_gap_us={tb['b1_gap_us'] + tb['b2_gap_us'] if tb else 0:.3g} "
          f"team_wake_us={tb['b1_wake_us'] + tb['b2_wake_us'] if tb else 0:.3g} "
          f"team_sleeps={tb['sleeps'] if tb else 0:.3g} "
          f"probe_right={pt['probe_right']} probe_trials={pt['probe_trials']} "
          f"burners={args.burners} burner_nice={args.burner_nice} load={max(loads):.1f}")


if __name__ == "__main__":
    main()
