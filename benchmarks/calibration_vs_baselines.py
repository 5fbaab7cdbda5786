"""MORL-A2C against CMA-ES (cma) and optuna's TPE: evaluations until both angles are in tolerance.

Same evaluations, same tolerance, same budget for all three: each counts the distinct grid states
it had simulated (a state asked twice is simulated once) until the first state within tolerance,
median over --starts random starts (seeds). MORL-A2C is pre-trained on the proxy's table first
(that costs no evaluations of the material, as in the reference); the baselines start cold.

Methods: morl (the reference's procedure, 5.3.1: one grid step per DEM evaluation), morl_model
(MORL-A2C planning in a response model, agents.calibration_model), proxy_bo (the same model, no
agent: the state most likely in tolerance anywhere on the grid; a baseline that uses the same prior
knowledge as MORL), cma, tpe (cold: no prior knowledge).

--mode synthetic (default, minutes): the proxy is an analytic response surface, the 'material'
the same surface shifted by --shift deg (a different material with the same trends).
--mode live: the material's live DEM scenes, MORL pre-trained on agents/data/pretraining_proxy.csv
(hours: every evaluation is a DEM run of about a minute).
Ends with one line: BENCH morl_median=... cma_median=... tpe_median=... material=...
"""

from __future__ import annotations

import argparse
import copy
import json
import sys
from pathlib import Path

import numpy as np

import agents.calibration_live  # noqa: F401  (first: its code version is that of the engine imported here)
from agents.calibration import GRID, CachedEvaluator, CalibConfig, MorlA2C, Target, calibrate, pretrain
from agents.calibration_model import calibrate_planned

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


def run_proxy_bo(evaluate, target: Target, prior, budget: int, seed: int, cfg=None) -> int:
    """Bayesian optimisation on the grid: the model of agents.calibration_model (proxy prior plus a
    GP on the run's own residuals); next state = the best acquisition score (``cfg.acquisition``,
    refinement and prior trust as for morl_model) of all states not yet simulated."""
    from agents.calibration_model import PlanConfig, choose, make_model

    cfg = cfg or PlanConfig()
    ev = CachedEvaluator(evaluate)
    model = make_model(prior, cfg)
    idx = GRID.random(np.random.default_rng(seed))
    everywhere = set(range(GRID.size))
    while True:
        angles, new = ev(idx)
        if new:
            model.add(idx, angles)
        if target.hit(*angles):
            return ev.calls
        if ev.calls >= budget:
            return budget + 1
        idx = GRID.unflat(choose(model, everywhere, target, cfg, ev.cache))


class Traced:
    """An ``Evaluate`` that prints every evaluation with the run it belongs to; ``cache_only``: a
    state missing from the live cache is an error instead of a DEM run (replays a committed cache)."""

    def __init__(self, inner, cache_only: bool = False):
        self.inner, self.cache_only, self.label, self.n = inner, cache_only, "", 0

    def start(self, label: str) -> None:
        self.label, self.n = label, 0
        if hasattr(self.inner, "run_id"):
            self.inner.run_id = label

    def __call__(self, params: dict[str, float]) -> tuple[float, float]:
        if self.cache_only and self.inner.cached(params) is None:
            raise RuntimeError(f"--cache-only: {params} is not in {self.inner.path}; run without "
                               "--cache-only to simulate it")
        s, d = self.inner(params)
        self.n += 1
        print(f"  {self.label} eval {self.n:2d}: COF {params['cof']:.1f} COR {params['cor']:.1f} "
              f"CORF {params['corf']:.1f} coh {params['cohesion_j_m3']:6.0f} -> {s:6.2f} / {d:6.2f} deg",
              flush=True)
        return s, d

    def __len__(self) -> int:
        return len(self.inner)

    def __getattr__(self, name: str):
        return getattr(self.inner, name)


def _scenes_live(material: str, cache_dir: Path, concurrent: bool = True):
    """The live scenes of the calibration (dem.scenes.*.live_config), density adjusted, cached on disk."""
    from agents.calibration_live import LiveEvaluator
    from dem.calibration_materials import table_5_1
    from dem.scenes.lifting_cylinder import LiftingCylinder, adjust_density
    from dem.scenes.lifting_cylinder import live_config as static_cfg
    from dem.scenes.rotating_drum import RotatingDrum
    from dem.scenes.rotating_drum import live_config as drum_cfg

    sc, dc = static_cfg(material), drum_cfg(material)
    bulk, _ = adjust_density(table_5_1(material), sc, cache_dir)
    return LiveEvaluator(LiftingCylinder(bulk, sc, cache_dir), RotatingDrum(bulk, dc, cache_dir), cache_dir,
                         run_id=f"baselines-{material}", concurrent=concurrent)


