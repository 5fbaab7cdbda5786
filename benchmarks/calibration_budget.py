"""Noise budget of the live evaluation: which part of the scatter between fills comes from what.

``record``: settles single heaps (fills of seeds 0..N-1) and turns drums (fills 0..M-1) at one
parameter set and saves what the readings are computed from: each settled heap's positions, and
the drum bed every ``--every`` s after a short spin-up for ``--span`` s. Timed per scene.
``analyse``: reads them back and computes, offline, every variant of the reading on the same
heaps and beds: the silhouette (Fig. 5.12) from 4-32 azimuths, the mean of k heaps, the surface
fit; the drum's end-face line (Fig. 5.13) averaged over more snapshots or a longer run. sd is the
sample standard deviation between fills (independent groups of heaps). Ends with one BENCH line.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from dem.calibration_materials import table_5_1
from dem.errors import DemError
from dem.measure import dynamic_angle, static_angle, static_angle_outline, static_angle_surface
from dem.scenes import lifting_cylinder as lc
from dem.scenes import rotating_drum as rd

PARAMS = {"cof": 0.1, "cor": 0.5, "corf": 0.3, "cohesion_j_m3": 0.0}
"""A state near plastic granulate's target (section S5: 26.99 / 30.46 deg on fresh fills)."""


def record(args: argparse.Namespace) -> None:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = json.loads(args.params)
    sc = replace(lc.live_config(args.material), heaps=1, **json.loads(args.static))
    dc = replace(rd.live_config(args.material), **json.loads(args.dynamic))
    bulk, _ = lc.adjust_density(table_5_1(args.material), replace(lc.live_config(args.material), heaps=1))
    tag = args.tag
    for seed in range(args.first, args.first + args.heaps):
        scene = lc.LiftingCylinder(bulk, replace(sc, seed=seed))
        scene.fill()
        t0, c0 = time.perf_counter(), time.process_time()
        sim = scene.run(params)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        np.savez(out / f"heap_{tag}_{seed}.npz", x=sim.state.x, r=sim.state.radius, wall_s=wall, cpu_s=cpu,
                 cfg=json.dumps(asdict(scene.cfg)), n=sim.state.n)
        print(f"heap {tag} seed {seed}: {sim.state.n} particles, {cpu:.1f} CPU s, {wall:.1f} s", flush=True)
    for seed in range(args.first, args.first + args.drums):
        drum = rd.RotatingDrum(bulk, replace(dc, seed=seed))
        drum.fill()
        t0, c0 = time.perf_counter(), time.process_time()
        snaps = list(drum.snapshots(params, args.spin_up, args.every, int(round(args.span / args.every))))
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        np.savez(out / f"drum_{tag}_{seed}.npz", x=np.array(snaps, dtype=np.float32), r=drum.last_radius,
                 wall_s=wall, cpu_s=cpu, spin_up=args.spin_up, every=args.every,
                 cfg=json.dumps(asdict(drum.cfg)))
        print(f"drum {tag} seed {seed}: {len(snaps)} snapshots, {cpu:.1f} CPU s, {wall:.1f} s", flush=True)


def _sd(v) -> float:
    return float(np.std(v, ddof=1)) if len(v) > 1 else math.nan


def _groups(v: np.ndarray, k: int) -> np.ndarray:
    """Means of consecutive non-overlapping groups of k (fills 0..k-1, k..2k-1, ...)."""
    n = len(v) // k
    return v[: n * k].reshape(n, k).mean(axis=1)


def analyse_heaps(files: list[Path]) -> dict:
    rows = {}
    heaps = [(np.load(f)["x"], np.load(f)["r"]) for f in files]
    for d in (4, 16):
        rows[f"sides{d}"] = np.array([static_angle(x, r, 0.0, (0.0, 0.0), directions=d).angle_deg
                                      for x, r in heaps])
    for d in (4, 8, 16, 32):
        rows[f"outline{d}"] = np.array([static_angle_outline(x, r, 0.0, d).angle_deg for x, r in heaps])
    rows["surface"] = np.array([static_angle_surface(x, r, 0.0, (0.0, 0.0)).angle_deg for x, r in heaps])
    cpu = float(np.median([float(np.load(f)["cpu_s"]) for f in files]))
    n = int(np.load(files[0])["n"])
    out = {}
    for name, v in rows.items():
        for k in (1, 2, 3, 4, 6):
            g = _groups(v, k)
            if len(g) >= 2:
                out[(name, k)] = (float(np.mean(g)), _sd(g), len(g))
    print(f"  {len(files)} heaps of {n} particles, {cpu:.1f} CPU s each (median)")
    for (name, k), (m, s, ng) in out.items():
        print(f"  {name:10s} mean of {k} heaps: {m:6.2f} deg, sd {s:.2f} deg over {ng} groups")
    print("  per heap, sides4 / outline16 / surface: " +
          " ".join(f"{a:.1f}/{b:.1f}/{c:.1f}" for a, b, c in zip(rows["sides4"], rows["outline16"],
                                                                  rows["surface"], strict=True)))
    return {"n": n, "cpu_s": cpu, "stats": out}


