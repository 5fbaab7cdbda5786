"""MORL-A2C against CMA-ES (cma) and optuna's TPE: evaluations until both angles are in tolerance.

Same evaluations, same tolerance, same budget for all three: each counts the distinct grid states
it had simulated (a state asked twice is simulated once) until the first state within tolerance,
median over --starts random starts (seeds). MORL-A2C is pre-trained on the proxy's table first
(that costs no evaluations of the material, as in the reference); the baselines start cold.

--mode synthetic (default, minutes): the proxy is an analytic response surface, the 'material'
the same surface shifted by --shift deg (a different material with the same trends).
--mode live: the material's live DEM scenes, MORL pre-trained on agents/data/pretraining_proxy.csv
(hours: every evaluation is a DEM run of about a minute).
Ends with one line: BENCH morl_median=... cma_median=... tpe_median=... material=...
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import numpy as np

from agents.calibration import GRID, CachedEvaluator, CalibConfig, MorlA2C, Target, calibrate, pretrain

sys.path.insert(0, str(Path(__file__).parents[1] / "tests"))


def _surface(shift: float):
    from calibration.surfaces import surface

    return lambda p: surface(p, shift)


def _index(u: np.ndarray) -> tuple[int, ...]:
    """A point of [0, 1]^4 to the nearest grid state."""
    return tuple(int(round(float(np.clip(x, 0, 1)) * (n - 1))) for x, n in zip(u, GRID.shape, strict=True))


def _loss(angles, target: Target) -> float:
    return ((angles[0] - target.static_deg) / target.tolerance_deg) ** 2 + \
        ((angles[1] - target.dynamic_deg) / target.tolerance_deg) ** 2


def run_cma(evaluate, target: Target, budget: int, seed: int) -> int:
    import cma

    ev = CachedEvaluator(evaluate)
    rng = np.random.default_rng(seed)
    es = cma.CMAEvolutionStrategy(rng.uniform(0, 1, 4), 0.3, {"bounds": [0, 1], "seed": seed + 1,
                                                                "verbose": -9})
    while ev.calls < budget:
        xs = es.ask()
        fs = []
        for x in xs:
            angles, _ = ev(_index(x))
            if target.hit(*angles):
                return ev.calls
            fs.append(_loss(angles, target))
            if ev.calls >= budget:
                return budget + 1
        es.tell(xs, fs)
    return budget + 1


def run_tpe(evaluate, target: Target, budget: int, seed: int) -> int:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    ev = CachedEvaluator(evaluate)
    hit = {"n": budget + 1}

    def objective(trial):
        idx = tuple(trial.suggest_int(n, 0, s - 1) for n, s in zip(GRID.names, GRID.shape, strict=True))
        angles, _ = ev(idx)
        if target.hit(*angles):
            hit["n"] = ev.calls
            trial.study.stop()
        elif ev.calls >= budget:
            trial.study.stop()
        return _loss(angles, target)

    study = optuna.create_study(sampler=optuna.samplers.TPESampler(seed=seed))
    study.optimize(objective, n_trials=20 * budget)
    return hit["n"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", choices=["synthetic", "live"], default="synthetic")
    ap.add_argument("--material", default="plastic_granulate")
    ap.add_argument("--starts", type=int, default=10)
    ap.add_argument("--budget", type=int, default=100)
    ap.add_argument("--shift", type=float, default=2.0)
    ap.add_argument("--pretrain-episodes", type=int, default=3000)
    ap.add_argument("--jitter", type=float, default=3.0, help="pre-training target jitter, deg")
    args = ap.parse_args()
    from dem.calibration_materials import table_5_1

    bulk = table_5_1(args.material)
    target = Target(bulk.static_deg, bulk.dynamic_deg, bulk.tolerance_deg)
    if args.mode == "synthetic":
        from calibration.surfaces import surface_table

        from agents.calibration import table_evaluator

        proxy = table_evaluator(*surface_table())
        material = _surface(args.shift)
    else:
        from agents.pretraining import load_table, surrogate_evaluator
        from dem.scenes.lifting_cylinder import LiftingCylinder, adjust_density
        from dem.scenes.rotating_drum import RotatingDrum

        proxy, _ = surrogate_evaluator(*load_table())
        bulk, _ = adjust_density(bulk)
        static, drum = LiftingCylinder(bulk), RotatingDrum(bulk)
        material = lambda p: (static.evaluate(p), drum.evaluate(p))  # noqa: E731
    agent = MorlA2C(CalibConfig(seed=0))
    pretrain(agent, proxy, target, args.pretrain_episodes, target_jitter_deg=args.jitter)
    counts: dict[str, list[int]] = {"morl": [], "cma": [], "tpe": []}
    for k in range(args.starts):
        res = calibrate(copy.deepcopy(agent), material, target, args.budget, seed=1000 + k)
        counts["morl"].append(res.evaluations if res.success else args.budget + 1)
        counts["cma"].append(run_cma(material, target, args.budget, seed=k))
        counts["tpe"].append(run_tpe(material, target, args.budget, seed=k))
        print(f"start {k}: morl {counts['morl'][-1]}  cma {counts['cma'][-1]}  tpe {counts['tpe'][-1]}",
              flush=True)
    med = {k: float(np.median(v)) for k, v in counts.items()}
    fails = {k: sum(c > args.budget for c in v) for k, v in counts.items()}
    print(f"mode {args.mode}, material {args.material}, target {target.static_deg}/{target.dynamic_deg} deg "
          f"+-{target.tolerance_deg}, budget {args.budget}; medians {med}, over budget {fails}; "
          f"MORL/CMA {med['morl'] / med['cma']:.2f}, MORL/TPE {med['morl'] / med['tpe']:.2f}")
    print(f"BENCH morl_median={med['morl']:g} cma_median={med['cma']:g} tpe_median={med['tpe']:g} "
          f"material={args.material} mode={args.mode} starts={args.starts}")



if __name__ == "__main__":
    main()
