"""Compiled multi-sphere clumps (dem/kernels/clumps.py) against ClumpSet's NumPy path, and their
physics: a free asymmetric clump conserves angular momentum and energy, clumps dropped on a
plane come to rest lying flat, members keep their distances, checkpoints continue bitwise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dem.bodies_clumps import ClumpSet, ClumpTemplate
from dem.interaction import Interaction
from dem.materials import single
from dem.simulation import Simulation

R = 2e-3  # m, member radius


def _bed(compiled: bool, n: int = 24, seed: int = 3) -> tuple[Simulation, ClumpSet]:
    """n wood pellets thrown into a box: random orientations, velocities and spins."""
    mat = single(youngs_modulus_pa=5e6, poisson_ratio=0.3, density_kg_m3=1000.0, cof=0.4, cor=0.4, corf=0.3)
    sim = Simulation(dt=2e-5, materials=mat, gravity=(0.0, 0.0, -9.81), parallel=False)
    sim.add_box((-0.03, -0.03, 0.0), (0.03, 0.03, 0.2), "wall")
    t = ClumpTemplate.wood_pellet(radius_m=R, density_kg_m3=1000.0)
    cs = ClumpSet(compiled=compiled)
    rng = np.random.default_rng(seed)
    for k in range(n):
        q = rng.normal(size=4)
        p = np.array([((k % 4) - 1.5) * 0.012, (((k // 4) % 4) - 1.5) * 0.012, 0.006 + 0.011 * (k // 16)])
        v = -0.5 * p / np.linalg.norm(p) + rng.normal(0, 0.1, 3)  # m/s, towards the middle of the floor
        cs.add(sim, t, p, 0, quat=q / np.linalg.norm(q), velocity=v, omega=rng.normal(0, 5, 3))
    sim.add_interaction(cs)
    return sim, cs


def _member_distances(sim: Simulation, cs: ClumpSet) -> np.ndarray:
    x = sim.state.x[cs.members].reshape(len(cs), -1, 3)
    return np.linalg.norm(x[:, :, None] - x[:, None, :], axis=-1)


class _Nothing(Interaction):
    """An interaction without forces: forces Simulation onto its Python step loop."""

    name = "nothing"


def test_compiled_clumps_equal_the_numpy_path_over_many_steps(monkeypatch):
    ref, cref = _bed(compiled=False)
    fast, cfast = _bed(compiled=True)
    mixed, cmixed = _bed(compiled=True)  # compiled update, stepped by the Python loop
    mixed.add_interaction(_Nothing())
    assert fast._compiled_clumps() is cfast and ref._compiled_clumps() is None
    assert mixed._compiled_clumps() is None
    d0 = _member_distances(fast, cfast)
    touched = np.zeros(len(cfast.members), bool)
    weight = fast.state.mass[cfast.members, None] * fast.gravity
    for _ in range(5):
        ref.step(400)
        mixed.step(400)
        # one compiled call per step(n): the Python update is not called (no row overflow here)
        with monkeypatch.context() as m:
            m.setattr(ClumpSet, "integrate", lambda *a: pytest.fail("Python update in the compiled loop"))
            fast.step(400)
        for sim in (fast, mixed):
            assert np.abs(sim.state.x - ref.state.x).max() < 1e-12
            assert np.abs(sim.state.v - ref.state.v).max() < 1e-9
            assert np.abs(sim.state.omega - ref.state.omega).max() < 1e-6
        assert np.abs(cfast.bodies.quat - cref.bodies.quat).max() < 1e-12
        assert np.abs(cfast.bodies.ang_mom - cref.bodies.ang_mom).max() < 1e-15
        touched |= np.abs(fast.state.force[cfast.members] - weight).max(1) > 1e-6  # N: in contact
    assert touched.sum() > 30  # of 96 members
    assert fast.ctl[1] > 20  # the list was rebuilt many times inside the compiled loop
    assert np.abs(_member_distances(fast, cfast) - d0).max() < 1e-12  # members never separate


def _kinked_rod() -> ClumpTemplate:
    """Four spheres of different radii in a bent row (an L): three distinct principal moments."""
    centres = np.array([[-3.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.2, 0.4, 0.0], [0.2, 2.6, 0.5]]) * 1e-3
    return ClumpTemplate.from_spheres(centres, np.array([1.0, 1.3, 1.6, 1.1]) * 1e-3, 1000.0, voxels=48)


def test_free_asymmetric_clump_conserves_momentum_and_energy():
    t = _kinked_rod()
    i1, i2, i3 = t.inertia
    assert i1 < 0.9 * i2 and i2 < 0.9 * i3  # asymmetric
    mat = single(youngs_modulus_pa=5e6, poisson_ratio=0.3, density_kg_m3=1000.0)
    sim = Simulation(dt=1e-5, materials=mat, gravity=(0.0, 0.0, 0.0), parallel=False)
    cs = ClumpSet()
    w0 = np.array([2.0, 60.0, 3.0])  # rad/s about (nearly) the unstable middle axis: it tumbles
    cs.add(sim, t, np.array([0.0, 0.0, 0.0]), 0, velocity=np.array([0.01, -0.02, 0.005]), omega=w0)
    sim.add_interaction(cs)
    b = cs.bodies
    l0, e0, p0 = b.ang_mom[0].copy(), cs.kinetic_energy(), b.pos[0].copy()
    d0 = _member_distances(sim, cs)
    energies, w_body = [], []
    for _ in range(40):
        sim.step(500)  # 0.2 s in all
        energies.append(cs.kinetic_energy())
        w_body.append(b.rotation_matrices()[0].T @ b.omega[0])
    assert np.abs(b.ang_mom[0] - l0).max() <= 1e-15 * np.abs(l0).max()
    assert np.abs(np.array(energies) / e0 - 1.0).max() < 1e-5
    assert np.abs(b.pos[0] - p0 - 0.2 * np.array([0.01, -0.02, 0.005])).max() < 1e-12
    assert np.ptp(np.array(w_body)[:, 1]) > 50.0  # the spin about the middle axis turned over
    # the members move with the body
    s = sim.state
    arm = s.x[cs.members] - b.pos[0]
    assert np.abs(s.v[cs.members] - b.vel[0] - np.cross(b.omega[0], arm)).max() < 1e-12
    assert np.abs(_member_distances(sim, cs) - d0).max() < 1e-12


def test_asymmetric_clump_falls_without_spinning():
    """Its members' equal masses are not centred on its centre of mass: their weights must still
    give no torque (gravity acts at the centre of mass)."""
    t = _kinked_rod()
    assert np.linalg.norm(t.offsets_m.mean(0)) > 1e-4  # members' centroid off the centre of mass
    for compiled in (True, False):
        mat = single(youngs_modulus_pa=5e6, poisson_ratio=0.3, density_kg_m3=1000.0)
        sim = Simulation(dt=1e-5, materials=mat, gravity=(0.0, 0.0, -9.81), parallel=False)
        cs = ClumpSet(compiled=compiled)
        cs.add(sim, t, np.array([0.0, 0.0, 1.0]), 0)
        sim.add_interaction(cs)
        sim.step(10000)  # 0.1 s of free fall
        assert np.abs(cs.bodies.ang_mom).max() < 1e-22
        # leapfrog: positions at whole steps, velocities half a step behind
        assert cs.bodies.pos[0, 2] == pytest.approx(1.0 - 0.5 * 9.81 * 0.1**2, abs=1e-12)
        assert cs.bodies.vel[0, 2] == pytest.approx(-9.81 * (10000 - 0.5) * 1e-5, rel=1e-9)


def test_clumps_dropped_on_a_plane_come_to_rest_lying_flat():
    mat = single(youngs_modulus_pa=5e6, poisson_ratio=0.3, density_kg_m3=1000.0, cof=0.5, cor=0.3, corf=0.3)
    sim = Simulation(dt=2e-5, materials=mat, gravity=(0.0, 0.0, -9.81), parallel=False)
    sim.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "wall")
    t = ClumpTemplate.wood_pellet(radius_m=R, density_kg_m3=1000.0)
    cs = ClumpSet()
    rng = np.random.default_rng(7)
    for k in range(6):  # far enough apart not to touch each other
        q = rng.normal(size=4)
        cs.add(sim, t, np.array([0.03 * k, 0.0, 0.012]), 0, quat=q / np.linalg.norm(q),
               omega=rng.normal(0, 10, 3))
    sim.add_interaction(cs)
    d0 = _member_distances(sim, cs)
    sim.step(15000)  # 0.3 s
    x = sim.state.x[cs.members]
    assert np.abs(x[:, 2] - R).max() < 5e-5  # every member on the floor (overlap ~ a few um)
    axis = cs.bodies.rotation_matrices()[:, :, 0]  # the rod's long axis in space
    assert np.abs(axis[:, 2]).max() < 0.02
    assert np.abs(cs.bodies.vel).max() < 1e-3
    assert np.abs(cs.bodies.omega).max() < 0.5  # rad/s: rolling friction stops the rods rolling
    assert np.abs(_member_distances(sim, cs) - d0).max() < 1e-12


def test_compiled_clump_checkpoint_continues_bitwise(tmp_path):
    sim, cs = _bed(compiled=True, n=16)
    sim.step(300)
    sim.save(tmp_path / "c.npz")
    sim.step(400)
    back = Simulation.load(tmp_path / "c.npz", interactions=[ClumpSet()])
    back.step(400)
    assert back._compiled_clumps() is not None
    assert np.array_equal(back.state.x, sim.state.x)
    assert np.array_equal(back.interactions[0].bodies.quat, cs.bodies.quat)
    assert math.isclose(back.interactions[0].kinetic_energy(), cs.kinetic_energy(), rel_tol=0, abs_tol=0)


def test_row_overflow_inside_the_compiled_clump_loop_finishes_the_step_as_the_python_loop(monkeypatch):
    ref, _ = _bed(compiled=False, n=16)
    fast, cfast = _bed(compiled=True, n=16)
    for sim in (ref, fast):
        sim.step(1500)  # the pellets have landed in a heap
        longest = int(sim.ctl[2])
        assert longest >= 3
        sim._alloc(sim._cap, longest - 1)  # rows one partner short: the next rebuild overflows
        sim.request_rebuild()
    ref.step(300)
    calls = []
    update = ClumpSet.integrate
    monkeypatch.setattr(cfast, "integrate", lambda sim, dt: (calls.append(dt), update(cfast, sim, dt)))
    fast.step(300)  # status 1 at the first step: grown, rebuilt and finished in Python, then compiled
    assert len(calls) == 1  # the one step finished in Python
    assert fast._k > longest - 1 and fast._k == ref._k
    assert np.abs(fast.state.x - ref.state.x).max() < 1e-12
