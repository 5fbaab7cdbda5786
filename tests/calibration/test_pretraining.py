"""The pre-training table (agents.pretraining): the proxy's response, order, resume, provenance,
loading, polynomial fill of gaps, pre-training on a slice."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from calibration.surfaces import surface

from agents.calibration import GRID
from agents.pretraining import COLUMNS, done_indices, load_table, surrogate_evaluator, sweep_order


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
    k = GRID.unflat(int(flats[7]))
    assert (s[k], d[k]) == pytest.approx(surface(GRID.params(k)))


def test_surrogate_fills_gaps_close_to_the_truth(tmp_path):
    path = tmp_path / "t.csv"
    _write(path, sweep_order()[:400])
    ev, fit = surrogate_evaluator(*load_table(path))
    assert fit["degree"] == 3 and fit["known_states"] == 400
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


def test_proxy_angles_rise_with_friction_rolling_friction_and_cohesion(tmp_path):
    """Four states of the real proxy scenes (the table's): the angles respond as a material's do."""
    from dem.scenes.proxy import proxy_scenes

    static, drum = proxy_scenes(tmp_path)

    def angles(cof, corf, coh):
        p = {"cof": cof, "cor": 0.5, "corf": corf, "cohesion_j_m3": coh}
        return static.evaluate(p), drum.evaluate(p)

    low, mid, high = angles(0.1, 0.1, 0.0), angles(0.5, 0.3, 0.0), angles(0.9, 0.9, 0.0)
    sticky = angles(0.5, 0.3, 8e4)
    assert low[0] + 5 < mid[0] < high[0] + 3, (low, mid, high)  # static, deg
    assert low[1] + 5 < mid[1] < high[1] - 3, (low, mid, high)  # dynamic, deg
    assert sticky[0] > mid[0] + 20, (mid, sticky)  # a cohesive bed stands steep
    assert 0.0 < low[0] and 0.0 < low[1] < 90.0
