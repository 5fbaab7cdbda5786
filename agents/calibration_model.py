"""MORL-A2C with a learnt response model: the agent plans in the model, the DEM checks its proposals.

Why (measured, docs/calibration.md): with the reference's procedure (5.3.1) every action moves one
parameter one grid step and every new state is a DEM evaluation. From a uniformly random start the
states in tolerance of plastic granulate found so far lie 13 grid steps away in the median, so even
an agent that always stepped the right way would need 14 evaluations in the median (the reference
needed 13 in its one run). The issue asks for at most 10. So here the agent still acts one grid step
at a time, but in a MODEL of the material, and only the states it proposes are simulated:

    model(s) = proxy(s) + GP(s)

- ``proxy``: the pre-training table (5.3.2), smoothed by a least-squares polynomial (the raw proxy's
  static angle jumps 10-20 deg between neighbouring states; the fit keeps its trends);
- ``GP``: a Gaussian process on the residuals live - proxy of the states this run has simulated
  (Dyna-style: real experience corrects the model); with no data it is a zero mean of known spread.

Each iteration: (1) re-train the agent for a few episodes in the current model (the reference's
re-training, on the model instead of on the DEM); (2) roll the agent's stochastic policy out in the
model from the current state; (3) of the states the rollouts visit and the DEM has not, simulate the
one most likely to be in tolerance under the model's predictive distribution; (4) add it to the GP.
The evaluation count is the number of distinct states simulated, as for every other method.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from agents.calibration import (
    GRID,
    CachedEvaluator,
    CalibResult,
    Evaluate,
    Grid,
    MorlA2C,
    Step,
    Target,
    reward,
    run_episodes,
    table_evaluator,
)


@dataclass
class PlanConfig:
    """Settings of the model-based calibration (defaults chosen a priori, see the module doc)."""

    length_scale: float = 0.3
    """GP length scale on the grid normalised to [0, 1] per axis (3 steps of COF, CORF, cohesion)."""
    residual_sd_deg: float = 6.0
    """Prior spread of the proxy's error (deg): session 3 measured 8 (static) and 6 (dynamic)."""
    noise_sd_deg: float = 1.5
    """Scatter of one live reading between fills (deg): measured 1.75 static, 1.04 dynamic."""
    rollouts: int = 24
    """Policy rollouts in the model per iteration."""
    horizon: int = 40
    """Steps per rollout."""
    random_rollouts: int = 24
    """Further rollouts from random states (the policy then searches the whole model, not only the
    neighbourhood of the current state)."""
    retrain_episodes: int = 20
    """Episodes of re-training in the model per iteration (random starts, at most 40 steps)."""
    polynomial_degree: int | None = None
    """Degree of the proxy's smoothing fit; None: chosen by cross-validation."""
    linear_sd_deg: float = 4.0
    """Prior spread (deg per unit feature) of a GLOBAL linear correction in the proxy's angles and the
    parameters (a material whose response is a scaled, tilted proxy is learnt from a few states; the
    RBF part only learns near the simulated ones). 0: RBF only."""


def smooth_table(static: np.ndarray, dynamic: np.ndarray, grid: Grid = GRID,
                 degree: int | None = None) -> tuple[np.ndarray, np.ndarray, dict]:
    """The polynomial least-squares fit of a complete table, everywhere (also where simulated)."""
    from agents.pretraining import _cv_mse, _features, _lsq

    idx = np.array(np.unravel_index(np.arange(grid.size), grid.shape)).T
    u = idx / (np.array(grid.shape) - 1.0)
    y = np.stack([static.ravel(), dynamic.ravel()], axis=1)
    if np.isnan(y).any():
        raise ValueError("smooth_table needs a complete table (no NaN): finish the sweep first")
    cv: dict[int, float] = {}
    if degree is None:
        for d in range(1, 6):
            cv[d] = float(np.sum(_cv_mse(_features(u, d), y)))
        degree = min(cv, key=cv.get)
    phi = _features(u, degree)
    pred = phi @ _lsq(phi, y)
    rms = np.sqrt(np.mean((pred - y) ** 2, axis=0))
    info = {"degree": degree, "static_rms_deg": float(rms[0]), "dynamic_rms_deg": float(rms[1])}
    return pred[:, 0].reshape(grid.shape), pred[:, 1].reshape(grid.shape), info


