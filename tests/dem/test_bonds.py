"""Parallel bonds (reference eqs 3.49-3.58) against analytic results and conservation laws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dem.contact.bonds import BondedSpheres, BondModel, BondSet
from dem.errors import DemError

R = 2.5e-3  # sphere radius, m (the reference film: 5 mm spheres)
RHO = 1000.0  # kg/m^3
MODEL = BondModel()  # Table 4.3: r_b = 2.5 mm, Y = 4e5 Pa, G = 1e5 Pa


def chain(n: int, model: BondModel = MODEL, dt: float = 2e-5, damping_per_s: float = 0.0) -> BondedSpheres:
    x = np.zeros((n, 3))
    x[:, 0] = np.arange(n) * 2 * R
    bonds = BondSet.between_neighbours(x, np.full(n, R), model, max_bonds=2)
    assert len(bonds.pairs) == n - 1
    return BondedSpheres(x, R, RHO, bonds, dt_s=dt, damping_per_s=damping_per_s)


def test_axial_stiffness_and_period():
    s = chain(2, dt=1e-6)
    k = MODEL.youngs_modulus_pa * math.pi * MODEL.radius_m**2 / (2 * R)  # K_n A, eq 3.57
    delta = 1e-5
    s.x[1, 0] += delta
    s.prime()
    assert s.force[1, 0] == pytest.approx(-k * delta, rel=1e-9)
    assert s.force[0, 0] == pytest.approx(k * delta, rel=1e-9)
    # free oscillation of the two masses: T = 2 pi sqrt(mu / k), mu = m / 2
    mu = s.mass[0] / 2
    period = 2 * math.pi * math.sqrt(mu / k)
    gap = []
    for _ in range(int(3 * period / s.dt)):
        s.run(1)
        gap.append(s.x[1, 0] - s.x[0, 0] - 2 * R)
    gap = np.array(gap)
    up = np.nonzero((gap[:-1] < 0) & (gap[1:] >= 0))[0]
    measured = (up[-1] - up[0]) / (len(up) - 1) * s.dt
    assert measured == pytest.approx(period, rel=2e-3)
    assert np.abs(gap).max() == pytest.approx(delta, rel=1e-3)  # undamped: amplitude kept


def test_cantilever_matches_euler_bernoulli():
    n = 11
    s = chain(n, BondModel(damping=0.3), dt=2e-5, damping_per_s=60.0)
    s.flags[0] = 1  # clamped: frozen, no spin
    length = (n - 1) * 2 * R
    ei = MODEL.youngs_modulus_pa * math.pi * MODEL.radius_m**4 / 4
    ga = MODEL.shear_modulus_pa * math.pi * MODEL.radius_m**2
    load = 1.5e-4  # N, tip deflection ~1 % of the length
    s.ext_force[-1, 2] = -load
    s.run(30000)
    tip = -(s.x[-1, 2] - s.x[0, 2])
    euler_bernoulli = load * length**3 / (3 * ei)
    assert tip == pytest.approx(euler_bernoulli, rel=0.03)
    # the exact discrete chain: rotational springs at the bond middles plus the shear springs
    discrete = euler_bernoulli * (1 - 1 / (4 * (n - 1) ** 2)) + load * length / ga
    assert tip == pytest.approx(discrete, rel=5e-3)
    assert np.abs(s.v).max() < 1e-5  # at rest


def _pulled_pair(model: BondModel, velocity: tuple[float, float, float]) -> BondedSpheres:
    s = chain(2, model, dt=1e-6)
    s.flags[:] = 1  # both prescribed: 0 at rest, 1 moving away at constant velocity
    s.v[1] = velocity
    return s


def test_breakage_at_tensile_strength():
    sigma_c = 1e3  # Pa
    model = BondModel(breakable=True, normal_strength_pa=sigma_c)
    v = 1e-3  # m/s
    s = _pulled_pair(model, (v, 0.0, 0.0))
    steps = 0
    while not s.bonds.broken[0] and steps < 100000:
        s.run(1)
        steps += 1
    stretch_at_break = s.x[1, 0] - s.x[0, 0] - 2 * R
    expected = sigma_c * (2 * R) / model.youngs_modulus_pa  # sigma = (Y / l_b) * stretch
    assert s.bonds.broken[0] == 1
    assert stretch_at_break == pytest.approx(expected, abs=v * s.dt * 1.01)
    # broken bonds exert nothing
    s.prime()
    assert np.abs(s.force).max() == 0.0


def test_breakage_at_shear_strength_not_before():
    tau_c = 500.0  # Pa
    model = BondModel(breakable=True, shear_strength_pa=tau_c)
    s = _pulled_pair(model, (0.0, 1e-3, 0.0))
    offsets = []
    while not s.bonds.broken[0] and len(offsets) < 100000:
        s.run(1)
        offsets.append(s.x[1, 1])
    # tau = |F_t| / A, F_t = sum of K_t A v_t dt: about (G / l_b) * offset
    expected = tau_c * (2 * R) / model.shear_modulus_pa
    assert offsets[-1] == pytest.approx(expected, rel=0.01)
    assert len(offsets) > 100


def test_free_chain_conserves_momentum():
    rng = np.random.default_rng(3)
    n = 8
    s = chain(n, BondModel(damping=0.5), dt=2e-5)
    s.x += rng.normal(0, 2e-5, s.x.shape)
    s.v[:] = rng.normal(0, 0.02, s.v.shape)
    s.omega[:] = rng.normal(0, 5.0, s.omega.shape)
    p0, l0 = s.momentum()
    s.run(5000)
    p1, l1 = s.momentum()
    scale_p = np.abs(s.mass[:, None] * 0.02).sum()
    assert np.abs(p1 - p0).max() < 1e-12 * scale_p
    assert np.abs(l1 - l0).max() < 1e-10 * (np.linalg.norm(l0) + scale_p * n * R)
    # the damped chain lost energy, so the bonds did act
    assert np.abs(s.v - s.v.mean(0)).max() < 0.02


def test_checkpoint_continues_bitwise():
    rng = np.random.default_rng(5)
    s = chain(6, BondModel(damping=0.2), dt=2e-5)
    s.v[:] = rng.normal(0, 0.05, s.v.shape)
    s.omega[:] = rng.normal(0, 3.0, s.omega.shape)
    s.run(500)
    saved = (s.x.copy(), s.v.copy(), s.omega.copy(), s.force.copy(), s.torque.copy(), s.bonds.state_dict())
    s.run(500)
    ref = s.x.copy()
    s.x[:], s.v[:], s.omega[:], s.force[:], s.torque[:] = saved[:5]
    s.bonds.load_state_dict(saved[5])
    s.run(500)
    assert np.array_equal(s.x, ref)


def test_at_most_five_bonds_and_clear_errors():
    # a dense cubic lattice: every particle has 6 neighbours at the cutoff
    g = np.arange(4) * 2 * R
    x = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    b = BondSet.between_neighbours(x, np.full(len(x), R), MODEL, max_bonds=5)
    counts = np.bincount(b.pairs.ravel(), minlength=len(x))
    assert counts.max() == 5
    assert len(b.pairs) > 100
    with pytest.raises(DemError, match="at most 5"):
        BondSet(np.array([[0, k] for k in range(1, 7)]), np.ones(6), MODEL)
    with pytest.raises(DemError, match="youngs_modulus_pa"):
        BondSet(np.array([[0, 1]]), np.ones(1), BondModel(youngs_modulus_pa=0.0))


def test_kernel_matches_slow_twin():
    from naive import naive_bond_forces

    from dem.kernels.bonds import bond_forces

    rng = np.random.default_rng(11)
    n = 12
    g = np.arange(4) * 2 * R
    x = np.array(np.meshgrid(g, g[:3], [0.0], indexing="ij")).reshape(3, -1).T
    model = BondModel(damping=0.4)
    b = BondSet.between_neighbours(x, np.full(n, R), model, max_bonds=4)
    x = x + rng.normal(0, 1e-4, x.shape)
    v = rng.normal(0, 0.05, (n, 3))
    w = rng.normal(0, 5.0, (n, 3))
    mass = np.full(n, RHO * 4 / 3 * np.pi * R**3) * rng.uniform(0.5, 2.0, n)
    inertia = 0.4 * mass * R**2
    b.hist[:] = rng.normal(0, 1e-4, b.hist.shape)
    hist0 = b.hist.copy()
    dt = 1e-5
    f, t = np.zeros((n, 3)), np.zeros((n, 3))
    bond_forces(x, v, w, b.pairs, b.rest, b.coefficients(mass, inertia), b.hist, b.broken, b.params, dt, f, t)
    f2, t2, h2 = naive_bond_forces(x, v, w, mass, inertia, b.pairs, b.rest, hist0, MODEL.radius_m,
                                   MODEL.youngs_modulus_pa, MODEL.shear_modulus_pa, 0.4, dt)
    assert np.allclose(f, f2, rtol=1e-10, atol=1e-12 * np.abs(f2).max())
    assert np.allclose(t, t2, rtol=1e-10, atol=1e-12 * np.abs(t2).max())
    assert np.allclose(b.hist[:, :7], h2[:, :7], rtol=1e-10, atol=1e-15)


def test_bonds_as_an_interaction_of_the_engine():
    """A BondSet attached to a Simulation: a stretched pair oscillates with the analytic period."""
    from dem.materials import single
    from dem.simulation import Simulation

    mat = single(youngs_modulus_pa=5e6, poisson_ratio=0.3, density_kg_m3=RHO)
    sim = Simulation(dt=1e-6, materials=mat, gravity=(0.0, 0.0, 0.0))
    x = np.array([[0.0, 0.0, 0.0], [2 * R + 3e-5, 0.0, 0.0]])  # 30 um apart: never in contact
    sim.add_particles(x, R, "particle")
    bonds = BondSet.between_neighbours(x, np.full(2, R), MODEL)
    sim.add_interaction(bonds)
    sim.state.x[1, 0] += 1e-5
    k = MODEL.youngs_modulus_pa * math.pi * MODEL.radius_m**2 / bonds.rest[0]
    period = 2 * math.pi * math.sqrt(sim.state.mass[0] / 2 / k)
    gaps = []
    for _ in range(int(2 * period / 1e-6)):
        sim.step(1)
        gaps.append(sim.state.x[1, 0] - sim.state.x[0, 0] - bonds.rest[0])
    gaps = np.array(gaps)
    up = np.nonzero((gaps[:-1] < 0) & (gaps[1:] >= 0))[0]
    assert len(up) >= 2
    assert (up[-1] - up[0]) / (len(up) - 1) * 1e-6 == pytest.approx(period, rel=5e-3)
    state = bonds.state_dict()
    assert state["hist"].shape == (1, 9) and state["broken"].sum() == 0
