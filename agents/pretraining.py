"""The pre-training look-up table (reference 5.3.2): a proxy material over the whole grid of Table 5.2.

``sweep`` simulates both scenes (lifting cylinder, rotating drum) of the cheap proxy material
for every one of the 10,648 states, in parallel processes, appending one CSV row per state to
``agents/data/pretraining_proxy.csv``; a sidecar ``.json`` holds the provenance (scenes,
resolution, time step, code version). It resumes where it stopped (states already in the file
are skipped) and visits the states in a fixed random order, so a partial table is a uniform
sample of the grid. ``load_table`` reads it back as two arrays (NaN where not yet simulated);
``surrogate_evaluator`` fills the gaps by a least-squares polynomial in the four parameters (the
reference's remark that a function approximator may stand in for the table).

Run:  nice -n 10 python -m agents.pretraining --processes 2
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import subprocess
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from agents.calibration import GRID, Evaluate, Grid

DATA = Path(__file__).parent / "data"
TABLE_CSV = DATA / "pretraining_proxy.csv"
COLUMNS = ["flat", "cof", "cor", "corf", "cohesion_j_m3", "static_deg", "dynamic_deg", "wall_s"]


def proxy_scenes(cache_dir: Path | None = None):
    """The proxy's two scenes: 6 mm spheres, a smaller cylinder lifted faster, a short drum."""
    from dem.calibration_materials import PROXY
    from dem.scenes.lifting_cylinder import CACHE_DIR, LiftingCylinder, LiftingCylinderConfig
    from dem.scenes.rotating_drum import RotatingDrum, RotatingDrumConfig

    cd = cache_dir or CACHE_DIR
    static = LiftingCylinder(PROXY, LiftingCylinderConfig(diameter_m=0.08, fill_height_m=0.06,
                                                          lift_speed_m_s=0.06, dt_s=8e-5, fill_settle_s=0.6,
                                                          settle_s=0.3), cd)
    drum = RotatingDrum(PROXY, RotatingDrumConfig(length_m=0.048, dt_s=8e-5, spin_up_s=1.0, snapshots=3),
                        cd)
    return static, drum


def provenance() -> dict:
    static, drum = proxy_scenes()
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).parent, check=False).stdout.strip()
    except OSError:
        commit = "unknown"
    return {"material": static.bulk.provenance(),
            "static_scene": {"scene": "dem.scenes.lifting_cylinder", **asdict(static.cfg)},
            "dynamic_scene": {"scene": "dem.scenes.rotating_drum", **asdict(drum.cfg)},
            "grid": {n: list(v) for n, v in zip(GRID.names, GRID.values, strict=True)},
            "code_version": commit, "columns": COLUMNS}


def sweep_order(grid: Grid = GRID, seed: int = 0) -> np.ndarray:
    """Flat state indices in the fixed random order of the sweep."""
    return np.random.default_rng(seed).permutation(grid.size)


def done_indices(path: Path) -> set[int]:
    if not path.exists():
        return set()
    with open(path, newline="") as fh:
        return {int(row["flat"]) for row in csv.DictReader(fh)}


_SCENES = None


def _evaluate_flat(k: int) -> list:
    """Worker: both angles of grid state ``k`` (scenes built once per process)."""
    global _SCENES
    if _SCENES is None:
        _SCENES = proxy_scenes()
    static, drum = _SCENES
    p = GRID.params(GRID.unflat(k))
    t0 = time.perf_counter()
    s, d = static.evaluate(p), drum.evaluate(p)
    return [k, p["cof"], p["cor"], p["corf"], p["cohesion_j_m3"], round(s, 3), round(d, 3),
            round(time.perf_counter() - t0, 2)]


