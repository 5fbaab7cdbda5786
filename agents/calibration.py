"""MORL-A2C: calibrating DEM parameters against two angles of repose (reference 5.3.1, Fig. 5.7).

The state is a point of the grid of Table 5.2 (COF, COR, CORF, cohesion: 11 x 8 x 11 x 11); an
action moves one parameter one step up or down (8 actions). Every new state is evaluated by
``evaluate(params) -> (static_deg, dynamic_deg)``: a look-up table (pre-training, 5.3.2) or the
live DEM scenes. The reward scalarises both objectives (eqs. 5.3-5.8):

    r_i = max(0, 1 - |alpha_target_i - alpha_i| / alpha_target_i)^2     (5.4, 5.5; clipped)
    r = 5                    if both angles are within the tolerance      (5.6)
    r = 1/2 (w_s r_s + w_d r_d)  otherwise, w = 0.5                       (5.3, 5.7)
    r = -1                   if a step leaves the grid (angles set to 0)  (5.8)

A2C: separate actor and critic, two hidden layers of 32, ReLU, softmax actor, gamma 0.9, Adam
with learning rate 1e-3 (5.5); updated every ``n_steps`` transitions on TD(0) advantages.

One deviation, on purpose: the observation is the normalised parameters AND the relative
deviations of the two angles measured at the current state from their targets. With the
parameters alone (the reference's state) a policy learnt on the proxy table can only say where
the proxy's solution lies; with the deviations it learns "static too low: raise friction", which
carries over to a material whose response surface is shifted (``CalibConfig.observe_angles``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from agents.algos.nets import MLP, Adam, log_softmax

Evaluate = Callable[[dict[str, float]], tuple[float, float]]


@dataclass(frozen=True)
class Grid:
    """The discrete parameter space of Table 5.2 (values per axis, SI: cohesion in J/m^3)."""

    names: tuple[str, ...] = ("cof", "cor", "corf", "cohesion_j_m3")
    values: tuple[tuple[float, ...], ...] = (
        tuple(round(0.1 * k, 10) for k in range(11)),
        tuple(round(0.1 * k, 10) for k in range(1, 9)),
        tuple(round(0.1 * k, 10) for k in range(11)),
        tuple(1e4 * k for k in range(11)),
    )

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.values)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape))

    def params(self, idx) -> dict[str, float]:
        """Parameter values of the grid index tuple ``idx``."""
        return {n: float(v[int(i)]) for n, v, i in zip(self.names, self.values, idx, strict=True)}

    def normalised(self, idx) -> np.ndarray:
        """Index tuple scaled to [0, 1] per axis (the network's input)."""
        return np.array([int(i) / (len(v) - 1) for i, v in zip(idx, self.values, strict=True)])

    def inside(self, idx) -> bool:
        return all(0 <= int(i) < len(v) for i, v in zip(idx, self.values, strict=True))

    def flat(self, idx) -> int:
        return int(np.ravel_multi_index(tuple(int(i) for i in idx), self.shape))

    def unflat(self, k: int) -> tuple[int, ...]:
        return tuple(int(i) for i in np.unravel_index(int(k), self.shape))

    def random(self, rng: np.random.Generator) -> tuple[int, ...]:
        return tuple(int(rng.integers(n)) for n in self.shape)

    def step(self, idx, action: int) -> tuple[int, ...]:
        """Action a: parameter a // 2, minus one step for even a, plus one for odd a."""
        out = list(idx)
        out[action // 2] += 1 if action % 2 else -1
        return tuple(out)


GRID = Grid()
N_ACTIONS = 2 * len(GRID.names)


@dataclass(frozen=True)
class Target:
    """The measured angles of a material (deg) and its tolerance (deg), Table 5.1."""

    static_deg: float
    dynamic_deg: float
    tolerance_deg: float
    w_static: float = 0.5
    w_dynamic: float = 0.5

    def hit(self, static_deg: float, dynamic_deg: float) -> bool:
        return abs(static_deg - self.static_deg) <= self.tolerance_deg and \
            abs(dynamic_deg - self.dynamic_deg) <= self.tolerance_deg


def reward(static_deg: float, dynamic_deg: float, target: Target) -> float:
    """The scalarised reward of eqs. 5.3-5.8."""
    if static_deg == 0.0 or dynamic_deg == 0.0:
        return -1.0
    if target.hit(static_deg, dynamic_deg):
        return 5.0
    # clipped at 0: the literal (1 - x)^2 would grow again for deviations beyond the target itself
    r_s = max(0.0, 1.0 - abs(target.static_deg - static_deg) / target.static_deg) ** 2
    r_d = max(0.0, 1.0 - abs(target.dynamic_deg - dynamic_deg) / target.dynamic_deg) ** 2
    return 0.5 * (target.w_static * r_s + target.w_dynamic * r_d)


@dataclass
class CalibConfig:
    """MORL-A2C hyperparameters; the defaults are the reference's (5.5) where it gives them."""

    hidden: list[int] = field(default_factory=lambda: [32, 32])
    """Hidden layer widths of actor and critic."""
    gamma: float = 0.9
    """Discount factor."""
    lr: float = 1e-3
    """Adam learning rate of both networks."""
    n_steps: int = 8
    """Transitions per update (A2C rollout length)."""
    entropy_coef: float = 0.01
    """Weight of an entropy bonus on the actor (keeps some exploration after pre-training)."""
    observe_angles: bool = True
    """Add the two angles' relative deviations from the target to the observation (see module doc)."""
    seed: int = 0
    """Seed of the weights and of the action sampling."""


class MorlA2C:
    """The learner: actor and critic MLPs over the observation, Adam, TD(0) advantages."""

    def __init__(self, cfg: CalibConfig | None = None, grid: Grid = GRID):
        self.cfg = cfg or CalibConfig()
        self.grid = grid
        self.rng = np.random.default_rng(self.cfg.seed)
        n_obs = len(grid.names) + (2 if self.cfg.observe_angles else 0)
        self.actor = MLP(n_obs, self.cfg.hidden, N_ACTIONS, self.rng)
        self.critic = MLP(n_obs, self.cfg.hidden, 1, self.rng)
        self.opt_a = Adam(self.actor.params, self.cfg.lr)
        self.opt_c = Adam(self.critic.params, self.cfg.lr)
        self._batch: list[tuple[np.ndarray, int, float, np.ndarray, bool]] = []

    def observe(self, idx, angles: tuple[float, float], target: Target) -> np.ndarray:
        """Observation of state ``idx`` whose measured angles are ``angles`` (deg)."""
        obs = self.grid.normalised(idx)
        if self.cfg.observe_angles:
            dev = [(angles[0] - target.static_deg) / target.static_deg,
                   (angles[1] - target.dynamic_deg) / target.dynamic_deg]
            obs = np.concatenate([obs, np.clip(dev, -1.0, 1.0)])
        return obs

    def probs(self, obs: np.ndarray) -> np.ndarray:
        return np.exp(log_softmax(self.actor.forward(obs[None])[0]))

    def act(self, obs: np.ndarray, greedy: bool = False, valid: np.ndarray | None = None) -> int:
        """Sample (or the most probable) action; ``valid``: a mask, the others get probability 0."""
        p = self.probs(obs)
        if valid is not None and valid.any():
            p = np.where(valid, p, 0.0)
            p = p / p.sum() if p.sum() > 0 else valid / valid.sum()
        return int(np.argmax(p)) if greedy else int(self.rng.choice(N_ACTIONS, p=p))

    def valid_actions(self, idx) -> np.ndarray:
        """Mask of the actions that stay on the grid from state ``idx``."""
        return np.array([self.grid.inside(self.grid.step(idx, a)) for a in range(N_ACTIONS)])

    def remember(self, obs, action: int, r: float, next_obs, terminal: bool) -> None:
        """Store a transition; update once ``n_steps`` are stored or the episode ended."""
        self._batch.append((obs, action, r, next_obs, terminal))
        if len(self._batch) >= self.cfg.n_steps or terminal:
            self.update()

    def update(self) -> None:
        if not self._batch:
            return
        obs = np.array([b[0] for b in self._batch])
        act = np.array([b[1] for b in self._batch])
        rew = np.array([b[2] for b in self._batch])
        nxt = np.array([b[3] for b in self._batch])
        term = np.array([b[4] for b in self._batch], dtype=float)
        self._batch = []
        v, cache_c = self.critic.forward_cached(obs)
        v_next = self.critic.forward(nxt)[:, 0]
        td_target = rew + self.cfg.gamma * v_next * (1.0 - term)
        adv = td_target - v[:, 0]
        n = len(rew)
        self.opt_c.step(self.critic.params, self.critic.backward(cache_c, (-adv / n)[:, None]))
        logits, cache_a = self.actor.forward_cached(obs)
        logp = log_softmax(logits)
        p = np.exp(logp)
        onehot = np.eye(N_ACTIONS)[act]
        g = -(onehot - p) * adv[:, None]  # d(-log pi(a) A)/d logits
        ent = -np.sum(p * logp, axis=1, keepdims=True)
        g += self.cfg.entropy_coef * p * (logp + ent)  # d(-H)/d logits
        self.opt_a.step(self.actor.params, self.actor.backward(cache_a, g / n))

    def state(self) -> dict[str, np.ndarray]:
        return {**{f"actor_{k}": v for k, v in self.actor.state().items()},
                **{f"critic_{k}": v for k, v in self.critic.state().items()}}


@dataclass
class Step:
    """One iteration of a calibration run (printed and kept)."""

    iteration: int
    params: dict[str, float]
    static_deg: float
    dynamic_deg: float
    reward: float
    evaluations: int
    new: bool


@dataclass
class CalibResult:
    """The outcome: success, the calibrated set, evaluations used and the whole history."""

    success: bool
    params: dict[str, float] | None
    angles: tuple[float, float] | None
    evaluations: int
    iterations: int
    history: list[Step]
    episode_returns: list[float] = field(default_factory=list)


class CachedEvaluator:
    """Wraps ``evaluate``: each grid state is simulated at most once; counts the real calls."""

    def __init__(self, evaluate: Evaluate, grid: Grid = GRID):
        self.evaluate, self.grid = evaluate, grid
        self.cache: dict[int, tuple[float, float]] = {}
        self.calls = 0

    def __call__(self, idx) -> tuple[tuple[float, float], bool]:
        k = self.grid.flat(idx)
        if k in self.cache:
            return self.cache[k], False
        self.calls += 1
        s, d = self.evaluate(self.grid.params(idx))
        self.cache[k] = (float(s), float(d))
        return self.cache[k], True


def run_episodes(agent: MorlA2C, ev: CachedEvaluator, target: Target, episodes: int, max_steps: int,
                 rng: np.random.Generator, max_evaluations: int | None = None,
                 restart_after: int | None = None, on_step: Callable[[Step], None] | None = None,
                 learn: bool = True, mask_off_grid: bool = False) -> CalibResult:
    """Train/act from random starts. Stops at the first hit when ``max_evaluations`` is set
    (calibration); otherwise runs all episodes (pre-training). ``restart_after``: iterations
    without success before a fresh random state (5.4: 30). ``mask_off_grid``: never step off
    the grid (eq. 5.8's -1 is then never paid; see ``calibrate``)."""
    history: list[Step] = []
    returns: list[float] = []
    it = 0
    calibrating = max_evaluations is not None
    for _ in range(episodes):
        idx = agent.grid.random(rng)
        angles, new = ev(idx)
        ret = 0.0
        history.append(Step(it, agent.grid.params(idx), *angles, reward(*angles, target), ev.calls, new))
        if on_step:
            on_step(history[-1])
        if calibrating and target.hit(*angles):
            return CalibResult(True, agent.grid.params(idx), angles, ev.calls, it, history, returns)
        for t in range(max_steps):
            obs = agent.observe(idx, angles, target)
            a = agent.act(obs, valid=agent.valid_actions(idx) if mask_off_grid else None)
            nxt = agent.grid.step(idx, a)
            it += 1
            if not agent.grid.inside(nxt):
                r, n_angles, new, term = -1.0, angles, False, True
                nxt = idx
            else:
                n_angles, new = ev(nxt)
                r = reward(*n_angles, target)
                term = target.hit(*n_angles)
            ret += r
            if learn:
                agent.remember(obs, a, r, agent.observe(nxt, n_angles, target), term)
            idx, angles = nxt, n_angles
            history.append(Step(it, agent.grid.params(idx), *angles, r, ev.calls, new))
            if on_step:
                on_step(history[-1])
            if calibrating and target.hit(*angles):
                return CalibResult(True, agent.grid.params(idx), angles, ev.calls, it, history, returns)
            if calibrating and ev.calls >= max_evaluations:
                return CalibResult(False, None, None, ev.calls, it, history, returns)
            if term and not calibrating:
                break
            if restart_after is not None and t + 1 >= restart_after:
                break
        returns.append(ret)
    return CalibResult(False, None, None, ev.calls, it, history, returns)


def pretrain(agent: MorlA2C, table: Evaluate, target: Target, episodes: int = 200, max_steps: int = 100,
             seed: int = 0, target_jitter_deg: float = 0.0) -> list[float]:
    """Pre-training on a look-up table (5.3.2): episode returns.

    ``target_jitter_deg`` > 0 draws each episode's targets uniformly within that many degrees
    of the material's (the noise of 5.3.2 that helps generalisation): with the angle deviations
    in the observation, this is training on materials shifted against the proxy."""
    ev = CachedEvaluator(table, agent.grid)
    rng = np.random.default_rng(seed)
    if target_jitter_deg <= 0:
        return run_episodes(agent, ev, target, episodes, max_steps, rng).episode_returns
    returns: list[float] = []
    for _ in range(episodes):
        j = rng.uniform(-target_jitter_deg, target_jitter_deg, 2)
        t = Target(target.static_deg + j[0], target.dynamic_deg + j[1], target.tolerance_deg,
                   target.w_static, target.w_dynamic)
        returns += run_episodes(agent, ev, t, 1, max_steps, rng).episode_returns
    return returns


def calibrate(agent: MorlA2C, evaluate: Evaluate, target: Target, max_evaluations: int = 100,
              restart_after: int = 30, seed: int = 0, on_step: Callable[[Step], None] | None = None,
              learn: bool = True, mask_off_grid: bool = False) -> CalibResult:
    """Re-training against ``evaluate`` (live DEM) until both angles are within tolerance.

    ``mask_off_grid``: actions that would leave the grid are not sampled. Deviation from 5.3.1
    (eq. 5.8 pays -1 and keeps the state) for the live runs: a policy pre-trained on a proxy whose
    response differs pushes against the grid's edge (e.g. more cohesion at the maximum) for whole
    30-iteration episodes, which costs no evaluation but ends in a random restart."""
    ev = CachedEvaluator(evaluate, agent.grid)
    return run_episodes(agent, ev, target, episodes=10**6, max_steps=10**6, rng=np.random.default_rng(seed),
                        max_evaluations=max_evaluations, restart_after=restart_after, on_step=on_step,
                        learn=learn, mask_off_grid=mask_off_grid)


def table_evaluator(static: np.ndarray, dynamic: np.ndarray, grid: Grid = GRID) -> Evaluate:
    """An ``evaluate`` over arrays of the grid's shape (deg); NaN entries (not yet simulated) raise."""
    if static.shape != grid.shape or dynamic.shape != grid.shape:
        raise ValueError(f"table arrays have shapes {static.shape}, {dynamic.shape}; expected {grid.shape}")

    def evaluate(params: dict[str, float]) -> tuple[float, float]:
        idx = tuple(int(np.argmin(np.abs(np.asarray(v) - params[n]))) for n, v in
                    zip(grid.names, grid.values, strict=True))
        s, d = float(static[idx]), float(dynamic[idx])
        if math.isnan(s) or math.isnan(d):
            raise ValueError(f"the look-up table has no entry for {params}; finish the sweep "
                             "(agents.pretraining) or pre-train on a complete table")
        return s, d

    return evaluate
