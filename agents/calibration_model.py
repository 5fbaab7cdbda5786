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
one with the best acquisition score (``PlanConfig.acquisition``; session 4: the most likely to be in
tolerance; session 5's default: the expected improvement of the tolerance-normalised deviation,
under a mixture of the proxy-prior model and a flat-prior one weighted by their evidence, and once
a state within two tolerances is found, among its grid neighbours); (4) add it to the GP.
The evaluation count is the number of distinct states simulated, as for every other method.

What the agent contributes against ``proxy_bo`` (the same model and acquisition over the whole
grid): its rollouts restrict the candidates to states a policy pre-trained on the proxy's trends
reaches from the current state in the model, a trust region shaped by the proxy's directions.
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
from agents.calibration_gp import cholesky_solve, explained_variance, log_evidence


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
    acquisition: str = "ei"
    """Which candidate is simulated (default since session 5: 'ei' with ``trust_prior`` and
    ``refine_within`` 2, the best of the acquisitions on the live-data emulator, docs/calibration.md
    S5): 'hit' (the highest probability that both readings are in
    tolerance: session 4), 'ei' (expected improvement of the tolerance-normalised deviation
    max(|ds|, |dd|) / tol over the best state simulated so far), 'hit_floor' (the hit probability
    with each predictive sd at least ``sd_floor_deg``: where the model is sure of a miss it may be
    wrong)."""
    sd_floor_deg: float = 3.0
    """Floor on the predictive sd for 'hit_floor' (deg)."""
    refine_within: float = 2.0
    """Local refinement: once a simulated state's normalised deviation is at most this, the next
    candidates are the unsimulated states within two grid steps (L1) of the best one, ranked by the
    same acquisition. 0: off."""
    trust_prior: bool = True
    """Weight the proxy prior by how well it has predicted this run's evaluations: a mixture of the
    proxy-prior model and a flat-prior model (the proxy's grid mean, ``flat_sd_deg`` of spread),
    weighted by their marginal likelihoods of the states simulated so far."""
    use_proxy: bool = True
    """False: the model's prior mean is the proxy's grid mean everywhere (the proxy's trends unused;
    the agent is still pre-trained on the proxy): how much the proxy's shape is worth."""
    flat_sd_deg: float | None = None
    """Prior spread of the flat-prior model's GP (deg); None: ``residual_sd_deg``, so that the two
    models differ in their mean only and the evidence weighs the proxy, not a kernel's scale (a
    wider flat kernel would lose to ANY proxy by its Occam factor: a shuffled proxy table won)."""


OFF = {"acquisition": "hit", "trust_prior": False, "refine_within": 0.0}
VARIANTS: dict[str, dict] = {
    "hit": OFF,
    "ei": {**OFF, "acquisition": "ei"},
    "floor": {**OFF, "acquisition": "hit_floor"},
    "hit_trust": {**OFF, "trust_prior": True},
    "ei_trust": {**OFF, "acquisition": "ei", "trust_prior": True},
    "ei_trust_refine": {"acquisition": "ei", "trust_prior": True, "refine_within": 2.0},
    "floor_trust_refine": {"acquisition": "hit_floor", "trust_prior": True, "refine_within": 2.0},
    "ei_flat": {**OFF, "acquisition": "ei", "use_proxy": False},
    "hit_flat": {**OFF, "use_proxy": False},
}
"""Named acquisitions (PlanConfig fields) for the benchmarks: a method is morl_model:<variant> or
proxy_bo:<variant>; 'hit' is session 4's."""


