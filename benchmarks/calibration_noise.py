"""Scatter of the live angles between fills (seeds) of one parameter set, and the cost of one evaluation.

For each seed the two scenes are filled (cached) and evaluated once with the same parameters;
both measurements are taken from every run (the reference's four sides / end faces and the
whole-surface fits), so their scatter is compared on the same heaps and drum beds. Scene config
fields are overridden by --static/--dynamic JSON. Ends with one BENCH line.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np

from dem.calibration_materials import table_5_1
from dem.scenes.lifting_cylinder import LiftingCylinder, LiftingCylinderConfig, adjust_density
from dem.scenes.rotating_drum import RotatingDrum, RotatingDrumConfig

PARAMS = {"cof": 0.3, "cor": 0.4, "corf": 0.3, "cohesion_j_m3": 0.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--material", default="plastic_granulate")
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--static", default="{}", help="LiftingCylinderConfig overrides (JSON)")
    ap.add_argument("--dynamic", default="{}", help="RotatingDrumConfig overrides (JSON)")
    ap.add_argument("--params", default=json.dumps(PARAMS))
    ap.add_argument("--skip", default="", help="'static' or 'dynamic' to run one scene only")
    ap.add_argument("--save-heaps", default="", help="path prefix: write each seed's settled heap (.npz)")
    args = ap.parse_args()
    params = json.loads(args.params)
    sc = replace(LiftingCylinderConfig(), **json.loads(args.static))
    dc = replace(RotatingDrumConfig(), **json.loads(args.dynamic))
    bulk, _ = adjust_density(table_5_1(args.material), replace(sc, seed=0))
    rows = []
    for k in range(args.seeds):
        seed = k * sc.heaps  # a static evaluation uses fills seed .. seed + heaps - 1: no overlap
        row: dict = {"seed": seed}
        if args.skip != "static":
            st = LiftingCylinder(bulk, replace(sc, seed=seed))
            st.fill()
            t0 = time.perf_counter()
            s = st.evaluate_detail(params)
            row.update(static_s=time.perf_counter() - t0, n_static=st.n_particles, s_sides=s["sides"],
                       s_surface=s["surface"], s_surface_heaps=s["surface_heaps"])
            if args.save_heaps:
                np.savez(f"{args.save_heaps}_{seed}.npz", x=st.last_heap[0], r=st.last_heap[1])
        if args.skip != "dynamic":
            dr = RotatingDrum(bulk, replace(dc, seed=seed))
            dr.fill()
            t0 = time.perf_counter()
            d = dr.evaluate_detail(params)
            row.update(dynamic_s=time.perf_counter() - t0, n_dynamic=dr.n_particles, d_faces=d["faces"],
                       d_surface=d["surface"], d_surface_sd=float(np.std(d["surface_snapshots"])))
        rows.append(row)
        rounded = {k: round(v, 3) if isinstance(v, float) else v for k, v in row.items()}
        print(json.dumps(rounded, default=float), flush=True)
    out = {}
    heaps = [h for r in rows for h in r.get("s_surface_heaps", [])]
    if len(heaps) > 1:
        sd1 = float(np.std(heaps, ddof=1))
        print(f"single heaps (surface): {len(heaps)}, mean {np.mean(heaps):.2f} deg, sd {sd1:.2f} deg; "
              f"the mean of {sc.heaps} heaps: expected sd {sd1 / np.sqrt(sc.heaps):.2f} deg")
    for key in ("s_sides", "s_surface", "d_faces", "d_surface"):
        v = [r[key] for r in rows if key in r]
        if v:
            out[key] = (float(np.mean(v)), float(np.std(v, ddof=1)) if len(v) > 1 else 0.0, float(np.ptp(v)))
            print(f"{key}: mean {out[key][0]:.2f} deg, sd {out[key][1]:.2f} deg, range {out[key][2]:.2f} deg")
    t = [r.get("static_s", 0.0) + r.get("dynamic_s", 0.0) for r in rows]
    print(f"static {sc}\ndynamic {dc}\nparams {params}, material {args.material}, seeds {args.seeds}")
    sd = {k: f"{v[1]:.2f}" for k, v in out.items()}
    print("BENCH " + " ".join(f"sd_{k}={v}" for k, v in sd.items()) +
          f" eval_s={np.median(t):.1f} particles_static={rows[0].get('n_static', 0)} "
          f"particles_dynamic={rows[0].get('n_dynamic', 0)} dt={sc.dt_s} material={args.material}")


if __name__ == "__main__":
    main()
