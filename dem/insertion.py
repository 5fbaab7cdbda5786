"""Particle insertion: lattices, random non-overlapping packing into a box, radius
distributions (uniform, normal, discrete) and pouring (inserting over time from a region)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from dem.errors import DemError


@dataclass(frozen=True)
class RadiusDistribution:
    """kind 'uniform' (low, high), 'normal' (mean, std, clipped to low..high) or 'discrete'
    (values with probabilities weights), radii in m."""

    kind: str = "uniform"
    low: float = 1e-3
    high: float = 1e-3
    mean: float = 1e-3
    std: float = 0.0
    values: tuple[float, ...] = ()
    weights: tuple[float, ...] = ()

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        if self.kind == "uniform":
            if not 0 < self.low <= self.high:
                raise DemError(f"RadiusDistribution uniform: need 0 < low ({self.low}) <= high ({self.high})")
            return rng.uniform(self.low, self.high, n) if self.high > self.low else np.full(n, self.low)
        if self.kind == "normal":
            if not (self.mean > 0 and self.std >= 0 and 0 < self.low <= self.high):
                raise DemError("RadiusDistribution normal: need mean > 0, std >= 0 and "
                               "0 < low <= high (the clip range)")
            return np.clip(rng.normal(self.mean, self.std, n), self.low, self.high)
        if self.kind == "discrete":
            vals = np.asarray(self.values, float)
            w = np.asarray(self.weights if self.weights else np.ones(len(vals)), float)
            if len(vals) == 0 or len(w) != len(vals) or np.any(vals <= 0) or np.any(w < 0) or w.sum() <= 0:
                raise DemError("RadiusDistribution discrete: values must be > 0 m, with as many "
                               "non-negative weights (or none)")
            return rng.choice(vals, size=n, p=w / w.sum())
        raise DemError(f"RadiusDistribution: kind '{self.kind}' unknown (uniform, normal, discrete)")

    @property
    def max_radius(self) -> float:
        if self.kind == "discrete":
            return float(max(self.values))
        return float(self.high if self.kind == "uniform" else self.high)


def lattice(lo, hi, spacing_m: float, jitter_m: float = 0.0, rng: np.random.Generator | None = None
            ) -> np.ndarray:
    """Points of a cubic lattice of pitch ``spacing_m`` inside lo..hi (half a pitch from each face)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if not (spacing_m > 0 and np.all(hi - lo >= spacing_m)):
        raise DemError(f"lattice: spacing_m={spacing_m} must be > 0 and fit into the box {lo}..{hi}")
    counts = np.floor((hi - lo) / spacing_m + 1e-9).astype(int)
    axes = [lo[d] + spacing_m * (0.5 + np.arange(counts[d])) + 0.5 * ((hi - lo)[d] - counts[d] * spacing_m)
            for d in range(3)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    if jitter_m > 0:
        rng = rng or np.random.default_rng(0)
        pts = pts + rng.uniform(-jitter_m, jitter_m, pts.shape)
    return pts


@njit(cache=True)
def _random_pack(lo, hi, radii, old_x, old_r, seed, max_tries):  # pragma: no cover - compiled
    """Sequential random insertion with a hashed grid; returns positions and how many were placed."""
    np.random.seed(seed)
    rmax = 0.0
    for r in radii:
        rmax = max(rmax, r)
    for r in old_r:
        rmax = max(rmax, r)
    cell = 2.0 * rmax
    dims = np.empty(3, dtype=np.int64)
    for d in range(3):
        dims[d] = max(int((hi[d] - lo[d]) / cell) + 1, 1)
    ncell = dims[0] * dims[1] * dims[2]
    head = np.full(ncell, -1, dtype=np.int64)
    total = old_x.shape[0] + radii.shape[0]
    nxt = np.full(total, -1, dtype=np.int64)
    px = np.empty((total, 3))
    pr = np.empty(total)
    m = 0
    n_old = 0
    for k in range(old_x.shape[0] + radii.shape[0]):
        if k < old_x.shape[0]:
            p = old_x[k]
            r = old_r[k]
            ok = True
            for d in range(3):
                if p[d] < lo[d] - r or p[d] > hi[d] + r:
                    ok = False
            if not ok:
                continue
            cand = p.copy()
        else:
            r = radii[k - old_x.shape[0]]
            cand = np.empty(3)
            ok = False
            for _ in range(max_tries):
                for d in range(3):
                    cand[d] = lo[d] + r + (hi[d] - lo[d] - 2 * r) * np.random.random()
                c = np.empty(3, dtype=np.int64)
                for d in range(3):
                    c[d] = min(max(int((cand[d] - lo[d]) / cell), 0), dims[d] - 1)
                free = True
                for oz in range(max(c[2] - 1, 0), min(c[2] + 2, dims[2])):
                    for oy in range(max(c[1] - 1, 0), min(c[1] + 2, dims[1])):
                        for ox in range(max(c[0] - 1, 0), min(c[0] + 2, dims[0])):
                            q = head[ox + dims[0] * (oy + dims[1] * oz)]
                            while q >= 0 and free:
                                dd = 0.0
                                for d in range(3):
                                    dd += (cand[d] - px[q, d]) ** 2
                                if dd < (r + pr[q]) ** 2:
                                    free = False
                                q = nxt[q]
                if free:
                    ok = True
                    break
            if not ok:
                continue
        cc = 0
        for d in range(2, -1, -1):
            cc = cc * dims[d] + min(max(int((cand[d] - lo[d]) / cell), 0), dims[d] - 1)
        px[m] = cand
        pr[m] = r
        nxt[m] = head[cc]
        head[cc] = m
        m += 1
        if k < old_x.shape[0]:
            n_old = m
    return px, pr, m, n_old


def random_in_box(lo, hi, radii: np.ndarray, existing_x: np.ndarray | None = None,
                  existing_r: np.ndarray | None = None, seed: int = 0, max_tries: int = 200
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Non-overlapping random positions in lo..hi for the given radii (m), avoiding existing spheres.

    Returns (positions, radii) of those placed; fewer than asked when the box is too full. They
    come in cell order (z, then y, then x, cells of one diameter), so that neighbours in space
    are neighbours in memory: a bed of 50,000 in random order steps ~2x slower (cache misses).
    """
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    radii = np.asarray(radii, float)
    if np.any(hi - lo <= 2 * radii.max(initial=0.0)):
        raise DemError(f"random_in_box: the box {lo}..{hi} m is smaller than a particle diameter")
    ex = np.zeros((0, 3)) if existing_x is None else np.asarray(existing_x, float).reshape(-1, 3)
    er = np.zeros(0) if existing_r is None else np.asarray(existing_r, float)
    px, pr, m, n_old = _random_pack(lo, hi, radii, ex, er, seed, max_tries)
    x, r = px[n_old:m], pr[n_old:m]
    if len(r) == 0:
        return x.copy(), r.copy()
    cell = 2.0 * float(r.max())
    c = np.floor((x - lo) / cell).astype(np.int64)
    order = np.lexsort((c[:, 0], c[:, 1], c[:, 2]))
    return x[order].copy(), r[order].copy()


@dataclass
class Pour:
    """Insert particles at ``rate_per_s`` into the region lo..hi (m) with velocity ``velocity_m_s``,
    until ``total`` are in; ``run(sim, duration_s)`` steps the simulation in between."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    radius: RadiusDistribution
    total: int
    rate_per_s: float
    mtype: int = 0
    velocity_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    interval_s: float = 0.01
    seed: int = 0
    inserted: int = field(default=0, init=False)

    def run(self, sim, duration_s: float, progress: bool = False) -> int:
        """Step ``sim`` for ``duration_s`` while pouring; returns how many particles were inserted."""
        rng = np.random.default_rng(self.seed + self.inserted)
        n_chunks = max(int(math.ceil(duration_s / self.interval_s)), 1)
        chunks = range(n_chunks)
        if progress:
            from tqdm import tqdm

            chunks = tqdm(chunks, desc="pouring", unit="chunk")
        before = self.inserted
        for _ in chunks:
            want = min(int(round(self.rate_per_s * self.interval_s)), self.total - self.inserted)
            if want > 0:
                st = sim.state
                lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
                near = np.all((st.x > lo - 0.01) & (st.x < hi + 0.01), 1) if st.n else np.zeros(0, bool)
                x, r = random_in_box(lo, hi, self.radius.sample(want, rng), st.x[near], st.radius[near],
                                     seed=int(rng.integers(2**31)))
                if len(r):
                    v = np.broadcast_to(np.asarray(self.velocity_m_s, float), (len(r), 3))
                    sim.add_particles(x, r, self.mtype, v=v)
                    self.inserted += len(r)
            sim.run(self.interval_s)
        return self.inserted - before
