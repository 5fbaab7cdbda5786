"""Calibration methods on an EMULATOR of the live plastic-granulate response (minutes, no DEM).

The emulator: the proxy table smoothed (agents.calibration_model.smooth_table) plus a GP fitted to
the residuals of live evaluations already on disk (--cache, JSON lines of agents.calibration_live),
plus independent noise of --noise deg per state (the scatter between fills). It is how the defaults
of agents.calibration_model.PlanConfig were chosen before the live runs; it is built FROM live data
of this material, so it is a development tool, not a result: the live medians are
benchmarks/calibration_vs_baselines.py --live. --linear-sd sets the emulator's own linear part
(0 or 4 give two different emulators from the same data: the spread between them is the lesson).

Ends with one line: BENCH morl_model_median=... morl_median=... proxy_bo_median=... cma_median=...
tpe_median=... hits=...
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from agents.calibration import GRID, CalibConfig, MorlA2C, Target, calibrate, pretrain, table_evaluator
from agents.calibration_model import PlanConfig, ResponseModel, calibrate_planned, smooth_table
from agents.pretraining import load_table


def live_rows(paths: list[Path]) -> list[tuple[tuple[int, ...], tuple[float, float]]]:
    """(grid index, (static, dynamic)) of every live evaluation in the files."""
    out = []
    for path in paths:
        for line in path.read_text().splitlines():
            row = json.loads(line)
            if "params" in row:
                p = row["params"]
                idx = tuple(int(np.argmin(np.abs(np.array(v) - p[n]))) for n, v in
                            zip(GRID.names, GRID.values, strict=True))
                out.append((idx, (row["static_deg"], row["dynamic_deg"])))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cache", type=Path, nargs="+", default=[
        Path("docs/calibration/s3/median/evals_plastic_granulate_37e540110ec0.jsonl"),
        Path("docs/calibration/s3/evals_plastic_granulate_8bbdc0c7b9ac.jsonl")])
    ap.add_argument("--starts", type=int, default=30)
    ap.add_argument("--budget", type=int, default=30)
    ap.add_argument("--noise", type=float, default=1.2, help="emulator noise per state, deg")
    ap.add_argument("--linear-sd", type=float, default=0.0, help="the emulator's linear part, deg")
    ap.add_argument("--pretrain-episodes", type=int, default=1000)
    ap.add_argument("--methods", default="morl_model,morl,proxy_bo,cma,tpe")
    args = ap.parse_args()
    target = Target(25.7, 30.6, 1.0)
    prior = smooth_table(*load_table())[:2]
    emu = ResponseModel(*prior, PlanConfig(linear_sd_deg=args.linear_sd))
    rows = live_rows(args.cache)
    for idx, a in rows:
        emu.add(idx, a)
    noise = np.random.default_rng(99).normal(0.0, args.noise, (GRID.size, 2))
    es, ed = ((emu.mean + noise)[:, j].reshape(GRID.shape) for j in (0, 1))
    material = table_evaluator(es, ed)
    hits = int(sum(target.hit(a, b) for a, b in zip(es.ravel(), ed.ravel(), strict=True)))
    print(f"emulator from {len(rows)} live evaluations: {hits} states in tolerance")
    agent = MorlA2C(CalibConfig(seed=0))
    pretrain(agent, table_evaluator(*prior), target, args.pretrain_episodes, target_jitter_deg=3.0)

    def planned(k: int) -> int:
        r = calibrate_planned(copy.deepcopy(agent), material, target, prior, args.budget, seed=1000 + k)
        return r.evaluations if r.success else args.budget + 1

    def stepped(k: int) -> int:
        r = calibrate(copy.deepcopy(agent), material, target, args.budget, seed=1000 + k, mask_off_grid=True)
        return r.evaluations if r.success else args.budget + 1

    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from calibration_vs_baselines import run_cma, run_proxy_bo, run_tpe

    runners = {"morl_model": planned, "morl": stepped,
               "proxy_bo": lambda k: run_proxy_bo(material, target, prior, args.budget, 1000 + k),
               "cma": lambda k: run_cma(material, target, args.budget, k),
               "tpe": lambda k: run_tpe(material, target, args.budget, k)}
    med = {}
    for name in args.methods.split(","):
        fn = runners[name]
        counts = [fn(k) for k in tqdm(range(args.starts), desc=name, unit="start")]
        med[name] = float(np.median(counts))
        over = sum(c > args.budget for c in counts)
        print(f"{name}: median {med[name]:g}, over budget {over}/{args.starts}: {counts}", flush=True)
    print("BENCH " + " ".join(f"{k}_median={v:g}" for k, v in med.items()) + f" hits={hits} "
          f"starts={args.starts} linear_sd={args.linear_sd:g}")


if __name__ == "__main__":
    main()
