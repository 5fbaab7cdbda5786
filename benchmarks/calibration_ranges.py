"""What our DEM model produces: live (static, dynamic) angles at corners of the Table 5.2 grid.

For each material the live scenes of the calibration (dem.scenes.*.live_config) are evaluated at
the corners of a box in the grid (COF and CORF at their ends, cohesion off and at its maximum, COR
in the middle) and at its centre; the angles reached are compared with the Table 5.1 targets.
Results go through the calibration's disk cache (agents.calibration_live), so a rerun or a
calibration that visits the same states costs nothing. Writes a CSV per material, a plot of all
materials (results/calibration/ranges.png by default) and ends with one BENCH line per material.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

import agents.calibration_live  # noqa: F401  (first: its code version is that of the engine imported here)

COF = (0.1, 1.0)
CORF = (0.0, 1.0)
COH = (0.0, 1e5)
COR = 0.5
CENTRE = {"cof": 0.5, "cor": 0.5, "corf": 0.5, "cohesion_j_m3": 5e4}


def corners() -> list[dict[str, float]]:
    pts = [{"cof": a, "cor": COR, "corf": b, "cohesion_j_m3": c}
           for a, b, c in itertools.product(COF, CORF, COH)]
    return [*pts, CENTRE]


def live_scenes(material: str, cache_dir: Path):
    from dem.calibration_materials import table_5_1
    from dem.scenes.lifting_cylinder import LiftingCylinder, adjust_density
    from dem.scenes.lifting_cylinder import live_config as static_cfg
    from dem.scenes.rotating_drum import RotatingDrum
    from dem.scenes.rotating_drum import live_config as drum_cfg

    sc, dc = static_cfg(material), drum_cfg(material)
    bulk, _ = adjust_density(table_5_1(material), sc, cache_dir)
    return LiftingCylinder(bulk, sc, cache_dir), RotatingDrum(bulk, dc, cache_dir)


def run_material(material: str, out: Path, cache_dir: Path, points: list[dict[str, float]]) -> list[dict]:
    from agents.calibration_live import LiveEvaluator

    static, drum = live_scenes(material, cache_dir)
    ev = LiveEvaluator(static, drum, cache_dir, run_id=f"ranges-{material}")
    rows = []
    path = out / f"ranges_{material}.csv"
    for p in tqdm(points, desc=f"{material} corners", unit="eval"):
        t0 = time.perf_counter()
        s, d = ev(p)
        rows.append({**p, "static_deg": round(s, 3), "dynamic_deg": round(d, 3),
                     "wall_s": round(time.perf_counter() - t0, 1)})
        with open(path, "w", newline="") as fh:  # rewritten after every point: nothing is lost
            w = csv.DictWriter(fh, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
        meta = {"material": static.bulk.provenance(), "static_scene": static.cfg.__dict__,
                "dynamic_scene": drum.cfg.__dict__, "particles": [static.n_particles, drum.n_particles],
                "code_version": ev.version, "cache": str(ev.path), "simulated": ev.simulated,
                "from_disk_cache": ev.from_disk}
        (out / f"ranges_{material}.json").write_text(json.dumps(meta, indent=1, default=str))
    return rows


def cached_evaluations(cache_dir: Path, material: str, code: str | None = None) -> list[tuple[float, float]]:
    """(static, dynamic) of every live evaluation of ``material`` in the disk cache (any run) made
    with the code version ``code`` (None: any)."""
    out = []
    for f in sorted(Path(cache_dir).glob(f"evals_{material}_*.jsonl")):
        lines = f.read_text().splitlines()
        if not lines or (code and json.loads(lines[0]).get("header", {}).get("code") != code):
            continue
        for line in lines[1:]:
            row = json.loads(line)
            if "params" in row:
                out.append((float(row["static_deg"]), float(row["dynamic_deg"])))
    return out


def plot(results: dict[str, list[dict]], path: Path, extra: dict[str, list] | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dem.calibration_materials import table_5_1

    fig, ax = plt.subplots(figsize=(7, 5.5))
    for (mat, rows), colour in zip(results.items(), ("tab:blue", "tab:green", "tab:brown"), strict=False):
        b = table_5_1(mat)
        s = [r["static_deg"] for r in rows]
        d = [r["dynamic_deg"] for r in rows]
        more = (extra or {}).get(mat, [])
        if more:
            ax.scatter([p[0] for p in more], [p[1] for p in more], color=colour, s=6, alpha=0.35,
                       label=f"{mat}: other live evaluations (calibration runs)")
        ax.scatter(s, d, color=colour, s=18, label=f"{mat}: live states (corners and chosen states)")
        for r in rows:
            ax.annotate(f"{r['cof']:.1f}/{r['corf']:.1f}/{r['cohesion_j_m3'] / 1e3:.0f}k",
                        (r["static_deg"], r["dynamic_deg"]), fontsize=6, color=colour)
        t = b.tolerance_deg
        ax.add_patch(plt.Rectangle((b.static_deg - t, b.dynamic_deg - t), 2 * t, 2 * t, color=colour,
                                   alpha=0.3))
        ax.plot(b.static_deg, b.dynamic_deg, "*", color=colour, ms=12, mec="k",
                label=f"{mat}: Table 5.1 target")
    ax.set_xlabel("static angle of repose (deg)")
    ax.set_ylabel("dynamic angle of repose (deg)")
    ax.set_title("Angles our DEM model reaches (labels COF/CORF/cohesion in kJ/m^3)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--materials", default="plastic_granulate,wood_pellets,wet_sand")
    ap.add_argument("--out", type=Path, default=Path("results/calibration"))
    ap.add_argument("--cache-dir", type=Path, default=Path("results/calibration_cache"))
    ap.add_argument("--points", default="", help="JSON list of parameter sets to evaluate instead of the "
                    'corners, e.g. \'[{"cof": 0.5, "cor": 0.5, "corf": 1.0, "cohesion_j_m3": 1e5}]\'')
    ap.add_argument("--plot-only", action="store_true", help="replot the CSVs in --out with every cached "
                    "live evaluation of the materials as small dots")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    results = {}
    if args.plot_only:
        for mat in args.materials.split(","):
            f = args.out / f"ranges_{mat}.csv"
            if f.exists():
                with open(f, newline="") as fh:
                    results[mat] = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(fh)]
        meta = {m: args.out / f"ranges_{m}.json" for m in results}
        code = {m: json.loads(p.read_text())["code_version"] if p.exists() else None for m, p in meta.items()}
        extra = {m: cached_evaluations(args.cache_dir, m, code[m]) for m in results}
        plot(results, args.out / "ranges.png", extra)
        print(f"{args.out / 'ranges.png'}: " + ", ".join(f"{m} {len(r)} corners + {len(extra[m])} cached"
                                                       for m, r in results.items()))
        return
    for mat in args.materials.split(","):
        results[mat] = run_material(mat, args.out, args.cache_dir, json.loads(args.points) if args.points
                                    else corners())
        plot(results, args.out / "ranges.png")
    for mat, rows in results.items():
        s = np.array([r["static_deg"] for r in rows])
        d = np.array([r["dynamic_deg"] for r in rows])
        print(f"BENCH material={mat} static_min={s.min():.1f} static_max={s.max():.1f} "
              f"dynamic_min={d.min():.1f} dynamic_max={d.max():.1f} points={len(rows)}")


if __name__ == "__main__":
    main()
