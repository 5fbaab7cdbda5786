"""Wood pellets (four-sphere clumps): the scatter of the live static heap and drum between fills.

The density is adjusted by the cylinder fill first (5.2.1); then, for each seed, one heap in the
live lifting cylinder and one run of the live drum (dem.scenes.*.live_config("wood_pellets")) at
one parameter set (default: Table 5.4's wood pellets, cohesion 0). One JSON line per run goes to
--out (appended as it goes); ``--scene static|drum`` runs one scene (two processes share the work;
the drum waits for the density file of the static one). Ends with one BENCH line per scene.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace
from pathlib import Path

from dem.calibration_materials import table_5_1
from dem.scenes import lifting_cylinder as lc
from dem.scenes import rotating_drum as rd

PARAMS = {"cof": 0.4, "cor": 0.4, "corf": 0.3, "cohesion_j_m3": 0.0}  # Table 5.4 (its cohesion is 0.1 J/m^3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scene", choices=["static", "drum"], required=True)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("results/calibration/wood_pellets_scatter.jsonl"))
    ap.add_argument("--cache-dir", type=Path, default=Path("results/calibration_cache"))
    ap.add_argument("--params", default=json.dumps(PARAMS))
    args = ap.parse_args()
    params = json.loads(args.params)
    dens = args.out.with_suffix(".density.json")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if args.scene == "static":
        bulk, measured = lc.adjust_density(table_5_1("wood_pellets"), lc.live_config("wood_pellets"),
                                           args.cache_dir)
        dens.write_text(json.dumps({"density": bulk.density, "measured": measured}))
        print(f"density {bulk.density:.1f} kg/m^3 from fills {[round(m, 1) for m in measured]} kg/m^3")
    else:
        while not dens.exists():  # the static process adjusts the density
            time.sleep(10)
        bulk = table_5_1("wood_pellets").with_density(json.loads(dens.read_text())["density"])
    keys = ("sides", "surface") if args.scene == "static" else ("faces", "surface", "middle")
    rows = []
    for seed in range(args.seeds):
        if args.scene == "static":
            scene = lc.LiftingCylinder(bulk, replace(lc.live_config("wood_pellets"), seed=seed, heaps=1),
                                       args.cache_dir)
        else:
            scene = rd.RotatingDrum(bulk, replace(rd.live_config("wood_pellets"), seed=seed), args.cache_dir)
        c0 = time.process_time()
        scene.fill()
        c1 = time.process_time()
        r = scene.evaluate_detail(params)
        row = {"scene": args.scene, "seed": seed, "fill_cpu": c1 - c0, "eval_cpu": time.process_time() - c1,
               "n": scene.n_particles, **{k: r[k] for k in keys}}
        rows.append(row)
        print(json.dumps(row), flush=True)
        with args.out.open("a") as f:
            f.write(json.dumps(row) + "\n")
    sd = {k: statistics.stdev([r[k] for r in rows]) if len(rows) > 1 else 0.0 for k in keys}
    mean = {k: statistics.mean([r[k] for r in rows]) for k in keys}
    print("BENCH " + " ".join(f"{k}_mean={mean[k]:.2f} {k}_sd={sd[k]:.2f}" for k in keys)
          + f" seeds={len(rows)} scene={args.scene} spheres={rows[0]['n']}")


if __name__ == "__main__":
    main()
