"""The pre-training look-up table (reference 5.3.2): a proxy material over the whole grid of Table 5.2.

``sweep`` simulates both scenes of the cheap proxy (dem.scenes.proxy: a lifting cylinder and a
rotating drum, each started from ONE cached state shared by all states) for every one of the
10,648 states, in parallel processes, appending one CSV row per state to
``agents/data/pretraining_proxy.csv``; a sidecar ``.json`` holds the provenance (scenes,
resolution, time step, particle counts, code version, and per run: states added, wall and CPU
time). It resumes where it stopped (states already in the file are skipped), refuses to append
to a table made by a different proxy, and visits the states in a fixed random order, so a
partial table is a uniform sample of the grid. ``load_table`` reads it back as two arrays (NaN
where not yet simulated); ``surrogate_evaluator`` fills the gaps by a least-squares polynomial
(the reference's remark that a function approximator may stand in for the table);
``pretrain_on_table`` pre-trains MORL-A2C on it with a material's targets.

Run:  nice -n 19 python -m agents.pretraining --processes 2 --log results/pretraining_proxy.log
      python -m agents.pretraining --pretrain plastic_granulate   (pre-train on the table, PNG)
"""

from __future__ import annotations

import argparse
import copy
import csv
import datetime as _dt
import itertools
import json
import math
import os
import subprocess
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from agents.calibration import (
    GRID,
    CachedEvaluator,
    CalibConfig,
    Evaluate,
    Grid,
    MorlA2C,
    Target,
    calibrate,
    run_episodes,
    table_evaluator,
)

DATA = Path(__file__).parent / "data"
TABLE_CSV = DATA / "pretraining_proxy.csv"
CACHE_DIR = DATA / "pretraining_proxy_starts"
"""The proxy scenes' cached starts (one settled fill, one turning drum bed): committed with the table, so
a resumed sweep starts every state from the same states as the rows already there."""
COLUMNS = ["flat", "cof", "cor", "corf", "cohesion_j_m3", "static_deg", "dynamic_deg", "wall_s", "cpu_s"]
RESUME = "nice -n 19 .venv/bin/python -m agents.pretraining --processes 2 --log results/pretraining_proxy.log"


def proxy_scenes(cache_dir: Path | None = CACHE_DIR):
    """The proxy's two scenes (dem.scenes.proxy with its defaults)."""
    from dem.scenes.proxy import proxy_scenes as scenes

    return scenes(cache_dir)


def _git_commit() -> str:
    """HEAD of the checkout running the sweep (or $DEM_COSIM_COMMIT for a sweep run from an export)."""
    if os.environ.get("DEM_COSIM_COMMIT"):
        return os.environ["DEM_COSIM_COMMIT"]
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent, check=False).stdout.strip()
    except OSError:
        return "unknown"
    return out or "unknown"


def proxy_provenance(scenes=None) -> dict:
    """What defines the proxy's numbers (a table is only extended by the same proxy)."""
    static, drum = scenes or proxy_scenes()
    return {"material": {"name": "proxy", **asdict(static.material), "dt_s": static.material.dt_s,
                         "cohesion_scale": static.material.cohesion_scale},
            "static_scene": static.provenance(), "dynamic_scene": drum.provenance(),
            "grid": {n: list(v) for n, v in zip(GRID.names, GRID.values, strict=True)}, "columns": COLUMNS}


def sweep_order(grid: Grid = GRID, seed: int = 0) -> np.ndarray:
    """Flat state indices in the fixed random order of the sweep."""
    return np.random.default_rng(seed).permutation(grid.size)


def table_rows(path: Path) -> list[dict[str, str]]:
    """The complete rows of a table (a last line still being written, or cut by a crash, is left out)."""
    text = path.read_text()
    if text and not text.endswith("\n"):
        text = text[:text.rfind("\n") + 1]
    return list(csv.DictReader(text.splitlines()))


def _drop_partial_line(path: Path) -> None:
    """Cut a last line without its newline (a crash mid-write) before appending to the table."""
    if path.exists() and path.stat().st_size:
        data = path.read_bytes()
        if not data.endswith(b"\n"):
            with open(path, "r+b") as fh:
                fh.truncate(data.rfind(b"\n") + 1)


def done_indices(path: Path) -> set[int]:
    """Flat indices of the states already in the table."""
    if not path.exists():
        return set()
    return {int(row["flat"]) for row in table_rows(path)}


_SCENES = None


