"""The user-facing API: insertion helpers, point queries, frozen particles, clear errors."""

from __future__ import annotations

import numpy as np
import pytest
from naive import naive_pairs_within

import dem
from dem.insertion import RadiusDistribution, lattice, random_in_box
from dem.materials import TABLE_4_2, TABLE_5_2, Materials, single


def _overlapping_pairs(x: np.ndarray, r: np.ndarray) -> int:
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    return int(np.sum(np.triu(d < r[:, None] + r[None], 1)))


def test_random_packing_does_not_overlap_and_respects_existing_spheres():
    radii = RadiusDistribution("normal", low=1e-3, high=2e-3, mean=1.5e-3, std=3e-4).sample(
        400, np.random.default_rng(0))
    assert radii.min() >= 1e-3 and radii.max() <= 2e-3 and abs(radii.mean() - 1.5e-3) < 1e-4
    x, r = random_in_box((0, 0, 0), (0.05, 0.05, 0.05), radii, seed=1)
    assert len(r) == 400
    assert _overlapping_pairs(x, r) == 0
    assert naive_pairs_within(x[:80], r[:80], 0.0) == set()  # the slow twin agrees on a sample
    assert np.all(x - r[:, None] >= 0) and np.all(x + r[:, None] <= 0.05)
    x2, r2 = random_in_box((0, 0, 0), (0.05, 0.05, 0.05), np.full(100, 1.5e-3), x, r, seed=2)
    both_x, both_r = np.vstack([x, x2]), np.concatenate([r, r2])
    assert len(r2) == 100 and _overlapping_pairs(both_x, both_r) == 0


def test_lattice_and_discrete_radii():
    pts = lattice((0, 0, 0), (0.01, 0.02, 0.01), 0.0025)
    assert pts.shape == (4 * 8 * 4, 3)
    d = np.linalg.norm(pts[:, None] - pts[None], axis=2) + np.eye(len(pts))
    assert d.min() == pytest.approx(0.0025)
    dist = RadiusDistribution("discrete", values=(1e-3, 2e-3), weights=(3, 1))
    r = dist.sample(4000, np.random.default_rng(0))
    assert set(np.unique(r)) == {1e-3, 2e-3}
    assert np.mean(r == 1e-3) == pytest.approx(0.75, abs=0.03)
    with pytest.raises(dem.DemError, match="kind 'gauss' unknown"):
        RadiusDistribution("gauss").sample(1, np.random.default_rng(0))


def test_neighbours_of_points_matches_brute_force():
    sim = dem.Simulation(dt=1e-5, materials=single())
    x, r = random_in_box((0, 0, 0), (0.03, 0.03, 0.03), np.full(300, 1e-3), seed=4)
    sim.add_particles(x, r, 0)
    pts = np.random.default_rng(5).uniform(0, 0.03, (20, 3))
    got = sim.neighbours_of_points(pts, 0.004)
    for p, idx in zip(pts, got, strict=True):
        want = np.nonzero(np.linalg.norm(x - p, axis=1) < 0.004 + r)[0]
        assert sorted(idx) == list(want)
    assert sum(len(g) for g in got) > 20


def test_frozen_particle_stays_and_still_pushes():
    sim = dem.Simulation(dt=1e-5, materials=single(cor=0.5), parallel=False)
    idx = sim.add_particles([[0, 0, 0], [0, 0, 0.0025]], 1e-3, 0)
    sim.freeze(idx[:1])
    sim.run(0.05)
    st = sim.state
    assert np.array_equal(st.x[0], [0, 0, 0])  # not moved, not even by gravity
    assert st.x[1, 2] == pytest.approx(2e-3, abs=5e-5)  # resting on it
    assert st.force[1, 2] == pytest.approx(0.0, abs=0.05 * st.mass[1] * 9.81)  # in equilibrium


def test_reference_parameter_sets_are_available():
    assert TABLE_4_2["cof"][("parcel", "film")] == 0.6 and TABLE_4_2["cor"] == 0.055
    assert TABLE_5_2["cohesion_j_m3"] == (0.0, 1e5, 1e4)
    m = Materials()
    with pytest.raises(dem.DemError, match="no material types"):
        m.pair_table()
    m.add_type("parcel", TABLE_4_2["youngs_modulus_pa"], TABLE_4_2["poisson_ratio"], 300.0)
    with pytest.raises(dem.DemError, match=r"poisson_ratio=0.7 must be in"):
        m.add_type("bad", 1e6, 0.7)
    with pytest.raises(dem.DemError, match="no material type named 'film'"):
        m.set_pair("parcel", "film", cof=0.6)
    m.set_pair("parcel", "parcel", cof=0.02, cor=0.055, corf=0.01)
    e_star = m.pair_table()[0, 0, 0]
    assert e_star == pytest.approx(5e6 / (2 * (1 - 0.09)))
