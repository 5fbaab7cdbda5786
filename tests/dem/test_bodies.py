"""Rigid bodies: the free asymmetric top, rounded-box and convex-mesh contact geometry against
slow twins, friction of a parcel on an incline, and multi-sphere clumps in the engine."""

from __future__ import annotations

import math

import numpy as np
import pytest
from naive import closest_point_convex_mesh_naive, rounded_box_contact_naive

from dem.bodies import RigidBodies, RoundedBox
from dem.bodies_clumps import ClumpSet, ClumpTemplate
from dem.kernels.rigid import sphere_convex_mesh, sphere_rounded_box
from dem.kernels.rigid_contact import box_sphere_forces
from dem.materials import Materials, single
from dem.scenes.effector import EffectorShape, ellipsoid_triangles, face_normals


def _euler_rk4(inertia: np.ndarray, w: np.ndarray, t: float, h: float = 1e-4) -> np.ndarray:
    """Body-frame angular velocity of a free top from Euler's equations (RK4, small steps)."""
    a, b, c = inertia

    def f(w: np.ndarray) -> np.ndarray:
        return np.array([(b - c) * w[1] * w[2] / a, (c - a) * w[2] * w[0] / b, (a - b) * w[0] * w[1] / c])

    for _ in range(int(round(t / h))):
        k1 = f(w)
        k2 = f(w + h / 2 * k1)
        k3 = f(w + h / 2 * k2)
        k4 = f(w + h * k3)
        w = w + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return w


def test_torque_free_asymmetric_top_conserves_momentum_and_energy():
    inertia = np.array([1.0, 2.0, 3.0])
    w0 = np.array([1.0, 0.2, 0.5])  # close to the unstable middle axis: a tumbling top
    bodies = RigidBodies()
    bodies.add(np.zeros(3), 1.0, inertia, omega=w0)
    l0 = bodies.ang_mom[0].copy()
    e0 = bodies.kinetic_energy()
    assert e0 == pytest.approx(0.5 * np.sum(inertia * w0**2), rel=1e-12)
    energies = []
    for _ in range(10000):  # 10 s at 1 ms
        bodies.drift(1e-3)
        energies.append(bodies.kinetic_energy())
    assert np.abs(bodies.ang_mom[0] - l0).max() == 0.0  # kept in the space frame
    rot = bodies.rotation_matrices()[0]
    assert np.abs(rot @ (inertia * (rot.T @ bodies.omega[0])) - l0).max() < 1e-12
    assert np.abs(np.array(energies) / e0 - 1).max() < 1e-5
    w_body = rot.T @ bodies.omega[0]
    assert np.abs(w_body - _euler_rk4(inertia, w0, 10.0)).max() < 2e-3
    assert np.abs(w_body - w0).max() > 0.3  # it did tumble


def test_rounded_box_contact_matches_slow_twin():
    rng = np.random.default_rng(1)
    half = np.array([0.19, 0.09, 0.04])
    rr = 0.01
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    centre = np.array([0.3, -0.1, 1.2])
    for _ in range(300):
        p = centre + rng.uniform(-0.3, 0.3, 3)
        rs = 0.02
        got = sphere_rounded_box(*p, rs, *centre, *q, *half, rr)
        want = rounded_box_contact_naive(p, rs, centre, q, half, rr)
        assert got[0] == pytest.approx(want[0], abs=1e-12)
        if got[0] > -0.05:
            assert np.allclose(got[1:4], want[1:4], atol=1e-9)


def test_convex_mesh_contact_matches_slow_twin_and_ellipsoid():
    shape = EffectorShape()
    tri = ellipsoid_triangles(shape)
    nrm = face_normals(tri)
    rng = np.random.default_rng(2)
    for _ in range(200):
        p = rng.uniform(-0.2, 0.2, 3)
        got = sphere_convex_mesh(*p, 0.02, tri, nrm)
        want = closest_point_convex_mesh_naive(p, 0.02, tri)
        if want[0] > 0:  # touching or inside: the exact overlap and normal
            assert got[0] == pytest.approx(want[0], abs=1e-12)
            assert np.allclose(got[1:], want[1:], atol=1e-9)
        else:  # apart: a face plane's distance, a lower bound of the true distance
            assert want[0] - 1e-12 <= got[0] <= 0.0
    assert inside_count(tri, nrm, rng) > 0
    # above the top vertex (0, 0, c): the overlap is r - (z - c), the normal +z
    c = shape.semi_axes_m[2]
    got = sphere_convex_mesh(0.0, 0.0, c + 0.015, 0.02, tri, nrm)
    assert got[0] == pytest.approx(0.005, abs=1e-12)
    assert np.allclose(got[1:], (0, 0, 1), atol=1e-12)