def steps_lower_bound(hits: list[tuple[int, ...]]) -> float:
    """Median over uniformly random starts of the fewest DEM evaluations ONE grid step per evaluation
    (5.3.1) can need: 1 + the L1 grid distance to the nearest known state in tolerance."""
    if not hits:
        return float("nan")
    idx = np.array(np.unravel_index(np.arange(GRID.size), GRID.shape)).T
    dist = np.min(np.abs(idx[:, None, :] - np.array(hits)[None, :, :]).sum(axis=2), axis=1)
    return float(np.median(dist + 1))


def _known_hits(path: Path, target: Target) -> list[tuple[int, ...]]:
    """Grid states of a live evaluation cache whose readings are within tolerance."""
    hits = []
    for line in path.read_text().splitlines():
        row = json.loads(line)
        if "params" in row and target.hit(row["static_deg"], row["dynamic_deg"]):
            p = row["params"]
            hits.append(tuple(int(np.argmin(np.abs(np.array(v) - p[n]))) for n, v in
                              zip(GRID.names, GRID.values, strict=True)))
    return hits


def _proxy_arrays(mode: str) -> tuple[np.ndarray, np.ndarray]:
    """The proxy's (static, dynamic) arrays over the grid: the analytic surface or the table."""
    if mode == "synthetic":
        from calibration.surfaces import surface_table

        return surface_table()
    from agents.pretraining import load_table

    return load_table()


