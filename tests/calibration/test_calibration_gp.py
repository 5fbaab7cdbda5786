"""The marginal-likelihood GP of the live-data emulator (agents.calibration_gp)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.calibration_gp import GPFit, fit_gp


def _data(n: int = 60, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, 1.0, (n, 2))
    return x, 20.0 * np.sin(3.0 * x[:, 0]) + 30.0 + rng.normal(0.0, 0.5, n)


def test_ard_lengths_find_the_axis_that_matters():
    """The response varies along axis 0 only: the fitted length of axis 1 is several times longer."""
    x, y = _data()
    fit = fit_gp(x, y, noise_sd=0.5, restarts=2, iterations=200)
    assert fit.lengths[1] > 3.0 * fit.lengths[0], fit.lengths
    assert 0.1 < fit.lengths[0] < 1.5
    mean, _ = fit.predict(np.array([[0.5, 0.2], [0.5, 0.9]]))
    assert mean == pytest.approx(20.0 * np.sin(1.5) + 30.0, abs=1.0)


def test_leave_one_out_closed_form_equals_refitting_without_the_point():
    x, y = _data(30, 1)
    fit = fit_gp(x, y, noise_sd=0.5, restarts=1, iterations=100)
    loo_mean, loo_sd = fit.loo()
    for i in (0, 7, 29):
        keep = np.arange(len(x)) != i
        sub = GPFit(x[keep], y[keep], fit.c, fit.s, fit.lengths, fit.noise, fit.lml)
        m, sd = sub.predict(x[i:i + 1])
        assert loo_mean[i] == pytest.approx(m[0], abs=1e-6)
        assert loo_sd[i] == pytest.approx(np.hypot(sd[0], fit.noise), rel=1e-6)


def test_marginal_likelihood_prefers_the_true_noise_when_fitted():
    x, y = _data(80, 2)
    fit = fit_gp(x, y, noise_sd=3.0, fit_noise=True, restarts=2, iterations=300)
    assert 0.3 < fit.noise < 1.0, fit.noise  # the data's noise is 0.5 deg; started from 3


def test_posterior_samples_follow_the_data_and_spread_like_the_posterior():
    x, y = _data(25, 3)
    fit = fit_gp(x, y, noise_sd=0.5, restarts=1, iterations=100)
    far = np.array([[0.5, 3.0]])  # far outside the data along axis 1: the prior's spread
    near = x[:1]
    draws = np.array([[fit.sample(np.vstack([near, far]), np.random.default_rng(k), features=1000)]
                      for k in range(200)])[:, 0, :]
    m, sd = fit.predict(np.vstack([near, far]))
    assert np.mean(draws[:, 0]) == pytest.approx(m[0], abs=3 * sd[0] / np.sqrt(200) + 0.05)
    assert np.std(draws[:, 0]) == pytest.approx(sd[0], rel=0.35)
    assert np.std(draws[:, 1]) == pytest.approx(sd[1], rel=0.25)