def plan_config(variant: str = "") -> PlanConfig:
    """``PlanConfig`` of a named variant ('' : the defaults)."""
    if variant and variant not in VARIANTS:
        raise ValueError(f"unknown acquisition variant {variant!r}; choose from {sorted(VARIANTS)}")
    return PlanConfig(**VARIANTS.get(variant, {}))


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
        chol, alpha = cholesky_solve(k, resid)
        self.mean = self.prior + ks @ alpha
        prior_var = (self.cfg.residual_sd_deg ** 2
                     + self.cfg.linear_sd_deg ** 2 * np.sum(self.phi ** 2, axis=1))
        var_f = np.maximum(prior_var - explained_variance(chol, ks), 0.0)
        self.sd = np.sqrt(var_f + self.cfg.noise_sd_deg ** 2)

    def log_evidence(self) -> float:
        """Log marginal likelihood of the simulated states' residuals (both angles) under this model."""
        if not self.flats:
            return 0.0
        x = np.array(self.flats)
        resid = np.array(self.values) - self.prior[self.flats]
        k = self._kernel(x, x) + self.cfg.noise_sd_deg ** 2 * np.eye(len(x))
        return log_evidence(np.linalg.cholesky(k), resid)

    def components(self) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """(weight, mean, sd) of the predictive distribution's components (one here)."""
        return [(1.0, self.mean, np.repeat(self.sd[:, None], 2, axis=1))]

    def hit_probability(self, target: Target) -> np.ndarray:
        """P(both readings within tolerance) per flat state, under the predictive normals."""
        tol = target.tolerance_deg
        return _p_within(self.mean[:, 0], self.sd, target.static_deg, tol) * \
            _p_within(self.mean[:, 1], self.sd, target.dynamic_deg, tol)

    def evaluator(self) -> Evaluate:
        """The model's mean as an ``Evaluate`` (for re-training and rollouts)."""
        return _mean_evaluator(self.mean, self.grid)


_erf = np.vectorize(math.erf, otypes=[float])


def _mean_evaluator(mean: np.ndarray, grid: Grid) -> Evaluate:
    """A model's mean (flat states x 2 angles) as an ``Evaluate``."""
    return table_evaluator(mean[:, 0].reshape(grid.shape), mean[:, 1].reshape(grid.shape), grid)


class TrustModel:
    """A mixture of the proxy-prior model and a flat-prior one, weighted by their evidence.

    The static residual live - proxy was 6.9 +- 8.1 deg in session 3: where the proxy is wrong for
    this material, a model that trusts it steers the search away from the target. Both models see
    the same simulated states; their weights are prior 1/2 each times the marginal likelihood of
    those states, so the proxy keeps its say only as long as it predicts this run's evaluations."""

    def __init__(self, prior_static: np.ndarray, prior_dynamic: np.ndarray, cfg: PlanConfig | None = None,
                 grid: Grid = GRID):
        self.cfg, self.grid = cfg or PlanConfig(), grid
        flat_sd = self.cfg.residual_sd_deg if self.cfg.flat_sd_deg is None else self.cfg.flat_sd_deg
        flat_cfg = PlanConfig(**{**self.cfg.__dict__, "residual_sd_deg": flat_sd})
        flat = [np.full_like(a, float(np.mean(a))) for a in (prior_static, prior_dynamic)]
        self.models = [ResponseModel(prior_static, prior_dynamic, self.cfg, grid),
                       ResponseModel(*flat, flat_cfg, grid)]
        self.weights = np.array([0.5, 0.5])
        self.mean = self.models[0].mean.copy()
        self._mix()

    def add(self, idx, angles: tuple[float, float]) -> None:
        for m in self.models:
            m.add(idx, angles)
        ev = np.array([m.log_evidence() for m in self.models])
        w = np.exp(ev - ev.max())
        self.weights = w / w.sum()
        self._mix()

    def _mix(self) -> None:
        self.mean = sum(w * m.mean for w, m in zip(self.weights, self.models, strict=True))

    @property
    def flats(self) -> list[int]:
        return self.models[0].flats

    def components(self) -> list[tuple[float, np.ndarray, np.ndarray]]:
        return [(float(w), *m.components()[0][1:]) for w, m in zip(self.weights, self.models, strict=True)]

    def evaluator(self) -> Evaluate:
        return _mean_evaluator(self.mean, self.grid)


def make_model(prior: tuple[np.ndarray, np.ndarray], cfg: PlanConfig, grid: Grid = GRID):
    """The response model ``cfg`` asks for (``TrustModel`` if ``trust_prior``, a flat prior if not
    ``use_proxy``)."""
    if not cfg.use_proxy:
        prior = tuple(np.full_like(a, float(np.mean(a))) for a in prior)
    return TrustModel(*prior, cfg, grid) if cfg.trust_prior else ResponseModel(*prior, cfg, grid)


def deviation(angles: tuple[float, float], target: Target) -> float:
    """Tolerance-normalised deviation max(|ds|, |dd|) / tol: at most 1 is a hit."""
    return max(abs(angles[0] - target.static_deg), abs(angles[1] - target.dynamic_deg)) / target.tolerance_deg


