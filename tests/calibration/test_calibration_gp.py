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


def test_the_shared_cholesky_algebra_matches_the_textbook_formulas():
    """log N(y; 0, K), K^-1 y and k*^T K^-1 k* as ResponseModel and GPFit both use them."""
    import math

    from agents.calibration_gp import cholesky_solve, explained_variance, log_evidence

    rng = np.random.default_rng(5)
    a = rng.normal(size=(12, 12))
    k = a @ a.T + 12.0 * np.eye(12)
    y = rng.normal(size=(12, 2))
    chol, alpha = cholesky_solve(k, y)
    assert np.allclose(k @ alpha, y, atol=1e-10)
    sign, logdet = np.linalg.slogdet(k)
    direct = sum(-0.5 * y[:, j] @ np.linalg.solve(k, y[:, j]) - 0.5 * logdet - 6.0 * math.log(2 * math.pi)
                 for j in range(2))
    assert sign > 0 and log_evidence(chol, y) == pytest.approx(direct, rel=1e-12)
    assert log_evidence(chol, y[:, 0]) == pytest.approx(
        -0.5 * y[:, 0] @ np.linalg.solve(k, y[:, 0]) - 0.5 * logdet - 6.0 * math.log(2 * math.pi), rel=1e-12)
    ks = rng.normal(size=(5, 12))
    assert np.allclose(explained_variance(chol, ks), np.einsum("ij,ij->i", ks, np.linalg.solve(k, ks.T).T))
