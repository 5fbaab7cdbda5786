"""Calibration methods on an EMULATOR of the live plastic-granulate response (minutes, no DEM).

--emulator live-gp (session 5, the default): built from live data ONLY. The live states of --cache
are the truth where they exist; every other state reads a posterior SAMPLE of a GP fitted to them
(one per angle, constant mean, ARD RBF, hyperparameters by marginal likelihood, noise fixed to the
measured scatter between fills: 1.75 deg static, 1.04 dynamic; agents.calibration_gp) plus that
noise. Start k runs on sample k % --draws, so the medians average over what the GP does not know.
It prints the GP's leave-one-out check (rms, z-scores, states predicted in tolerance against those
measured) and how many states of each draw are in tolerance.

--emulator proxy-gp (session 4): the proxy table smoothed (agents.calibration_model.smooth_table)
plus a GP fitted to the residuals of live evaluations already on disk (--cache, JSON lines of
agents.calibration_live), plus independent noise of --noise deg per state (the scatter between
fills). It is how the session-4 defaults of agents.calibration_model.PlanConfig were chosen; it
smooths over the static reading's jumps and was optimistic. Either emulator is built FROM live data
of this material, so it is a development tool, not a result: the live medians are
benchmarks/calibration_vs_baselines.py --live. --linear-sd sets the proxy-gp emulator's own linear
part (0 or 4 give two different emulators from the same data: the spread between them is the lesson).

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
from agents.calibration_model import (
    VARIANTS,
    PlanConfig,
    ResponseModel,
    calibrate_planned,
    plan_config,
    smooth_table,
)
from agents.pretraining import load_table


def live_rows(paths: list[Path]) -> list[tuple[tuple[int, ...], tuple[float, float]]]:
    """(grid index, (static, dynamic)) of every live evaluation in the files (a state written twice,
    e.g. 0.3 and 0.30000000000000004, once)."""
    out, seen = [], set()
    for path in paths:
        for line in path.read_text().splitlines():
            row = json.loads(line)
            if "params" in row:
                p = row["params"]
                idx = tuple(int(np.argmin(np.abs(np.array(v) - p[n]))) for n, v in
                            zip(GRID.names, GRID.values, strict=True))
                if idx not in seen:
                    seen.add(idx)
                    out.append((idx, (row["static_deg"], row["dynamic_deg"])))
    return out


NOISE_DEG = (1.75, 1.04)
"""Scatter of one live reading between fills (static silhouette of 3 heaps, drum faces), measured."""


def live_gp_emulator(rows, target: Target, draws: int, seed: int = 0):
    """Emulated (static, dynamic) arrays, one pair per draw, and the fits (see the module doc)."""
    from agents.calibration_gp import fit_gp

    scale = np.array(GRID.shape) - 1.0
    x = np.array([r[0] for r in rows]) / scale
    y = np.array([r[1] for r in rows])
    fits = [fit_gp(x, y[:, j], NOISE_DEG[j], restarts=3, iterations=250, seed=seed) for j in (0, 1)]
    loo = [f.loo() for f in fits]
    for j, (f, (m, sd)) in enumerate(zip(fits, loo, strict=True)):
        err = y[:, j] - m
        print(f"{('static', 'dynamic')[j]} GP: c {f.c:.1f} deg, s {f.s:.1f} deg, lengths (COF, COR, CORF, "
              f"cohesion) {np.round(f.lengths, 3).tolist()} of each axis, noise {f.noise:.2f} deg, "
              f"lml {f.lml:.1f}; leave-one-out rms {np.sqrt(np.mean(err ** 2)):.2f} deg, z sd "
              f"{np.std(err / sd):.2f}, |z| > 2: {int(np.sum(np.abs(err) > 2 * sd))}/{len(y)}")
    live_hits = sum(target.hit(*a) for _, a in rows)
    loo_hits = sum(target.hit(loo[0][0][i], loo[1][0][i]) for i in range(len(rows)))
    tol = target.tolerance_deg

    def p_in(m, sd, t):
        from math import erf, sqrt
        return 0.5 * (erf((t + tol - m) / (sd * sqrt(2))) - erf((t - tol - m) / (sd * sqrt(2))))

    p_loo = sum(p_in(loo[0][0][i], loo[0][1][i], target.static_deg) * p_in(loo[1][0][i], loo[1][1][i],
                target.dynamic_deg) for i in range(len(rows)))
    print(f"leave-one-out: {loo_hits} of the {len(rows)} live states predicted in tolerance (mean), expected "
          f"{p_loo:.1f} (hit probabilities summed); measured in tolerance: {live_hits}")
    u = np.array(np.unravel_index(np.arange(GRID.size), GRID.shape)).T / scale
    live = np.array([GRID.flat(r[0]) for r in rows])
    rng = np.random.default_rng(seed + 7)
    out = []
    for k in range(draws):
        arrs = []
        for j, f in enumerate(fits):
            a = f.sample(u, rng) + rng.normal(0.0, NOISE_DEG[j], GRID.size)
            a[live] = y[:, j]
            arrs.append(a.reshape(GRID.shape))
        hits = int(np.sum((np.abs(arrs[0] - target.static_deg) <= tol)
                          & (np.abs(arrs[1] - target.dynamic_deg) <= tol)))
        print(f"draw {k}: {hits} states in tolerance ({live_hits} of them measured live)")
        out.append((arrs[0], arrs[1], hits))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--emulator", choices=["live-gp", "proxy-gp"], default="live-gp")
    ap.add_argument("--cache", type=Path, nargs="+", default=None,
                    help="live evaluation caches (default: session 4's for live-gp, 3's for proxy-gp)")
    ap.add_argument("--starts", type=int, default=30)
    ap.add_argument("--draws", type=int, default=3, help="live-gp: GP samples (start k runs on k %% draws)")
    ap.add_argument("--budget", type=int, default=30)
    ap.add_argument("--noise", type=float, default=1.2, help="proxy-gp: emulator noise per state, deg")
    ap.add_argument("--linear-sd", type=float, default=0.0, help="proxy-gp: the emulator's linear part, deg")
    ap.add_argument("--pretrain-episodes", type=int, default=1000)
    ap.add_argument("--methods", default="morl_model,proxy_bo,cma,tpe",
                    help=f"morl_model[:variant], proxy_bo[:variant], morl, cma, tpe; variants "
                         f"{list(VARIANTS)}")
    args = ap.parse_args()
    target = Target(25.7, 30.6, 1.0)
    prior = smooth_table(*load_table())[:2]
    if args.cache is None:
        args.cache = [Path("docs/calibration/s4/live/evals_plastic_granulate_37e540110ec0.jsonl")] \
            if args.emulator == "live-gp" else [
            Path("docs/calibration/s3/median/evals_plastic_granulate_37e540110ec0.jsonl"),
            Path("docs/calibration/s3/evals_plastic_granulate_8bbdc0c7b9ac.jsonl")]
    rows = live_rows(args.cache)
    if args.emulator == "live-gp":
        emus = live_gp_emulator(rows, target, args.draws)
    else:
        emu = ResponseModel(*prior, PlanConfig(linear_sd_deg=args.linear_sd))
        for idx, a in rows:
            emu.add(idx, a)
        noise = np.random.default_rng(99).normal(0.0, args.noise, (GRID.size, 2))
        es, ed = ((emu.mean + noise)[:, j].reshape(GRID.shape) for j in (0, 1))
        emus = [(es, ed, int(sum(target.hit(a, b) for a, b in zip(es.ravel(), ed.ravel(), strict=True))))]
    materials = [table_evaluator(es, ed) for es, ed, _ in emus]
    hits = [h for *_, h in emus]
    print(f"emulator {args.emulator} from {len(rows)} live states: {hits} states in tolerance per draw",
          flush=True)
    agent = MorlA2C(CalibConfig(seed=0))
    pretrain(agent, table_evaluator(*prior), target, args.pretrain_episodes, target_jitter_deg=3.0)

    import sys

    sys.path.insert(0, str(Path(__file__).parent))
    from calibration_vs_baselines import run_cma, run_proxy_bo, run_tpe

    def runner(name: str):
        base, _, var = name.partition(":")
        cfg = plan_config(var)
        mat = lambda k: materials[k % len(materials)]  # noqa: E731
        if base == "morl_model":
            return lambda k: (lambda r: r.evaluations if r.success else args.budget + 1)(
                calibrate_planned(copy.deepcopy(agent), mat(k), target, prior, args.budget, seed=1000 + k,
                                  cfg=cfg))
        if base == "proxy_bo":
            return lambda k: run_proxy_bo(mat(k), target, prior, args.budget, 1000 + k, cfg)
        if base == "morl":
            return lambda k: (lambda r: r.evaluations if r.success else args.budget + 1)(
                calibrate(copy.deepcopy(agent), mat(k), target, args.budget, seed=1000 + k,
                          mask_off_grid=True))
        return {"cma": lambda k: run_cma(mat(k), target, args.budget, k),
                "tpe": lambda k: run_tpe(mat(k), target, args.budget, k)}[base]

    med = {}
    for name in args.methods.split(","):
        fn = runner(name)
        counts = [fn(k) for k in tqdm(range(args.starts), desc=name, unit="start")]
        med[name] = float(np.median(counts))
        over = sum(c > args.budget for c in counts)
        print(f"{name}: median {med[name]:g}, over budget {over}/{args.starts}: {counts}", flush=True)
    print("BENCH " + " ".join(f"{k.replace(':', '_')}_median={v:g}" for k, v in med.items()) +
          f" hits={'/'.join(map(str, hits))} starts={args.starts} emulator={args.emulator}")


if __name__ == "__main__":
    main()