def _plot(counts: dict[str, list[int]], budget: int, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for k, (name, v) in enumerate(counts.items()):
        if v:
            ax.scatter(np.full(len(v), k) + np.linspace(-0.15, 0.15, len(v)), v, s=20, label=name)
            ax.hlines(np.median(v), k - 0.3, k + 0.3, color="k")
    ax.axhline(budget, ls="--", color="grey", lw=0.8)
    ax.text(-0.4, budget, " budget (above: no hit)", fontsize=7, va="bottom")
    ax.set_xticks(range(len(counts)), list(counts))
    ax.set_ylabel("DEM evaluations until both angles in tolerance")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", choices=["synthetic", "live"], default="synthetic")
    ap.add_argument("--live", action="store_true", help="same as --mode live")
    ap.add_argument("--material", default="plastic_granulate")
    ap.add_argument("--starts", type=int, default=10)
    ap.add_argument("--first", type=int, default=0,
                    help="index of the first start (split a run over processes)")
    ap.add_argument("--budget", type=int, default=100)
    ap.add_argument("--shift", type=float, default=2.0)
    ap.add_argument("--pretrain-episodes", type=int, default=3000)
    ap.add_argument("--jitter", type=float, default=3.0, help="pre-training target jitter, deg")
    ap.add_argument("--methods", default="morl,cma,tpe")
    ap.add_argument("--out", type=Path, default=Path("results/calibration"),
                    help="live mode: checkpoint (JSON, resumed), CSV and plot go here")
    ap.add_argument("--cache-dir", type=Path, default=Path("results/calibration_cache"))
    ap.add_argument("--cache-only", action="store_true",
                    help="live mode: replay the evaluation cache, never simulate (a missing state: error)")
    ap.add_argument("--serial-scenes", action="store_true",
                    help="live mode: the drum after the heaps in one process (default: in a second process)")
    args = ap.parse_args()
    if args.live:
        args.mode = "live"
    from tqdm import tqdm

    from dem.calibration_materials import table_5_1

    bulk = table_5_1(args.material)
    target = Target(bulk.static_deg, bulk.dynamic_deg, bulk.tolerance_deg)
    ckpt = args.out / f"baselines_{args.material}_{args.mode}.json"
    done: dict = {}
    if args.mode == "synthetic":
        from calibration.surfaces import surface_table

        from agents.calibration import table_evaluator

        proxy = table_evaluator(*surface_table())
        material = _surface(args.shift)
    else:
        from agents.pretraining import load_table, surrogate_evaluator

        proxy, _ = surrogate_evaluator(*load_table())
        scenes = _scenes_live(args.material, args.cache_dir, not args.serial_scenes)
        material = Traced(scenes, args.cache_only)
        args.out.mkdir(parents=True, exist_ok=True)
        if ckpt.exists():
            done = json.loads(ckpt.read_text())
            if (done.get("budget"), done.get("cache"), done.get("first", 0)) != \
                    (args.budget, str(material.path), args.first):
                print(f"{ckpt}: made with another budget or scene/code version; starting afresh", flush=True)
                done = {}
        print(f"live: {material.static.n_particles if material.static.n_particles else ''} cache "
              f"{material.path} ({len(material)} states there already)", flush=True)
    methods = args.methods.split(",")
    from agents.calibration_model import VARIANTS, plan_config

    known = {"morl", "morl_model", "proxy_bo", "cma", "tpe"}
    unknown = {m for m in methods if m.partition(":")[0] not in known
               or (m.partition(":")[2] and m.partition(":")[2] not in VARIANTS)}
    if unknown:
        ap.error(f"--methods: unknown {sorted(unknown)}; choose from morl, morl_model[:variant], "
                 f"proxy_bo[:variant], cma, tpe (variants: {sorted(VARIANTS)})")
    bases = {m.partition(":")[0] for m in methods}
    agent = MorlA2C(CalibConfig(seed=0))
    if "morl" in bases:  # the baselines start cold: no pre-training for them
        pretrain(agent, proxy, target, args.pretrain_episodes, target_jitter_deg=args.jitter)
    prior = None
    model_agent = MorlA2C(CalibConfig(seed=0))
    if {"morl_model", "proxy_bo"} & bases:
        from agents.calibration import table_evaluator
        from agents.calibration_model import smooth_table

        prior = smooth_table(*_proxy_arrays(args.mode))[:2]
        if "morl_model" in bases:
            pretrain(model_agent, table_evaluator(*prior), target, args.pretrain_episodes,
                     target_jitter_deg=args.jitter)
    counts: dict[str, list[int]] = {m: list(done.get("counts", {}).get(m, [])) for m in methods}
    def runner(name: str):
        base, _, var = name.partition(":")
        cfg = plan_config(var)
        return {"morl": lambda k: (lambda r: r.evaluations if r.success else args.budget + 1)(
                    calibrate(copy.deepcopy(agent), material, target, args.budget, seed=1000 + k,
                              mask_off_grid=args.mode == "live")),
                "morl_model": lambda k: (lambda r: r.evaluations if r.success else args.budget + 1)(
                    calibrate_planned(copy.deepcopy(model_agent), material, target, prior, args.budget,
                                      seed=1000 + k, cfg=cfg)),
                "proxy_bo": lambda k: run_proxy_bo(material, target, prior, args.budget, 1000 + k, cfg),
                "cma": lambda k: run_cma(material, target, args.budget, k),
                "tpe": lambda k: run_tpe(material, target, args.budget, k)}[base]

    runners = {m: runner(m) for m in methods}
    todo = [(k, m) for k in range(args.first, args.first + args.starts) for m in methods
            if len(counts[m]) <= k - args.first]
    for k, m in tqdm(todo, desc=f"{args.material} starts x methods", unit="run"):
        if len(counts[m]) != k - args.first:
            continue  # an earlier start of this method is missing (another --methods): keep order
        if args.mode == "live":
            material.start(f"{m}-start{k}")
        try:
            counts[m].append(int(runners[m](k)))
        except RuntimeError as e:
            if not args.cache_only:
                raise
            print(f"start {k}: {m} cut after {material.n} evaluations without a hit: {e}", flush=True)
            break
        print(f"start {k}: {m} {counts[m][-1]} evaluations", flush=True)
        if args.mode == "live":
            sim = material.simulated
            ckpt.write_text(json.dumps({"budget": args.budget, "first": args.first,
                                        "cache": str(material.path), "counts": counts,
                                        "target": target.__dict__, "simulated_by_last_process": sim},
                                       indent=1))
            _plot(counts, args.budget, args.out / f"baselines_{args.material}_live.png",
                  f"{args.material} live: evaluations until both angles within +-{target.tolerance_deg} deg")
    med = {k: float(np.median(v)) for k, v in counts.items() if v}
    fails = {k: sum(c > args.budget for c in v) for k, v in counts.items()}
    runs = {k: len(v) for k, v in counts.items()}
    print(f"mode {args.mode}, material {args.material}, target {target.static_deg}/{target.dynamic_deg} deg "
          f"+-{target.tolerance_deg}, budget {args.budget}; runs {runs}; medians {med}, over budget {fails}")
    if "morl" in med and "cma" in med and "tpe" in med:
        print(f"MORL/CMA {med['morl'] / med['cma']:.2f}, MORL/TPE {med['morl'] / med['tpe']:.2f}")
    bound = ""
    if args.mode == "live":
        hits = _known_hits(material.path, target)
        b = steps_lower_bound(hits)
        print(f"{len(hits)} states in tolerance known in {material.path}; one grid step per evaluation "
              f"(5.3.1) needs at least {b:g} evaluations in the median over random starts")
        bound = f" steps_bound_median={b:g} known_hits={len(hits)}"
    print("BENCH " + " ".join(f"{k.replace(':', '_')}_median={v:g}" for k, v in med.items()) +
          f" material={args.material} mode={args.mode} starts={min(runs.values()) if runs else 0}{bound}")


if __name__ == "__main__":
    main()