def _evaluate_flat(k: int) -> list:
    """Worker: both angles of grid state ``k`` (the scenes' cached starts come with the fork)."""
    global _SCENES
    if _SCENES is None:
        _SCENES = proxy_scenes()
    static, drum = _SCENES
    p = GRID.params(GRID.unflat(k))
    t0, c0 = time.perf_counter(), time.process_time()
    s, d = static.evaluate(p), drum.evaluate(p)
    return [k, p["cof"], p["cor"], p["corf"], p["cohesion_j_m3"], round(s, 3), round(d, 3),
            round(time.perf_counter() - t0, 3), round(time.process_time() - c0, 3)]


def _read_meta(path: Path, proxy: dict) -> dict:
    """The table's json, checked against ``proxy``; a fresh one when the table is new."""
    meta_path = path.with_suffix(".json")
    if path.exists() and meta_path.exists():
        meta = json.loads(meta_path.read_text())
        old = {k: meta.get(k) for k in proxy}
        if json.loads(json.dumps(old)) != json.loads(json.dumps(proxy)):
            changed = [k for k in proxy
                       if json.dumps(old[k], sort_keys=True) != json.dumps(proxy[k], sort_keys=True)]
            raise ValueError(f"{path}: made by a different proxy ({', '.join(changed)} differ from "
                             f"{meta_path}); a new proxy starts a new table: pass --out elsewhere "
                             "or delete both files")
        return meta
    if path.exists():
        raise ValueError(f"{path} has no provenance file {meta_path}; cannot tell which proxy made it")
    return {**proxy, "runs": []}


def _write_meta(path: Path, meta: dict) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(meta, indent=1))
    os.replace(tmp, path.with_suffix(".json"))


def sweep(path: Path = TABLE_CSV, processes: int = 2, limit: int | None = None, progress: bool = True,
          log: Path | None = None, log_every: int = 100, cache_dir: Path | None = CACHE_DIR) -> int:
    """Simulate the states not yet in ``path`` (at most ``limit``); returns how many were added.

    Every ``log_every`` states a progress line goes to ``log`` and the json's run record is
    updated, so a cut run leaves a consistent table and provenance."""
    import multiprocessing as mp

    from tqdm import tqdm

    path.parent.mkdir(parents=True, exist_ok=True)
    global _SCENES
    _SCENES = scenes = proxy_scenes(cache_dir)
    proxy = proxy_provenance(scenes)  # makes the cached starts before the workers fork (they inherit them)
    meta = _read_meta(path, proxy)
    _drop_partial_line(path)
    done = done_indices(path)
    todo = [int(k) for k in sweep_order() if int(k) not in done]
    if limit is not None:
        todo = todo[:limit]
    run = {"started_utc": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
           "code_version": _git_commit(), "processes": processes, "states_added": 0, "wall_s": 0.0,
           "worker_cpu_s": 0.0, "resume": RESUME}
    meta["runs"].append(run)
    new_file = not path.exists()
    t0 = time.perf_counter()
    logf = open(log, "a") if log else None  # noqa: SIM115 (closed below)

    def record(final: bool = False) -> None:
        run["wall_s"] = round(time.perf_counter() - t0, 1)
        run["states_total"] = len(done) + run["states_added"]
        run["finished"] = run["states_total"] == GRID.size
        meta["states_total"], meta["complete"] = run["states_total"], run["finished"]
        meta["wall_s_total"] = round(sum(r["wall_s"] for r in meta["runs"]), 1)
        meta["worker_cpu_s_total"] = round(sum(r["worker_cpu_s"] for r in meta["runs"]), 1)
        _write_meta(path, meta)
        if logf:
            rate = run["states_added"] / max(run["wall_s"], 1e-9) * 3600
            left = (GRID.size - run["states_total"]) / rate if rate > 0 else math.inf
            end = ("complete" if run["finished"] else "stopped") if final else f"ETA {left:.2f} h"
            logf.write(f"{_dt.datetime.now(_dt.UTC):%H:%M:%S} "
                       f"{run['states_total']}/{GRID.size} states, "
                       f"+{run['states_added']} in {run['wall_s']:.0f} s ({rate:.0f}/h, "
                       f"{run['worker_cpu_s'] / max(run['states_added'], 1):.2f} CPU s/state), "
                       f"{end}\n")
            logf.flush()

    try:
        record()  # the json exists (and names this run) from the start
        with open(path, "a", newline="") as fh, mp.get_context("fork").Pool(processes) as pool:
            w = csv.writer(fh)
            if new_file:
                w.writerow(COLUMNS)
            bar = tqdm(total=len(todo), desc="proxy sweep", unit="state", disable=not progress)
            for row in pool.imap_unordered(_evaluate_flat, todo, chunksize=4):
                w.writerow(row)
                fh.flush()  # a cut run keeps every finished state
                run["states_added"] += 1
                run["worker_cpu_s"] = round(run["worker_cpu_s"] + row[-1], 3)
                bar.update()
                if run["states_added"] % log_every == 0:
                    record()
            bar.close()
    finally:
        record(final=True)
        if logf:
            logf.close()
    added = run["states_added"]
    print(f"proxy sweep: {added} states added in {run['wall_s']:.0f} s "
          f"({added / max(run['wall_s'], 1e-9) * 3600:.0f} per hour, "
          f"{run['worker_cpu_s'] / max(added, 1):.2f} CPU s per state); "
          f"{run['states_total']} of {GRID.size} in {path}")
    return added


