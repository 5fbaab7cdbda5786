"""The pre-training table (agents.pretraining): the proxy's response, order, resume, provenance,
loading, polynomial fill of gaps, pre-training on a slice."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from calibration.surfaces import surface

from agents.calibration import GRID, Target
from agents.pretraining import (
    COLUMNS,
    TABLE_CSV,
    done_indices,
    load_table,
    pretrain_on_table,
    surrogate_evaluator,
    sweep,
    sweep_order,
)


def _write(path, flats):
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for k in flats:
            p = GRID.params(GRID.unflat(int(k)))
            s, d = surface(p)
            w.writerow([int(k), *p.values(), s, d, 1.0, 1.0])


def test_sweep_order_is_a_fixed_permutation_of_the_grid():
    a, b = sweep_order(), sweep_order()
    assert np.array_equal(a, b) and len(a) == GRID.size == 10648
    assert np.array_equal(np.sort(a), np.arange(GRID.size))


def test_resume_sees_what_is_done_and_the_table_has_nans_elsewhere(tmp_path):
    path = tmp_path / "t.csv"
    flats = sweep_order()[:300]
    _write(path, flats)
    assert done_indices(path) == {int(k) for k in flats}
    s, d = load_table(path)
    assert s.shape == GRID.shape and np.isnan(s).sum() == GRID.size - 300
    with open(path, "a") as fh:  # a row being written (or cut by a crash) is not read
        fh.write(f"{int(sweep_order()[300])},0.5,0.")
    assert len(done_indices(path)) == 300 and np.isnan(load_table(path)[0]).sum() == GRID.size - 300
    k = GRID.unflat(int(flats[7]))
    assert (s[k], d[k]) == pytest.approx(surface(GRID.params(k)))


def test_surrogate_fills_gaps_close_to_the_truth(tmp_path):
    path = tmp_path / "t.csv"
    _write(path, sweep_order()[:400])
    ev, fit = surrogate_evaluator(*load_table(path))
    assert fit["degree"] >= 3 and fit["known_states"] == 400  # chosen by cross-validation
    assert fit["static_cv_rms_deg"] < 2.0 and fit["dynamic_cv_rms_deg"] < 2.0
    rng = np.random.default_rng(3)
    err = []
    for _ in range(200):
        p = GRID.params(GRID.random(rng))
        err.append(np.subtract(ev(p), surface(p)))
    rms = np.sqrt(np.mean(np.square(err), axis=0))
    assert np.all(rms < 2.0), rms  # deg, on a surface spanning ~40 deg


def test_surrogate_refuses_a_nearly_empty_table(tmp_path):
    path = tmp_path / "t.csv"
    _write(path, sweep_order()[:5])
    with pytest.raises(ValueError, match="run the sweep longer"):
        surrogate_evaluator(*load_table(path))
    with pytest.raises(FileNotFoundError, match="agents.pretraining"):
        load_table(tmp_path / "missing.csv")


@pytest.fixture(scope="module")
def proxy_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("proxy_cache")


def test_proxy_angles_rise_with_friction_rolling_friction_and_cohesion(proxy_cache):
    """Four states of the real proxy scenes (the table's): the angles respond as a material's do."""
    from dem.scenes.proxy import proxy_scenes

    static, drum = proxy_scenes(proxy_cache)

    def angles(cof, corf, coh):
        p = {"cof": cof, "cor": 0.5, "corf": corf, "cohesion_j_m3": coh}
        return static.evaluate(p), drum.evaluate(p)

    low, mid, high = angles(0.1, 0.1, 0.0), angles(0.5, 0.3, 0.0), angles(0.9, 0.9, 0.0)
    sticky = angles(0.5, 0.3, 8e4)
    assert low[0] + 5 < mid[0] < high[0] + 3, (low, mid, high)  # static, deg
    assert low[1] + 5 < mid[1] < high[1] - 3, (low, mid, high)  # dynamic, deg
    assert sticky[0] > mid[0] + 20, (mid, sticky)  # a cohesive bed stands steep
    assert low[0] > 0.0 and 0.0 < low[1] < 90.0


def test_sweep_appends_resumes_and_keeps_its_provenance(tmp_path, proxy_cache):
    path = tmp_path / "table.csv"
    assert sweep(path, processes=1, limit=2, progress=False, cache_dir=proxy_cache) == 2
    with open(path, "a") as fh:
        fh.write("5,0.0,0.1,0.")  # a run cut mid-row
    assert sweep(path, processes=1, limit=1, progress=False, cache_dir=proxy_cache) == 1
    assert len(path.read_text().splitlines()) == 4  # header and three whole rows
    assert done_indices(path) == {int(k) for k in sweep_order()[:3]}  # the fixed order, no repeats
    meta = json.loads(path.with_suffix(".json").read_text())
    assert [r["states_added"] for r in meta["runs"]] == [2, 1] and meta["states_total"] == 3
    assert meta["static_scene"]["particles"] > 100 and meta["dynamic_scene"]["particles"] > 100
    assert 0 < meta["material"]["dt_s"] < 1e-3 and len(meta["runs"][0]["code_version"]) >= 7
    s, d = load_table(path)
    assert np.sum(~np.isnan(s)) == 3 and np.all((s[~np.isnan(s)] > 0) & (d[~np.isnan(d)] > 0))
    # a table made by another proxy is not extended
    meta["material"]["youngs_pa"] = 1e9
    path.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="different proxy"):
        sweep(path, processes=1, limit=1, progress=False, cache_dir=proxy_cache)


def test_pretraining_on_a_slice_learns_the_way_to_the_target(tmp_path):
    """300 states of a smooth synthetic table: pre-training shortens the way to a target."""
    path = tmp_path / "t.csv"
    _write(path, sweep_order()[:300])
    target = Target(*surface(GRID.params((5, 3, 5, 2))), 1.0)
    fresh = pretrain_on_table(target, path, episodes=1, png=None, progress=False, check_starts=12)
    res = pretrain_on_table(target, path, episodes=800, png=tmp_path / "curve.png", progress=False,
                            check_starts=12)
    s = res.summary
    assert len(res.returns) == 800 and s["known_states"] == 300 and s["visited_states_in_tolerance"] > 0
    assert s["mean_return_last_20"] > s["mean_return_first_20"] + 3
    assert s["median_evaluations_to_hit"] < 0.5 * fresh.summary["median_evaluations_to_hit"], fresh.summary
    assert (tmp_path / "curve.png").stat().st_size > 10_000


def test_pretraining_runs_on_a_slice_of_the_committed_proxy_table(tmp_path):
    """The first 300 rows of agents/data/pretraining_proxy.csv (real proxy data): the gaps are
    filled by the fit, a Table 5.1 material's targets are used, the curve is drawn."""
    with open(TABLE_CSV, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == COLUMNS and len(rows) > 300
    path = tmp_path / "slice.csv"
    with open(path, "w", newline="") as fh:
        csv.writer(fh).writerows(rows[:301])
    res = pretrain_on_table("plastic_granulate", path, episodes=200, png=tmp_path / "pre.png", progress=False,
                            check_starts=0)
    s = res.summary
    assert s["known_states"] == 300 and s["target"]["static_deg"] == 25.7 and len(res.returns) == 200
    assert s["static_rms_deg"] < 15 and s["dynamic_rms_deg"] < 10  # the fit follows the data, deg
    assert (tmp_path / "pre.png").stat().st_size > 10_000
