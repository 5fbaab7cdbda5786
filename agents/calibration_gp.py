"""A Gaussian process over the calibration grid with hyperparameters by marginal likelihood.

The Cholesky algebra here (``cholesky_solve``, ``explained_variance``, ``log_evidence``) also serves
the fixed-hyperparameter GP of agents.calibration_model.ResponseModel. Used by the live-data
emulator (benchmarks/calibration_emulator.py --mode live-gp): one GP per
angle, y = c + f(u) + noise, f ~ GP(0, s^2 exp(-0.5 sum_j ((u_j - u'_j) / l_j)^2)) on the grid
normalised to [0, 1] per axis (ARD: one length l_j per parameter). The constant c is the GLS
estimate, s and the l_j maximise the log marginal likelihood (Adam on their logs, analytic
gradient, a few restarts); the noise sd is fixed to the measured scatter between fills unless
``fit_noise``. Leave-one-out predictions are the closed form of Rasmussen and Williams (eq. 5.12),
posterior samples over the whole grid use random Fourier features with pathwise conditioning
(Wilson et al. 2020), so a sample keeps the GP's roughness between the data instead of its mean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def chol_solve(chol: np.ndarray, y: np.ndarray) -> np.ndarray:
    """K^-1 y from the Cholesky factor L of K (two triangular solves)."""
    return np.linalg.solve(chol.T, np.linalg.solve(chol, y))


def cholesky_solve(k: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(L, K^-1 y) of a data covariance K (noise on its diagonal) and data y (n or n x outputs)."""
    chol = np.linalg.cholesky(k)
    return chol, chol_solve(chol, y)


def explained_variance(chol: np.ndarray, k_cross: np.ndarray) -> np.ndarray:
    """k*^T K^-1 k* per prediction point (``k_cross``: points x data): prior minus posterior variance."""
    v = np.linalg.solve(chol, k_cross.T)
    return np.sum(v * v, axis=0)


def log_evidence(chol: np.ndarray, y: np.ndarray) -> float:
    """Log marginal likelihood of data y (n, or n x outputs sharing K) under N(0, K = L L^T)."""
    z = np.linalg.solve(chol, y)
    outputs = 1 if y.ndim == 1 else y.shape[1]
    return float(-0.5 * np.sum(z * z) - outputs * np.sum(np.log(np.diag(chol)))
                 - 0.5 * len(y) * outputs * math.log(2.0 * math.pi))