def load_table(path: Path = TABLE_CSV, grid: Grid = GRID) -> tuple[np.ndarray, np.ndarray]:
    """(static, dynamic) arrays of the grid's shape, deg; NaN where the sweep has not been yet."""
    if not path.exists():
        raise FileNotFoundError(f"{path}: no pre-training table; run `python -m agents.pretraining`")
    s = np.full(grid.shape, np.nan)
    d = np.full(grid.shape, np.nan)
    for row in table_rows(path):
        idx = grid.unflat(int(row["flat"]))
        s[idx], d[idx] = float(row["static_deg"]), float(row["dynamic_deg"])
    return s, d


def _features(u: np.ndarray, degree: int) -> np.ndarray:
    """All monomials of the columns of u (n, 4) up to ``degree``."""
    cols = [np.ones(len(u))]
    for deg in range(1, degree + 1):
        for combo in itertools.combinations_with_replacement(range(u.shape[1]), deg):
            cols.append(np.prod(u[:, combo], axis=1))
    return np.stack(cols, axis=1)


def _lsq(phi: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Least squares by the normal equations (with a 1e-10 relative ridge for conditioning).

    Not np.linalg.lstsq: its SVD makes many small LAPACK calls, each waking OpenBLAS's threads,
    which on this loaded 2-core machine took 0.2 s per 400 x 126 fit instead of 0.02 s."""
    g = phi.T @ phi
    g[np.diag_indices_from(g)] += 1e-10 * np.trace(g) / len(g)
    return np.linalg.solve(g, phi.T @ y)


def _cv_mse(phi: np.ndarray, y: np.ndarray, folds: int = 5, seed: int = 0) -> np.ndarray:
    """Mean squared error per column of ``y`` (n, m) of a least-squares fit on held-out states
    (``folds``-fold)."""
    parts = np.array_split(np.random.default_rng(seed).permutation(len(y)), folds)
    err = []
    for f in parts:
        train = np.setdiff1d(np.arange(len(y)), f)
        coef = _lsq(phi[train], y[train])
        err.append(phi[f] @ coef - y[f])
    return np.mean(np.concatenate(err) ** 2, axis=0)


def surrogate_evaluator(static: np.ndarray, dynamic: np.ndarray, grid: Grid = GRID,
                        degree: int | None = None, max_degree: int = 5) -> tuple[Evaluate, dict]:
    """An ``evaluate`` that returns the table's value where simulated and a polynomial fit
    elsewhere; also the fit's residual RMS (deg) on the simulated states and its 5-fold
    cross-validated RMS (on held-out states: the error to expect in the gaps). ``degree``
    defaults to the one (up to ``max_degree``) with the smallest cross-validated error among
    those with at least 2.5 times as many simulated states as coefficients."""
    idx = np.array(np.unravel_index(np.arange(grid.size), grid.shape)).T
    u = idx / (np.array(grid.shape) - 1.0)
    known = ~(np.isnan(static.ravel()) | np.isnan(dynamic.ravel()))
    n_known = int(known.sum())
    y = np.stack([static.ravel()[known], dynamic.ravel()[known]], axis=1)

    def n_coef(d: int) -> int:
        return _features(u[:1], d).shape[1]

    cv: dict[int, float] = {}
    if degree is None:
        for d in range(1, max_degree + 1):
            if n_known >= 2.5 * n_coef(d):
                cv[d] = float(np.sum(_cv_mse(_features(u[known], d), y)))
        degree = min(cv, key=cv.get) if cv else 1
    if n_known < 2 * n_coef(degree):
        raise ValueError(f"the table has {n_known} simulated states; a degree-{degree} fit needs "
                         f"at least {2 * n_coef(degree)}: run the sweep longer "
                         "(python -m agents.pretraining)")
    phi = _features(u, degree)
    pred = phi @ _lsq(phi[known], y)
    cv_mse = _cv_mse(phi[known], y)
    fits, rms = [], {}
    for j, (name, arr) in enumerate((("static", static), ("dynamic", dynamic))):
        rms[f"{name}_rms_deg"] = float(np.sqrt(np.mean((pred[known, j] - y[:, j]) ** 2)))
        rms[f"{name}_cv_rms_deg"] = float(np.sqrt(cv_mse[j]))
        fits.append(np.where(known, arr.ravel(), pred[:, j]).reshape(grid.shape))
    full_s, full_d = fits

    def evaluate(params: dict[str, float]) -> tuple[float, float]:
        k = tuple(int(np.argmin(np.abs(np.asarray(v) - params[n]))) for n, v in
                  zip(grid.names, grid.values, strict=True))
        return float(full_s[k]), float(full_d[k])

    rms["known_states"] = int(known.sum())
    rms["degree"] = degree
    return evaluate, rms


@dataclass
class Pretrained:
    """The outcome of ``pretrain_on_table``: the agent, its episode returns and a summary."""

    agent: MorlA2C
    returns: list[float]
    summary: dict = field(default_factory=dict)


def table_evaluate(path: Path = TABLE_CSV) -> tuple[Evaluate, dict]:
    """The table as an ``evaluate``: exact where simulated, the polynomial fit in the gaps."""
    s, d = load_table(path)
    if not np.isnan(s).any() and not np.isnan(d).any():
        return table_evaluator(s, d), {"known_states": GRID.size, "degree": None}
    return surrogate_evaluator(s, d)


def evaluations_to_hit(agent: MorlA2C, evaluate: Evaluate, target: Target, starts: int = 20,
                       max_evaluations: int = 100, seed: int = 1000) -> list[int]:
    """Distinct states evaluated until both angles are in tolerance, per random start, without
    learning (the agent is copied); ``max_evaluations + 1`` for a start that never got there."""
    out = []
    for k in range(starts):
        res = calibrate(copy.deepcopy(agent), evaluate, target, max_evaluations, seed=seed + k, learn=False)
        out.append(res.evaluations if res.success else max_evaluations + 1)
    return out


def pretrain_on_table(target: Target | str, path: Path = TABLE_CSV, episodes: int = 200, max_steps: int = 100,
                      seed: int = 0, jitter_deg: float = 3.0, png: Path | None = None,
                      progress: bool = True, check_starts: int = 20) -> Pretrained:
    """Pre-train MORL-A2C on the proxy table (5.3.2) with a target (a Table 5.1 material's name or
    a ``Target``); each episode's targets are drawn within +-``jitter_deg``. Writes the reward
    curve to ``png``; the summary has the wall time, the table's coverage and, from
    ``check_starts`` random starts on the table, the evaluations until the target was hit."""
    from tqdm import tqdm

    from agents.calibration_plots import plot_pretraining

    name = target if isinstance(target, str) else "target"
    if isinstance(target, str):
        from dem.calibration_materials import table_5_1

        m = table_5_1(target)
        target = Target(m.static_deg, m.dynamic_deg, m.tolerance_deg)
    evaluate, fit = table_evaluate(path)
    agent = MorlA2C(CalibConfig(seed=seed))
    ev = CachedEvaluator(evaluate, agent.grid)
    rng = np.random.default_rng(seed)
    returns: list[float] = []
    t0 = time.perf_counter()
    for _ in tqdm(range(episodes), desc=f"pre-training ({name})", unit="episode", disable=not progress):
        j = rng.uniform(-jitter_deg, jitter_deg, 2) if jitter_deg > 0 else np.zeros(2)
        t = Target(target.static_deg + j[0], target.dynamic_deg + j[1], target.tolerance_deg,
                   target.w_static, target.w_dynamic)
        returns += run_episodes(agent, ev, t, 1, max_steps, rng).episode_returns
    wall = time.perf_counter() - t0
    table_s = np.array([v[0] for v in ev.cache.values()])
    table_d = np.array([v[1] for v in ev.cache.values()])
    hits_in_table = int(np.sum((np.abs(table_s - target.static_deg) <= target.tolerance_deg)
                               & (np.abs(table_d - target.dynamic_deg) <= target.tolerance_deg)))
    counts = evaluations_to_hit(agent, evaluate, target, check_starts) if check_starts else []
    summary = {"target": asdict(target), "episodes": episodes, "max_steps": max_steps,
               "wall_s": round(wall, 1),
               "table": str(path), **fit, "states_visited": len(ev.cache),
               "visited_states_in_tolerance": hits_in_table,
               "mean_return_first_20": float(np.mean(returns[:20])),
               "mean_return_last_20": float(np.mean(returns[-20:])),
               "evaluations_to_hit": counts,
               "median_evaluations_to_hit": float(np.median(counts)) if counts else None}
    if png is not None:
        Path(png).parent.mkdir(parents=True, exist_ok=True)
        plot_pretraining(returns, Path(png), name)
        summary["png"] = str(png)
    return Pretrained(agent, returns, summary)


def table_trends(path: Path = TABLE_CSV, grid: Grid = GRID) -> dict[str, dict[str, list[float]]]:
    """Per parameter: the median static and dynamic angle (deg) of the simulated states at each of
    its grid values (the others varying over the grid): how the proxy responds on average."""
    s, d = load_table(path, grid)
    out = {}
    for axis, (name, values) in enumerate(zip(grid.names, grid.values, strict=True)):
        med_s, med_d = [], []
        for k in range(len(values)):
            sl = np.take(s, k, axis=axis)
            dl = np.take(d, k, axis=axis)
            med_s.append(round(float(np.nanmedian(sl)), 2) if np.any(~np.isnan(sl)) else float("nan"))
            med_d.append(round(float(np.nanmedian(dl)), 2) if np.any(~np.isnan(dl)) else float("nan"))
        out[name] = {"values": list(values), "static_median_deg": med_s, "dynamic_median_deg": med_d}
    return out


def plot_table(path: Path = TABLE_CSV, png: Path = DATA / "pretraining_proxy_trends.png") -> dict:
    """Four panels, one per parameter: median angles over the rest of the grid; returns the trends."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = table_trends(path)
    n = len(done_indices(path))
    fig, axes = plt.subplots(1, 4, figsize=(13, 3.4), sharey=True)
    for ax, (name, t) in zip(axes, tr.items(), strict=True):
        ax.plot(t["values"], t["static_median_deg"], "o-", label="static")
        ax.plot(t["values"], t["dynamic_median_deg"], "s-", label="dynamic")
        ax.set_xlabel(name)
    axes[0].set_ylabel("median angle over the grid (deg)")
    axes[0].legend()
    fig.suptitle(f"proxy table: {n} of {GRID.size} states")
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return tr


def main() -> None:
    ap = argparse.ArgumentParser(description="Resumable sweep of the proxy material over Table 5.2's grid")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--limit", type=int, default=None, help="stop after this many new states")
    ap.add_argument("--out", type=Path, default=TABLE_CSV)
    ap.add_argument("--log", type=Path, default=None, help="append a progress line every 100 states here")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar (background runs)")
    ap.add_argument("--pretrain", metavar="MATERIAL", default=None,
                    help="instead of sweeping: pre-train MORL-A2C on the table with this Table 5.1 "
                         "material's targets (plastic_granulate, wood_pellets, wet_sand)")
    ap.add_argument("--episodes", type=int, default=200, help="pre-training episodes (5.3.2: 200)")
    ap.add_argument("--png", type=Path, default=None,
                    help="reward curve (default results/pretraining_<material>.png)")
    ap.add_argument("--plot", action="store_true",
                    help="instead of sweeping: plot the trends to agents/data/pretraining_proxy_trends.png")
    args = ap.parse_args()
    if args.plot:
        print(json.dumps(plot_table(args.out), indent=1))
        return
    if args.pretrain:
        png = args.png or Path(f"results/pretraining_{args.pretrain}.png")
        res = pretrain_on_table(args.pretrain, args.out, args.episodes, png=png,
                                progress=not args.no_progress)
        print(json.dumps(res.summary, indent=1))
        return
    import signal

    import numba

    def stop(signum, frame):  # noqa: ARG001
        raise SystemExit(f"stopped by signal {signum}")  # the sweep's finally records the run

    signal.signal(signal.SIGTERM, stop)
    # one force buffer per thread: the summation order, hence the chaotic details of every run,
    # depend on the thread count; the table's rows and cached starts were made with one
    numba.set_num_threads(1)
    sweep(args.out, args.processes, args.limit, progress=not args.no_progress, log=args.log)


if __name__ == "__main__":
    main()