def sweep(path: Path = TABLE_CSV, processes: int = 2, limit: int | None = None, progress: bool = True) -> int:
    """Simulate the states not yet in ``path`` (at most ``limit``); returns how many were added."""
    import multiprocessing as mp

    from tqdm import tqdm

    path.parent.mkdir(parents=True, exist_ok=True)
    path.with_suffix(".json").write_text(json.dumps(provenance(), indent=1))
    static, drum = proxy_scenes()
    static.fill()  # the checkpoints exist before the workers start (no race to write them)
    drum.fill()
    done = done_indices(path)
    todo = [int(k) for k in sweep_order() if int(k) not in done]
    if limit is not None:
        todo = todo[:limit]
    new_file = not path.exists()
    added = 0
    t0 = time.perf_counter()
    with open(path, "a", newline="") as fh, mp.get_context("fork").Pool(processes) as pool:
        w = csv.writer(fh)
        if new_file:
            w.writerow(COLUMNS)
        bar = tqdm(total=len(todo), desc="proxy sweep", unit="state", disable=not progress)
        for row in pool.imap_unordered(_evaluate_flat, todo):
            w.writerow(row)
            fh.flush()  # a cut run keeps every finished state
            added += 1
            bar.update()
        bar.close()
    dt = time.perf_counter() - t0
    total = len(done) + added
    print(f"proxy sweep: {added} states added in {dt:.0f} s ({added / max(dt, 1e-9) * 3600:.0f} per hour); "
          f"{total} of {GRID.size} in {path}")
    return added


def load_table(path: Path = TABLE_CSV, grid: Grid = GRID) -> tuple[np.ndarray, np.ndarray]:
    """(static, dynamic) arrays of the grid's shape, deg; NaN where the sweep has not been yet."""
    if not path.exists():
        raise FileNotFoundError(f"{path}: no pre-training table; run `python -m agents.pretraining`")
    s = np.full(grid.shape, np.nan)
    d = np.full(grid.shape, np.nan)
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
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


def surrogate_evaluator(static: np.ndarray, dynamic: np.ndarray, grid: Grid = GRID,
                        degree: int | None = None) -> tuple[Evaluate, dict]:
    """An ``evaluate`` that returns the table's value where simulated and a polynomial fit
    elsewhere; also the fit's residual RMS (deg) on the simulated states. ``degree`` defaults
    to the highest (up to 3) with at least twice as many simulated states as coefficients."""
    idx = np.array([grid.unflat(k) for k in range(grid.size)])
    u = idx / (np.array(grid.shape) - 1.0)
    known = ~(np.isnan(static.ravel()) | np.isnan(dynamic.ravel()))
    if degree is None:
        degree = next((d for d in (3, 2, 1) if known.sum() >= 2 * _features(u[:1], d).shape[1]), 1)
    n_feat = _features(u[:1], degree).shape[1]
    if known.sum() < 2 * n_feat:
        raise ValueError(f"the table has {int(known.sum())} simulated states; a degree-{degree} fit needs "
                         f"at least {2 * n_feat}: run the sweep longer (python -m agents.pretraining)")
    phi = _features(u, degree)
    fits, rms = [], {}
    for name, arr in (("static", static), ("dynamic", dynamic)):
        coef, *_ = np.linalg.lstsq(phi[known], arr.ravel()[known], rcond=None)
        pred = phi @ coef
        rms[f"{name}_rms_deg"] = float(np.sqrt(np.mean((pred[known] - arr.ravel()[known]) ** 2)))
        fits.append(np.where(known, arr.ravel(), pred).reshape(grid.shape))
    full_s, full_d = fits

    def evaluate(params: dict[str, float]) -> tuple[float, float]:
        k = tuple(int(np.argmin(np.abs(np.asarray(v) - params[n]))) for n, v in
                  zip(grid.names, grid.values, strict=True))
        return float(full_s[k]), float(full_d[k])

    rms["known_states"] = int(known.sum())
    rms["degree"] = degree
    return evaluate, rms


def main() -> None:
    ap = argparse.ArgumentParser(description="Resumable sweep of the proxy material over Table 5.2's grid")
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--limit", type=int, default=None, help="stop after this many new states")
    ap.add_argument("--out", type=Path, default=TABLE_CSV)
    args = ap.parse_args()
    sweep(args.out, args.processes, args.limit)


if __name__ == "__main__":
    main()