def inside_count(tri: np.ndarray, nrm: np.ndarray, rng: np.random.Generator) -> int:
    """How many of 200 random points lie inside the mesh (the test covers that branch too)."""
    p = rng.uniform(-0.05, 0.05, (200, 3))
    return int(np.sum(np.all(np.einsum("pk,tk->pt", p, nrm) < np.einsum("tk,tk->t", tri[:, 0], nrm), 1)))


def _incline_bed(angle: float, d: float = 0.02) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frozen spheres on a plane through the origin tilted by ``angle`` about Y: (centres,
    the plane's normal, the rotation)."""
    gx, gy = np.meshgrid((np.arange(40) - 19.5) * d, (np.arange(20) - 9.5) * d, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], 1)
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return pts @ rot.T, rot[:, 2], rot


@pytest.mark.parametrize("angle_deg", [25.0, 40.0])
def test_parcel_on_incline_sticks_or_slides_with_coulomb_friction(angle_deg):
    """A 0.7 kg parcel on a frozen incline of spheres (mu = 0.6): below atan(mu) = 31 deg it
    stays put, above it slides with a = g (sin a - mu cos a)."""
    angle = math.radians(angle_deg)
    mat = Materials(default_cof=0.6, default_cor=0.055)
    mat.add_type("bed", 5e6, 0.3, 1000.0)
    mat.add_type("parcel", 5e6, 0.3, 1000.0)
    table = np.ascontiguousarray(mat.pair_table())
    x, normal, _ = _incline_bed(angle)
    n = len(x)
    r = np.full(n, 0.01)
    mass = np.full(n, 1e-3)
    flags = np.ones(n, np.uint8)
    z = np.zeros((n, 3))
    shape = RoundedBox((0.2, 0.1, 0.05), 0.7, 0.005)
    bodies = RigidBodies()
    c, s = math.cos(angle), math.sin(angle)
    quat = np.array([math.cos(angle / 2), 0.0, math.sin(angle / 2), 0.0])  # the parcel lies on the slope
    bodies.add_rounded_box(shape, normal * (0.01 + 0.025 - 2e-4), 1, quat=quat)
    hist = np.zeros((1, n, 6))
    g = np.array([0.0, 0.0, -9.81])
    dt = 2e-5
    f, t = np.zeros((n, 3)), np.zeros((n, 3))
    cand, ncand = np.arange(n, dtype=np.int32)[None, :].copy(), np.array([n])

    def forces() -> None:
        bodies.force[:] = bodies.mass[:, None] * g
        bodies.torque[:] = 0.0
        box_sphere_forces(x, z, z, r, mass, np.zeros(n, np.int32), flags, bodies.pos, bodies.quat, bodies.vel,
                          bodies.omega, bodies.mass, bodies.core, bodies.rounding, bodies.bound, bodies.mtype,
                          table, hist, cand, ncand, dt, f, t, bodies.force, bodies.torque)

    forces()
    downhill = np.array([c, 0.0, -s])
    speeds = []
    for k in range(15000):  # 0.3 s
        bodies.kick(0.5 * dt)
        bodies.drift(dt)
        forces()
        bodies.kick(0.5 * dt)
        if k % 1000 == 999:
            speeds.append(float(bodies.vel[0] @ downhill))
    if angle_deg < 31:
        assert abs(speeds[-1]) < 1e-3
    else:
        acc = (speeds[-1] - speeds[4]) / (0.02 * (len(speeds) - 5))
        assert acc == pytest.approx(9.81 * (s - 0.6 * c), rel=0.05)


