"""The pre-training table (agents.pretraining): order, resume, loading, polynomial fill of gaps."""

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
            w.writerow([int(k), *p.values(), s, d, 1.0])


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