class ResponseModel:
    """Predicted angles of the material over the whole grid: prior arrays plus a GP on residuals."""

    def __init__(self, prior_static: np.ndarray, prior_dynamic: np.ndarray, cfg: PlanConfig | None = None,
                 grid: Grid = GRID):
        self.cfg, self.grid = cfg or PlanConfig(), grid
        self.prior = np.stack([prior_static.ravel(), prior_dynamic.ravel()], axis=1)
        idx = np.array(np.unravel_index(np.arange(grid.size), grid.shape)).T
        self.u = idx / (np.array(grid.shape) - 1.0)
        # features of the linear correction: 1, both proxy angles (per 10 deg), the four parameters
        self.phi = np.column_stack([np.ones(grid.size), (self.prior - 30.0) / 10.0, self.u - 0.5])
        self.flats: list[int] = []
        self.values: list[tuple[float, float]] = []
        self.mean = self.prior.copy()
        self.sd = np.sqrt(self.cfg.residual_sd_deg ** 2 + self.cfg.noise_sd_deg ** 2
                          + self.cfg.linear_sd_deg ** 2 * np.sum(self.phi ** 2, axis=1))

    def _kernel(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Covariance of the residuals between flat states ``a`` and ``b`` (index arrays)."""
        d2 = np.sum((self.u[a][:, None, :] - self.u[b][None, :, :]) ** 2, axis=2)
        rbf = self.cfg.residual_sd_deg ** 2 * np.exp(-0.5 * d2 / self.cfg.length_scale ** 2)
        return rbf + self.cfg.linear_sd_deg ** 2 * (self.phi[a] @ self.phi[b].T)

    def add(self, idx, angles: tuple[float, float]) -> None:
        """Condition the model on one simulated state (``idx``: grid index tuple; angles in deg)."""
        self.flats.append(self.grid.flat(idx))
        self.values.append((float(angles[0]), float(angles[1])))
        x = np.array(self.flats)
        resid = np.array(self.values) - self.prior[self.flats]
        k = self._kernel(x, x) + self.cfg.noise_sd_deg ** 2 * np.eye(len(x))
        ks = self._kernel(np.arange(self.grid.size), x)
        chol = np.linalg.cholesky(k)
        alpha = np.linalg.solve(chol.T, np.linalg.solve(chol, resid))
        self.mean = self.prior + ks @ alpha
        v = np.linalg.solve(chol, ks.T)
        prior_var = (self.cfg.residual_sd_deg ** 2
                     + self.cfg.linear_sd_deg ** 2 * np.sum(self.phi ** 2, axis=1))
        var_f = np.maximum(prior_var - np.sum(v * v, axis=0), 0.0)
        self.sd = np.sqrt(var_f + self.cfg.noise_sd_deg ** 2)

    def hit_probability(self, target: Target) -> np.ndarray:
        """P(both readings within tolerance) per flat state, under the predictive normals."""
        def p_in(mu: np.ndarray, t: float) -> np.ndarray:
            z_hi = (t + target.tolerance_deg - mu) / (self.sd * math.sqrt(2.0))
            z_lo = (t - target.tolerance_deg - mu) / (self.sd * math.sqrt(2.0))
            return 0.5 * (_erf(z_hi) - _erf(z_lo))

        return p_in(self.mean[:, 0], target.static_deg) * p_in(self.mean[:, 1], target.dynamic_deg)

    def evaluator(self) -> Evaluate:
        """The model's mean as an ``Evaluate`` (for re-training and rollouts)."""
        return table_evaluator(self.mean[:, 0].reshape(self.grid.shape),
                               self.mean[:, 1].reshape(self.grid.shape), self.grid)


_erf = np.vectorize(math.erf, otypes=[float])


def _rollout_states(agent: MorlA2C, model: ResponseModel, start, target: Target, cfg: PlanConfig,
                    rng: np.random.Generator) -> set[int]:
    """Flat indices of the states the agent's stochastic policy visits in the model's mean."""
    mean = model.mean
    seen: set[int] = set()
    starts = [tuple(start)] * cfg.rollouts + [agent.grid.random(rng) for _ in range(cfg.random_rollouts)]
    for s0 in starts:
        idx = s0
        for _ in range(cfg.horizon):
            k = agent.grid.flat(idx)
            angles = (mean[k, 0], mean[k, 1])
            if target.hit(*angles):
                break
            obs = agent.observe(idx, angles, target)
            p = agent.probs(obs)
            valid = agent.valid_actions(idx)
            p = np.where(valid, p, 0.0)
            p = p / p.sum() if p.sum() > 0 else valid / valid.sum()
            idx = agent.grid.step(idx, int(rng.choice(len(p), p=p)))
            seen.add(agent.grid.flat(idx))
    return seen


def calibrate_planned(agent: MorlA2C, evaluate: Evaluate, target: Target,
                      prior: tuple[np.ndarray, np.ndarray], max_evaluations: int = 100,
                      restart_after: int = 30, seed: int = 0,
                      cfg: PlanConfig | None = None, on_step: Callable[[Step], None] | None = None,
                      learn: bool = True) -> CalibResult:
    """Model-based re-training against ``evaluate`` (live DEM) until both angles are in tolerance.

    ``prior``: the (static, dynamic) arrays the model starts from (``smooth_table`` of the proxy).
    ``restart_after``: evaluations of one start without success before a fresh random start (5.4:
    30); the model keeps what it learnt (it is the material's, not the start's)."""
    cfg = cfg or PlanConfig()
    rng = np.random.default_rng(seed)
    ev = CachedEvaluator(evaluate, agent.grid)
    model = ResponseModel(*prior, cfg, agent.grid)
    history: list[Step] = []
    it = 0
    while True:
        idx = agent.grid.random(rng)
        since_start = 0
        while True:
            angles, new = ev(idx)
            if new:
                model.add(idx, angles)
            since_start += 1
            history.append(Step(it, agent.grid.params(idx), *angles, reward(*angles, target), ev.calls, new))
            if on_step:
                on_step(history[-1])
            if target.hit(*angles):
                return CalibResult(True, agent.grid.params(idx), angles, ev.calls, it, history)
            if ev.calls >= max_evaluations:
                return CalibResult(False, None, None, ev.calls, it, history)
            if since_start >= restart_after:
                break
            it += 1
            if learn and cfg.retrain_episodes:
                run_episodes(agent, CachedEvaluator(model.evaluator(), agent.grid), target,
                             cfg.retrain_episodes, 40, rng)
            idx = _propose(agent, model, idx, target, cfg, rng, set(ev.cache))


def _propose(agent: MorlA2C, model: ResponseModel, idx, target: Target, cfg: PlanConfig,
             rng: np.random.Generator, simulated: set[int]) -> tuple[int, ...]:
    """The unsimulated state the rollouts visit with the highest hit probability (a neighbour of
    ``idx`` by the policy's own choice if the rollouts found nothing new)."""
    cand = _rollout_states(agent, model, idx, target, cfg, rng) - simulated
    if not cand:
        cand = {agent.grid.flat(agent.grid.step(idx, a)) for a in range(2 * len(agent.grid.names))
                if agent.grid.inside(agent.grid.step(idx, a))} - simulated
    if not cand:
        return agent.grid.random(rng)
    cand_list = sorted(cand)
    p = model.hit_probability(target)[cand_list]
    return agent.grid.unflat(cand_list[int(np.argmax(p))])