def test_wood_pellet_template_mass_properties():
    t = ClumpTemplate.wood_pellet(radius_m=2e-3, density_kg_m3=1000.0)
    # four spheres of r spaced r apart: a capsule-like rod 5 r long; its volume by inclusion-exclusion
    r = 2e-3
    lens = math.pi * (4 * r + r) * (2 * r - r) ** 2 / 12  # lens of two spheres at distance r
    volume = 4 * 4 / 3 * math.pi * r**3 - 3 * lens
    assert t.mass_kg == pytest.approx(1000.0 * volume, rel=0.01)
    # the rod lies along the principal axis of the smallest moment (eigh sorts ascending)
    assert np.allclose(np.sort(np.abs(t.offsets_m[:, 0])), [0.5 * r, 0.5 * r, 1.5 * r, 1.5 * r], atol=1e-6)
    assert np.abs(t.offsets_m[:, 1:]).max() < 1e-6
    assert t.inertia[0] < t.inertia[1] == pytest.approx(t.inertia[2], rel=0.02)


def test_clump_in_engine_falls_flat_and_stays_rigid():
    from dem.simulation import Simulation

    mat = single(youngs_modulus_pa=5e6, poisson_ratio=0.3, density_kg_m3=1000.0, cof=0.3, cor=0.3)
    sim = Simulation(dt=1e-5, materials=mat, gravity=(0.0, 0.0, -9.81))
    sim.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "wall")
    t = ClumpTemplate.wood_pellet(radius_m=2e-3, density_kg_m3=1000.0)
    clumps = ClumpSet()
    tilt = 0.3  # rad: it lands on one end and tips over
    q = np.array([math.cos(tilt / 2), 0.0, math.sin(tilt / 2), 0.0])
    clumps.add(sim, t, np.array([0.0, 0.0, 0.01]), "particle", quat=q)
    sim.add_interaction(clumps)
    members = clumps.members
    d0 = np.linalg.norm(sim.state.x[members[0]] - sim.state.x[members[-1]])
    sim.step(20000)  # 0.2 s
    x = sim.state.x[members]
    assert np.linalg.norm(x[0] - x[-1]) == pytest.approx(d0, rel=1e-9)  # rigid
    assert np.abs(x[:, 2] - 2e-3).max() < 1e-4  # all four spheres on the floor: lying flat
    assert np.linalg.norm(clumps.bodies.vel[0]) < 1e-2
    assert np.all(sim.state.flags[members] == 2)
    assert len(set(sim.state.body_id[members])) == 1


def test_parcels_in_the_engine_rest_on_a_plane_on_each_other_and_carry_a_sphere():
    """Two parcels dropped on the floor, one onto the other, and a ball onto the top one:
    they come to rest at the heights of the stacked boxes (within the small Hertz overlaps)."""
    from dem.bodies_parcels import ParcelSet
    from dem.simulation import Simulation

    mat = Materials(default_cof=0.3, default_cor=0.3)
    mat.add_type("parcel", 5e6, 0.3, 1000.0)
    mat.add_type("ball", 5e6, 0.3, 1000.0)
    mat.add_type("floor", 5e6, 0.3, 1000.0)
    sim = Simulation(dt=5e-5, materials=mat, gravity=(0.0, 0.0, -9.81))
    sim.add_plane((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), "floor")
    parcels = ParcelSet()
    shape = RoundedBox((0.2, 0.1, 0.05), 0.7, 0.005)
    parcels.add(sim, shape, (0.0, 0.0, 0.03), "parcel")
    parcels.add(sim, shape, (0.01, 0.005, 0.09), "parcel")
    sim.add_particles(np.array([[0.0, 0.0, 0.14]]), 0.01, "ball")
    sim.add_interaction(parcels)
    sim.step(12000)  # 0.6 s
    z = parcels.bodies.pos[:, 2]
    # the bottom parcel stands on four corners (spheres of the rounding radius): Hertz overlap
    weight = 9.81 * (2 * 0.7 + sim.state.mass[0])
    estar = 5e6 / (2 * (1 - 0.3**2))
    hertz = (weight / 4 / (4 / 3 * estar * math.sqrt(0.005))) ** (2 / 3)
    assert z[0] == pytest.approx(0.025 - hertz, abs=0.05 * hertz)
    assert 0.0 < z[0] + 0.05 - z[1] < 5e-4  # on the other parcel's face, sunk by less than 0.5 mm
    assert 0.0 < z[1] + 0.035 - sim.state.x[0, 2] < 5e-4  # the ball on top
    assert np.abs(parcels.bodies.vel).max() < 5e-3 and np.abs(sim.state.v).max() < 5e-3
    # both lie flat: their z axes stay vertical
    for rot in parcels.bodies.rotation_matrices():
        assert rot[2, 2] > 0.999