@dataclass
class GPFit:
    """One fitted GP (angles in deg, inputs in [0, 1]^d)."""

    x: np.ndarray
    y: np.ndarray
    c: float
    """Constant mean (deg)."""
    s: float
    """Signal sd (deg)."""
    lengths: np.ndarray
    """ARD length scales (fraction of each axis)."""
    noise: float
    """Noise sd (deg): one reading's scatter between fills."""
    lml: float
    """Log marginal likelihood at the optimum."""

    def kernel(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d2 = np.sum(((a[:, None, :] - b[None, :, :]) / self.lengths) ** 2, axis=2)
        return self.s ** 2 * np.exp(-0.5 * d2)

    def _solve(self) -> tuple[np.ndarray, np.ndarray]:
        return cholesky_solve(self.kernel(self.x, self.x) + self.noise ** 2 * np.eye(len(self.x)),
                              self.y - self.c)

    def predict(self, u: np.ndarray, chunk: int = 4096) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and sd of f + c (no noise) at the points ``u``."""
        chol, alpha = self._solve()
        mean, sd = np.empty(len(u)), np.empty(len(u))
        for i in range(0, len(u), chunk):
            ks = self.kernel(u[i:i + chunk], self.x)
            mean[i:i + chunk] = self.c + ks @ alpha
            sd[i:i + chunk] = np.sqrt(np.maximum(self.s ** 2 - explained_variance(chol, ks), 0.0))
        return mean, sd

    def loo(self) -> tuple[np.ndarray, np.ndarray]:
        """Leave-one-out predictive mean and sd (noise included) at every data point."""
        k = self.kernel(self.x, self.x) + self.noise ** 2 * np.eye(len(self.x))
        kinv = np.linalg.inv(k)
        d = np.diag(kinv)
        return self.y - (kinv @ (self.y - self.c)) / d, np.sqrt(1.0 / d)

    def sample(self, u: np.ndarray, rng: np.random.Generator, features: int = 2000,
               chunk: int = 2048) -> np.ndarray:
        """One posterior sample of f + c at ``u`` (pathwise: prior sample by random Fourier features,
        corrected by the data; no reading noise added)."""
        dim = self.x.shape[1]
        omega = rng.normal(size=(dim, features)) / self.lengths[:, None]
        phase = rng.uniform(0.0, 2.0 * math.pi, features)
        w = rng.normal(size=features)
        scale = self.s * math.sqrt(2.0 / features)

        def prior(z: np.ndarray) -> np.ndarray:
            return scale * np.cos(z @ omega + phase) @ w

        chol, _ = self._solve()
        eps = rng.normal(0.0, self.noise, len(self.x))
        r = self.y - self.c - prior(self.x) - eps
        beta = chol_solve(chol, r)
        out = np.empty(len(u))
        for i in range(0, len(u), chunk):
            z = u[i:i + chunk]
            out[i:i + chunk] = self.c + prior(z) + self.kernel(z, self.x) @ beta
        return out


def _lml_grad(x: np.ndarray, y: np.ndarray, log_s: float, log_l: np.ndarray, log_n: float,
              fit_noise: bool) -> tuple[float, float, np.ndarray, float, float]:
    """(lml, d/dlog s, d/dlog l, d/dlog noise, GLS constant) of the GP at these hyperparameters."""
    n = len(x)
    s2, lengths, n2 = math.exp(2 * log_s), np.exp(log_l), math.exp(2 * log_n)
    diff2 = ((x[:, None, :] - x[None, :, :]) / lengths) ** 2
    r = np.exp(-0.5 * diff2.sum(axis=2))
    k = s2 * r + n2 * np.eye(n)
    chol = np.linalg.cholesky(k)
    kinv = np.linalg.solve(chol.T, np.linalg.solve(chol, np.eye(n)))
    one = np.ones(n)
    c = float(one @ kinv @ y / (one @ kinv @ one))
    alpha = kinv @ (y - c)
    lml = -0.5 * (y - c) @ alpha - np.sum(np.log(np.diag(chol))) - 0.5 * n * math.log(2 * math.pi)
    m = np.outer(alpha, alpha) - kinv
    g_s = 0.5 * np.sum(m * (2 * s2 * r))
    g_l = np.array([0.5 * np.sum(m * (s2 * r * diff2[:, :, j])) for j in range(x.shape[1])])
    g_n = 0.5 * np.trace(m) * 2 * n2 if fit_noise else 0.0
    return float(lml), float(g_s), g_l, float(g_n), c


def fit_gp(x: np.ndarray, y: np.ndarray, noise_sd: float, fit_noise: bool = False, restarts: int = 4,
           iterations: int = 400, seed: int = 0) -> GPFit:
    """Maximise the log marginal likelihood over log s and the log lengths (and log noise if asked)."""
    rng = np.random.default_rng(seed)
    dim = x.shape[1]
    best: GPFit | None = None
    for k in range(restarts):
        theta = np.concatenate([[math.log(max(np.std(y), 1e-3))],
                                np.log(rng.uniform(0.1, 0.6, dim)) if k else np.log(np.full(dim, 0.3)),
                                [math.log(noise_sd)]])
        mom, vel = np.zeros_like(theta), np.zeros_like(theta)
        lr = 0.05
        for t in range(1, iterations + 1):
            lml, g_s, g_l, g_n, c = _lml_grad(x, y, theta[0], theta[1:1 + dim], theta[-1], fit_noise)
            g = -np.concatenate([[g_s], g_l, [g_n]])  # minimise -lml
            mom = 0.9 * mom + 0.1 * g
            vel = 0.999 * vel + 0.001 * g * g
            theta -= lr * (mom / (1 - 0.9 ** t)) / (np.sqrt(vel / (1 - 0.999 ** t)) + 1e-8)
            theta[1:1 + dim] = np.clip(theta[1:1 + dim], math.log(0.02), math.log(20.0))
        lml, *_, c = _lml_grad(x, y, theta[0], theta[1:1 + dim], theta[-1], fit_noise)
        fit = GPFit(x, y, c, math.exp(theta[0]), np.exp(theta[1:1 + dim]), math.exp(theta[-1]), lml)
        if best is None or fit.lml > best.lml:
            best = fit
    assert best is not None
    return best