def drum_series(f: Path, slab_d: float = 3.0) -> tuple[np.ndarray, float, float, dict]:
    """End-face reading of every saved snapshot of one drum run (bed_only, as live)."""
    z = np.load(f)
    cfg = json.loads(str(z["cfg"]))
    x, r = z["x"].astype(float), z["r"]
    dm = 2.0 * float(np.mean(r))
    a = []
    for xs in x:
        try:
            a.append(dynamic_angle(xs, r, (0.0, 0.0, 0.0), 0.5 * cfg["diameter_m"], cfg["length_m"],
                                   face_slab_m=slab_d * dm, bed_only=True).angle_deg)
        except DemError:
            a.append(math.nan)
    return np.array(a), float(z["spin_up"]), float(z["every"]), {"cpu_s": float(z["cpu_s"]), "n": len(r)}


def analyse_drums(files: list[Path], slab_d: float) -> dict:
    series = [drum_series(f, slab_d) for f in files]
    spin, every = series[0][1], series[0][2]
    s = np.array([v[0] for v in series])
    print(f"  {len(files)} drum fills, {s.shape[1]} snapshots {every} s apart after {spin} s, "
          f"{series[0][3]['n']} particles, {np.median([v[3]['cpu_s'] for v in series]):.1f} CPU s per run; "
          f"face slab {slab_d} diameters")
    z = s - np.nanmean(s, axis=1, keepdims=True)
    print(f"  snapshot sd within a run {np.sqrt(np.nanmean(z ** 2)):.2f} deg; autocorrelation at lags " +
          " ".join(f"{lag * every:.2f}s:{np.nanmean(z[:, lag:] * z[:, :-lag]) / np.nanmean(z ** 2):.2f}"
                   for lag in (1, 2, 5, 10, 20) if lag < s.shape[1]))
    out = {}
    for start_s in (1.5, 2.5, 3.5):
        for span_s in (1.0, 2.0, 3.0, 4.0, 6.0):
            for step_s in (0.1, 0.05, 0.02):
                i0 = int(round((start_s - spin) / every))
                k = max(1, int(round(step_s / every)))
                i1 = i0 + int(round(span_s / every))
                if i0 < 0 or i1 > s.shape[1] or k * every > step_s + 1e-9:
                    continue
                m = np.nanmean(s[:, i0 + k - 1:i1:k], axis=1)
                out[(start_s, span_s, step_s)] = (float(np.mean(m)), _sd(m))
    for (a, b, c), (m, sd) in out.items():
        print(f"  from {a:.1f} s for {b:.1f} s every {c:.2f} s: mean {m:6.2f} deg, sd {sd:.2f} deg "
              f"(simulated {a + b:.1f} s)")
    return out


def analyse(args: argparse.Namespace) -> None:
    out = Path(args.out)
    bench = []
    for tag in sorted({p.name.split("_")[1] for p in out.glob("heap_*.npz")}):
        files = sorted(out.glob(f"heap_{tag}_*.npz"), key=lambda p: int(p.stem.split("_")[-1]))
        print(f"static '{tag}': {json.loads(str(np.load(files[0])['cfg']))}")
        st = analyse_heaps(files)
        for k in (1, 2, 3):
            for name in ("sides4", "outline16"):
                if (name, k) in st["stats"]:
                    bench.append(f"sd_{tag}_{name}_x{k}={st['stats'][(name, k)][1]:.2f}")
    for tag in sorted({p.name.split("_")[1] for p in out.glob("drum_*.npz")}):
        files = sorted(out.glob(f"drum_{tag}_*.npz"), key=lambda p: int(p.stem.split("_")[-1]))
        print(f"dynamic '{tag}':")
        for slab in (3.0, 5.0):
            dr = analyse_drums(files, slab)
            for key in ((1.5, 1.0, 0.1), (1.5, 1.0, 0.02), (1.5, 4.0, 0.02)):
                if key in dr and slab == 3.0:
                    bench.append(f"sd_drum_{tag}_{key[1]:g}s_{key[2]:g}={dr[key][1]:.2f}")
    print(f"params {args.params}; load average {os.getloadavg()[0]:.1f}")
    print("BENCH " + " ".join(bench) + f" load={os.getloadavg()[0]:.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("mode", choices=["record", "analyse"])
    ap.add_argument("--out", default="results/calibration_budget")
    ap.add_argument("--material", default="plastic_granulate")
    ap.add_argument("--params", default=json.dumps(PARAMS))
    ap.add_argument("--tag", default="live", help="name of this variant in the file names")
    ap.add_argument("--static", default="{}", help="LiftingCylinderConfig overrides (JSON)")
    ap.add_argument("--dynamic", default="{}", help="RotatingDrumConfig overrides (JSON)")
    ap.add_argument("--first", type=int, default=0, help="first fill seed")
    ap.add_argument("--heaps", type=int, default=0)
    ap.add_argument("--drums", type=int, default=0)
    ap.add_argument("--spin-up", type=float, default=1.5, help="s turned before the first snapshot")
    ap.add_argument("--every", type=float, default=0.02, help="s between saved snapshots")
    ap.add_argument("--span", type=float, default=4.0, help="s of saved snapshots")
    args = ap.parse_args()
    with contextlib.suppress(KeyboardInterrupt):
        record(args) if args.mode == "record" else analyse(args)


if __name__ == "__main__":
    main()