def _p_within(mu: np.ndarray, sd: np.ndarray, centre: float, half: np.ndarray | float) -> np.ndarray:
    r2 = math.sqrt(2.0)
    return 0.5 * (_erf((centre + half - mu) / (sd * r2)) - _erf((centre - half - mu) / (sd * r2)))


def acquisition(model, cand: np.ndarray, target: Target, cfg: PlanConfig, best_dev: float) -> np.ndarray:
    """Scores of the flat states ``cand`` (higher: simulate first) under ``cfg.acquisition``."""
    tol = target.tolerance_deg
    score = np.zeros(len(cand))
    for w, mean, sd in model.components():
        mu_s, mu_d, sd_s, sd_d = mean[cand, 0], mean[cand, 1], sd[cand, 0], sd[cand, 1]
        if cfg.acquisition == "hit_floor":
            sd_s, sd_d = np.maximum(sd_s, cfg.sd_floor_deg), np.maximum(sd_d, cfg.sd_floor_deg)
        if cfg.acquisition in ("hit", "hit_floor"):
            score += w * _p_within(mu_s, sd_s, target.static_deg, tol) * \
                _p_within(mu_d, sd_d, target.dynamic_deg, tol)
        elif cfg.acquisition == "ei":
            # EI of D = max(|ds|, |dd|) / tol: E[max(best - D, 0)] = integral_0^best P(D <= c) dc
            cs = np.linspace(0.0, best_dev, 33)[:, None]
            cdf = _p_within(mu_s[None], sd_s[None], target.static_deg, cs * tol) * \
                _p_within(mu_d[None], sd_d[None], target.dynamic_deg, cs * tol)
            score += w * np.trapezoid(cdf, cs[:, 0], axis=0)
        else:
            raise ValueError(f"PlanConfig.acquisition: unknown {cfg.acquisition!r}; "
                             "choose hit, ei or hit_floor")
    return score


def _near(grid: Grid, flat: int, radius: int = 2) -> set[int]:
    """Flat indices of the states within ``radius`` grid steps (L1) of ``flat``, itself excluded."""
    centre = np.array(grid.unflat(flat))
    out: set[int] = set()
    for off in np.ndindex(*(2 * radius + 1,) * len(grid.shape)):
        d = np.array(off) - radius
        if 0 < np.abs(d).sum() <= radius and grid.inside(centre + d):
            out.add(grid.flat(centre + d))
    return out


def choose(model, cand: set[int], target: Target, cfg: PlanConfig, simulated: dict[int, tuple[float, float]],
           grid: Grid = GRID) -> int | None:
    """The candidate to simulate next (None if there is none), with the local refinement of
    ``cfg.refine_within`` around the best simulated state."""
    best_dev = min((deviation(a, target) for a in simulated.values()), default=10.0)
    if cfg.refine_within > 0 and simulated and best_dev <= cfg.refine_within:
        best = min(simulated, key=lambda k: deviation(simulated[k], target))
        local = _near(grid, best) - set(simulated)
        if local:
            cand = local
    cand_arr = np.array(sorted(cand - set(simulated)), dtype=int)
    if not len(cand_arr):
        return None
    return int(cand_arr[int(np.argmax(acquisition(model, cand_arr, target, cfg, min(best_dev, 10.0))))])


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
    model = make_model(prior, cfg, agent.grid)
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
            idx = _propose(agent, model, idx, target, cfg, rng, ev.cache)


def _propose(agent: MorlA2C, model, idx, target: Target, cfg: PlanConfig,
             rng: np.random.Generator, simulated: dict[int, tuple[float, float]]) -> tuple[int, ...]:
    """The unsimulated state the rollouts visit with the best acquisition score (a neighbour of
    ``idx`` by the policy's own choice if the rollouts found nothing new)."""
    cand = _rollout_states(agent, model, idx, target, cfg, rng) - set(simulated)
    if not cand:
        cand = {agent.grid.flat(agent.grid.step(idx, a)) for a in range(2 * len(agent.grid.names))
                if agent.grid.inside(agent.grid.step(idx, a))} - set(simulated)
    k = choose(model, cand, target, cfg, simulated, agent.grid) if cand else None
    return agent.grid.random(rng) if k is None else agent.grid.unflat(k)
