"""Sphere-mesh contact physics: a mesh face equals an analytic plane, shared edges count once,
edges and corners give the Hertz response, the mesh's velocity enters friction, the load on
the mesh is reported, and the contact history survives a checkpoint."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from naive import naive_mesh_forces

from dem import materials
from dem.errors import DemError, DemWarning
from dem.geometry import stl_shapes
from dem.geometry.mesh import TriangleMesh, add_mesh, rotation_matrix
from dem.simulation import Simulation
from dem.state import ParticleState

G = 9.81


def _mat(**kw) -> materials.Materials:
    args = {"youngs_modulus_pa": 5e7, "poisson_ratio": 0.3, "density_kg_m3": 2500.0, "cof": 0.4, "cor": 0.5,
            "corf": 0.0}
    args.update(kw)
    return materials.single(**args)


def _rest_overlap(sim: Simulation, r: float) -> float:
    """Static Hertz overlap of a sphere of radius r resting on the wall type (1) under gravity."""
    m = 2500.0 * 4.0 / 3.0 * math.pi * r**3
    estar = sim.pair_table[0, 1, materials.P_ESTAR]
    return (m * G / (4.0 / 3.0 * estar * math.sqrt(r))) ** (2.0 / 3.0)


def _pair(wall: str, *, mat=None, dt=2e-6, x, v=(0, 0, 0), omega=(0, 0, 0), r=0.005, gravity=(0, 0, -G),
          plane_kw=None, mesh_motion=None, cells=3):
    """One sphere on either an analytic plane z = 0 or a flat mesh z = 0 of cells x cells squares."""
    sim = Simulation(dt=dt, materials=mat or _mat(), gravity=gravity)
    sim.add_particles([x], r, v=[v], omega=[omega])
    if wall == "plane":
        sim.add_plane((0, 0, 0), (0, 0, 1), 1, **(plane_kw or {}))
        return sim, None
    mesh = TriangleMesh(*stl_shapes.rectangle((0, 0, 0), (0.3, 0.3), nx=cells, ny=cells), material_type=1,
                        origin=(0, 0, 0))
    if mesh_motion:
        mesh.set_motion(**mesh_motion)
    sim.add_geometry(mesh)
    return sim, mesh


def _trajectory(sim: Simulation, blocks: int, per_block: int) -> np.ndarray:
    out = []
    for _ in range(blocks):
        sim.step(per_block)
        st = sim.state
        out.append(np.concatenate([st.x[0], st.v[0], st.omega[0]]))
    return np.array(out)


def test_oblique_impact_on_a_mesh_equals_the_analytic_plane():
    kw = {"x": (0.0499, 0.0003, 0.0052), "v": (0.3, -0.1, -0.5), "omega": (10.0, 20.0, -30.0),
          "mat": _mat(corf=0.2)}
    a = _trajectory(_pair("plane", **kw)[0], 150, 20)
    sim, mesh = _pair("mesh", **kw)
    b = _trajectory(sim, 150, 20)
    assert a[:, 2].min() < 0.005 and a[-1, 5] > 0  # it hit, and it bounced
    scale = np.abs(a).max(axis=0)
    assert np.all(np.abs(a - b) <= 1e-9 * scale)


def test_rolling_across_shared_edges_feels_no_double_force():
    r = 0.005
    probe = _pair("plane", x=(0, 0, 0))[0]
    z0 = r - _rest_overlap(probe, r)
    kw = {"x": (-0.04, 0.013, z0), "v": (0.5, 0.2, 0.0), "mat": _mat(cor=0.3, cof=0.9), "dt": 5e-6}
    plane, _ = _pair("plane", **kw)
    sim, mesh = _pair("mesh", cells=100, **kw)  # 3 mm squares: it crosses edges, diagonals, corners
    weight = 2500.0 * 4.0 / 3.0 * math.pi * r**3 * G
    fz, fz_plane, tris = [], [], set()
    for _ in range(5000):
        plane.step(1)
        sim.step(1)
        fz.append(-mesh.force[2])
        fz_plane.append(plane.state.force[0, 2] + weight)
        tris.update(mesh.contacts()[1].tolist())
        assert mesh.n_contacts == 1
    fz, fz_plane = np.array(fz), np.array(fz_plane)
    assert len(tris) >= 6  # several triangles, so several shared edges and diagonals crossed
    assert np.max(np.abs(fz - weight)) < 1e-6 * weight  # resting: the normal force stays m g
    assert np.max(np.abs(fz - fz_plane)) < 1e-9 * weight
    assert np.allclose(sim.state.v[0], plane.state.v[0], rtol=0, atol=1e-9)
    assert sim.state.v[0, 0] == pytest.approx(5 / 7 * 0.5, rel=0.02)  # it rolls (history kept across edges)


def _hertz(r, rho, estar, v):
    m = rho * 4.0 / 3.0 * math.pi * r**3
    dmax = (15.0 * m * v * v / (16.0 * estar * math.sqrt(r))) ** 0.4
    fmax = 4.0 / 3.0 * estar * math.sqrt(r) * dmax**1.5
    tc = 2.868 * (m * m / (r * estar * estar * v)) ** 0.2
    return dmax, fmax, tc


@pytest.mark.parametrize("feature", ["edge", "corner"])
def test_impact_on_a_box_edge_or_corner_gives_the_hertz_response(feature):
    # Chung and Ooi test 2: R = 10 mm, E = 48 GPa, nu = 0.2, rho = 2800, 0.2 m/s; a rigid wall
    r, rho, speed = 0.01, 2800.0, 0.2
    mat = materials.Materials(default_cof=0.0, default_cor=1.0)
    mat.add_type("sphere", 48e9, 0.2, rho)
    mat.add_type("rigid", 1e25, 0.2, rho)
    dt = 1e-7
    sim = Simulation(dt=dt, materials=mat, gravity=(0, 0, 0))
    box = TriangleMesh(*stl_shapes.box((-0.05, -0.05, -0.05), (0.0, 0.0, 0.0)), material_type=1)
    sim.add_geometry(box)
    d = np.array([1.0, 1.0, 0.0] if feature == "edge" else [1.0, 1.0, 1.0])
    d /= np.linalg.norm(d)
    # at mid-height of the vertical edge x = y = 0, or at the corner (0, 0, 0)
    point = np.array([0.0, 0.0, -0.025]) if feature == "edge" else np.zeros(3)
    sim.add_particles([point + (r + 1e-6) * d], r, v=[-speed * d])
    overlaps, forces, touching = [], [], 0
    for _ in range(2000):
        sim.step(1)
        x = sim.state.x[0] - point
        dist = np.linalg.norm(x - (x[2] * np.array([0, 0, 1.0]) if feature == "edge" else 0.0))
        overlaps.append(r - dist)
        forces.append(np.linalg.norm(sim.state.force[0]))
        if forces[-1] > 0:
            touching += 1
            assert box.n_contacts == 1  # two (or three) triangles' edges/corners count once
    dmax, fmax, tc = _hertz(r, rho, sim.pair_table[0, 1, materials.P_ESTAR], speed)
    assert dmax == pytest.approx(5.994e-6, rel=2e-3) and fmax == pytest.approx(97.83, rel=2e-3)
    assert max(overlaps) == pytest.approx(dmax, rel=0.01)
    assert max(forces) == pytest.approx(fmax, rel=0.01)
    assert touching * dt == pytest.approx(tc, rel=0.01)
    assert np.dot(sim.state.v[0], d) == pytest.approx(speed, rel=0.01)  # e = 1: it leaves as it came
    assert np.linalg.norm(np.cross(sim.state.v[0], d)) < 1e-9  # straight back along the feature normal


def test_a_sliding_plate_drags_a_sphere_into_rolling_at_two_sevenths():
    r, belt, mu = 0.005, 0.1, 0.4
    probe = _pair("plane", x=(0, 0, 0))[0]
    z0 = r - _rest_overlap(probe, r)
    kw = {"x": (0.0, 0.0, z0), "mat": _mat(cof=mu, cor=0.3), "dt": 5e-6}
    plane, _ = _pair("plane", plane_kw={"velocity": (belt, 0.0, 0.0)}, **kw)
    sim, mesh = _pair("mesh", mesh_motion={"velocity": (belt, 0.0, 0.0)}, **kw)
    t_roll = 2.0 * belt / (7.0 * mu * G)  # analytic end of sliding
    n_half = int(0.5 * t_roll / 5e-6)
    sim.step(n_half // 2)
    v1 = sim.state.v[0, 0]
    sim.step(n_half // 2)
    v2 = sim.state.v[0, 0]
    plane.step(2 * (n_half // 2))
    # sliding: the plate pulls it along at mu g
    assert (v2 - v1) / (n_half // 2 * 5e-6) == pytest.approx(mu * G, rel=0.005)
    sim.step(3 * n_half)
    plane.step(3 * n_half)
    assert sim.state.v[0, 0] == pytest.approx(2.0 / 7.0 * belt, rel=0.02)
    assert -sim.state.omega[0, 1] * r == pytest.approx(5.0 / 7.0 * belt, rel=0.02)  # spun backwards
    assert mesh.origin[0] == pytest.approx(sim.time * belt, rel=1e-12)
    assert np.allclose(sim.state.v[0], plane.state.v[0], rtol=0, atol=1e-9)
    assert np.allclose(sim.state.omega[0], plane.state.omega[0], rtol=0, atol=1e-7)


def test_a_rotating_mesh_disc_equals_a_rotating_plane():
    r, w = 0.005, 3.0
    probe = _pair("plane", x=(0, 0, 0))[0]
    z0 = r - _rest_overlap(probe, r)
    kw = {"x": (0.05, 0.02, z0), "mat": _mat(cof=0.3, cor=0.3, corf=0.05), "dt": 5e-6}
    plane, _ = _pair("plane", plane_kw={"omega_rad_s": w}, **kw)
    sim, mesh = _pair("mesh", mesh_motion={"angular_velocity": (0.0, 0.0, w), "origin": (0, 0, 0)}, **kw)
    sim.step(50)
    plane.step(50)
    v = sim.state.v[0]
    tangential = np.cross([0, 0, 1.0], sim.state.x[0])
    cos = np.dot(v, tangential) / np.linalg.norm(v) / np.linalg.norm(tangential)
    assert cos > math.cos(math.radians(1.0))  # dragged along omega x r
    sim.step(2000)
    plane.step(2000)
    assert np.allclose(sim.state.x[0], plane.state.x[0], rtol=0, atol=1e-12)
    assert np.allclose(sim.state.v[0], plane.state.v[0], rtol=0, atol=1e-9)
    assert mesh.rotation[0, 1] == pytest.approx(-math.sin(w * 2050 * 5e-6), abs=1e-12)


def test_load_on_the_mesh_is_the_reaction_with_its_torque_about_the_origin():
    r = 0.005
    probe = _pair("plane", x=(0, 0, 0))[0]
    z0 = r - _rest_overlap(probe, r)
    sim, mesh = _pair("mesh", x=(0.06, -0.03, z0), mat=_mat(cor=0.3))
    sim.step(200)
    weight = 2500.0 * 4.0 / 3.0 * math.pi * r**3 * G
    assert mesh.force == pytest.approx([0.0, 0.0, -weight], rel=1e-6, abs=1e-9 * weight)
    # the load acts at the contact point (0.06, -0.03, 0) about the origin (0, 0, 0)
    assert mesh.torque == pytest.approx(np.cross([0.06, -0.03, 0.0], [0, 0, -weight]), rel=1e-5,
                                        abs=1e-9 * weight)


def _box_sim(mesh_box: TriangleMesh | None, seed: int = 5, n: int = 40) -> Simulation:
    sim = Simulation(dt=5e-6, materials=_mat(cof=0.5, cor=0.4, corf=0.1))
    rng = np.random.default_rng(seed)
    grid = np.stack(np.meshgrid(*[np.arange(4)] * 3, indexing="ij"), -1).reshape(-1, 3)[:n]
    x = 0.0055 + grid * 0.0105 + rng.uniform(-3e-4, 3e-4, size=(n, 3))
    v = rng.normal(scale=0.1, size=(n, 3)) - [0, 0, 0.3]
    sim.add_particles(x, rng.uniform(0.004, 0.005, size=n), v=v)
    if mesh_box is not None:
        sim.add_geometry(mesh_box)
    return sim


def test_checkpoint_continues_bitwise_with_the_mesh_history(tmp_path):
    def new_box():
        box = TriangleMesh(*stl_shapes.box((0, 0, 0), (0.045, 0.045, 0.06), open_top=True, divisions=2),
                           material_type=1, name="box")
        box.set_motion(velocity=(0.0, 0.0, 0.0), angular_velocity=(0.0, 0.0, 0.4))
        return box

    ref = _box_sim(new_box())
    ref.step(6000)
    sim = _box_sim(new_box())
    sim.step(3000)
    mesh = sim.geometries[0]
    assert mesh.n_contacts >= 2 and np.any(mesh.history()[:, :3] != 0)  # saved mid-contact
    sim.save(tmp_path / "ck.npz")
    back = Simulation.load(tmp_path / "ck.npz", geometries=[new_box()])
    back.step(3000)
    assert np.array_equal(back.state.x, ref.state.x)
    assert np.array_equal(back.state.omega, ref.state.omega)
    assert np.array_equal(back.geometries[0].history(), ref.geometries[0].history())
    assert np.array_equal(back.geometries[0].vertices, ref.geometries[0].vertices)


def test_add_mesh_from_an_stl_in_millimetres(tmp_path):
    v, f = stl_shapes.ellipsoid((0, 0, 0), (30.0, 20.0, 10.0), subdivisions=2)  # mm
    path = stl_shapes.write_stl(tmp_path / "effector.stl", v, f)
    sim = Simulation(dt=5e-6, materials=_mat(cor=0.5), gravity=(0, 0, 0))
    sim.add_particles([[0.0, 0.0, -0.0115]], 0.001)  # 0.5 mm below the effector's lowest point
    eff = add_mesh(sim, path, material_type="wall", scale=1e-3,
                   motion=lambda t: (np.array([0.0, 0.0, -0.2 * t]), rotation_matrix((0, 0, 1), 0.3 * t)))
    assert eff.name == "effector" and eff.material_type == 1
    assert eff.vertices[:, 2].min() == pytest.approx(-0.010, abs=1e-12)
    push = 0.0
    for _ in range(100):
        sim.step(10)
        push = max(push, eff.force[2])
    assert eff.velocity[2] == pytest.approx(-0.2, rel=1e-9)
    assert eff.angular_velocity[2] == pytest.approx(0.3, rel=1e-6)
    assert push > 0  # the particle pushed back up on the effector
    # hit by a wall at -0.2 m/s with e = 0.5: it leaves at -(1 + e) 0.2 = -0.3 m/s
    assert sim.state.v[0, 2] == pytest.approx(-0.3, rel=0.02)


def test_compute_forces_does_not_advance_the_mesh_history():
    r = 0.005
    probe = _pair("plane", x=(0, 0, 0))[0]
    z0 = r - _rest_overlap(probe, r)
    # a plate creeping under the sphere loads its friction spring step by step (it sticks)
    sim, mesh = _pair("mesh", x=(0.01, 0.0, z0), mat=_mat(cof=0.9, cor=0.3),
                      mesh_motion={"velocity": (1e-4, 0, 0)})
    sim.step(100)
    before = mesh.history().copy()
    assert np.linalg.norm(before[0, :3]) > 1e-9  # a tangential spring is loaded
    for _ in range(3):
        sim.compute_forces()  # the setup pass: dt = 0
    tol = 1e-12 * np.linalg.norm(before)
    assert np.max(np.abs(mesh.history() - before)) <= tol
    sim.step(1)  # a real step does move the spring
    assert np.max(np.abs(mesh.history() - before)) > 1e3 * tol
    with pytest.raises(DemError, match="motion has unknown keys \\['speed'\\]"):
        TriangleMesh(*stl_shapes.rectangle((0, 0, 0), (1, 1)), motion={"speed": 1.0})
    moving = TriangleMesh(*stl_shapes.rectangle((0, 0, 0), (1, 1)), motion={"velocity": (0, 0, 1.0)})
    assert np.array_equal(moving.velocity, [0, 0, 1.0])


@pytest.mark.parametrize("parallel", [False, True])
def test_forces_on_a_moving_rotating_mesh_match_the_slow_twin(parallel):
    mat = materials.single(youngs_modulus_pa=5e7, poisson_ratio=0.3, cof=0.3, cor=0.4, corf=0.2,
                           cohesion_j_m3=2e3)
    mesh = TriangleMesh(*stl_shapes.ellipsoid((0, 0, 0), (0.05, 0.03, 0.02), subdivisions=1), material_type=1)
    mesh.set_pose((0.01, -0.02, 0.03), rotation_matrix((1, 1, 0), 0.6))
    mesh.set_motion(velocity=(0.2, -0.1, 0.05), angular_velocity=(1.0, -2.0, 3.0))
    rng = np.random.default_rng(4)
    n = 200
    world = mesh.vertices
    x = world[rng.integers(0, len(world), n)] + rng.normal(scale=0.004, size=(n, 3))
    radius = rng.uniform(0.002, 0.006, n)
    mass = 2500.0 * 4.0 / 3.0 * math.pi * radius**3
    v, w = rng.normal(scale=0.3, size=(n, 3)), rng.normal(scale=20.0, size=(n, 3))
    st = ParticleState()
    st.add(x, radius, mass, np.zeros(n, dtype=np.int32), v=v, omega=w)
    sim = SimpleNamespace(state=st, dt=1e-5, time=0.0, materials=mat, parallel=parallel, _forces_ready=True)
    mesh.add_forces(sim)
    force, torque, f_mesh, t_mesh = naive_mesh_forces(
        x, v, w, radius, mass, st.mtype, world, mesh.faces, mesh.origin, mesh.velocity, mesh.angular_velocity,
        1, mat.pair_table(), 1e-5, True)
    assert mesh.n_contacts > 80 and np.count_nonzero(np.any(force != 0, axis=1)) > 80
    assert np.allclose(st.force, force, rtol=0, atol=1e-9 * np.abs(force).max())
    assert np.allclose(st.torque, torque, rtol=0, atol=1e-9 * np.abs(torque).max())
    assert np.allclose(mesh.force, f_mesh, rtol=0, atol=1e-9 * np.abs(force).max())
    assert np.allclose(mesh.torque, t_mesh, rtol=0, atol=1e-9 * np.abs(t_mesh).max())


def test_a_mesh_far_finer_than_the_particles_warns():
    sim = Simulation(dt=1e-6, materials=_mat(), gravity=(0, 0, 0))
    sim.add_particles([[0.0, 0.0, 0.0019]], 0.002)  # sunk 0.1 mm into 0.1 mm squares: ~250 triangles
    mesh = TriangleMesh(*stl_shapes.rectangle((0, 0, 0), (0.01, 0.01), nx=100, ny=100), material_type=1)
    sim.add_geometry(mesh)
    with pytest.warns(DemWarning, match="touch more triangles than the kernel keeps"):
        sim.step(1)
    assert mesh.overflow_count >= 1


def test_checkpoint_with_a_motion_function_continues_bitwise(tmp_path):
    def press(t):  # a plate coming down at 5 cm/s onto a sphere on the floor, turning at 2 rad/s
        return np.array([0.0, 0.0, 0.0101 - 0.05 * t]), rotation_matrix((0, 0, 1), 2.0 * t)

    def build(motion=press):
        sim = Simulation(dt=5e-6, materials=_mat(cof=0.5, cor=0.5, corf=0.1))
        sim.add_plane((0, 0, 0), (0, 0, 1), 1)
        sim.add_particles([[0.004, 0.0, 0.005]], 0.005)
        plate = TriangleMesh(*stl_shapes.rectangle((0, 0, 0), (0.04, 0.04), nx=2, ny=2), material_type=1,
                             origin=(0, 0, 0), motion=motion)
        sim.add_geometry(plate)
        return sim, plate

    ref, ref_plate = build()
    ref.step(1200)
    sim, plate = build()
    sim.step(600)
    assert plate.n_contacts == 1 and abs(plate.force[2]) > 0  # pressing at the save
    sim.save(tmp_path / "ck.npz")
    _, fresh = build()
    back = Simulation.load(tmp_path / "ck.npz", geometries=[fresh])
    back.step(600)
    assert np.array_equal(back.state.x, ref.state.x) and np.array_equal(back.state.omega, ref.state.omega)
    assert np.array_equal(fresh.vertices, ref_plate.vertices)
    _, bare = build(motion=None)
    with pytest.warns(DemWarning, match="moving by a motion function"):
        Simulation.load(tmp_path / "ck.npz", geometries=[bare])


def test_a_rotating_mesh_drum_carries_a_sphere_like_the_analytic_drum():
    # the drum of reference 5.4.1 (210 mm, 10 rpm, axis y) as 96 facets whose apothem is the radius
    n_seg, radius, rpm, r = 96, 0.105, 10.0, 0.004
    w = rpm * 2.0 * math.pi / 60.0
    v, f = stl_shapes.cylinder(radius / math.cos(math.pi / n_seg), -0.05, 0.05, segments=n_seg)
    # axis z -> y, and a facet centre (local angle pi / n) turned to the bottom (-z)
    turn = rotation_matrix((0, 0, 1), -math.pi / 2 - math.pi / n_seg)
    pose = rotation_matrix((1, 0, 0), -math.pi / 2) @ turn
    mat = _mat(cof=0.8, cor=0.3)
    sims = []
    for kind in ("cylinder", "mesh"):
        sim = Simulation(dt=5e-6, materials=mat)
        sim.add_particles([[0.0, 0.0, -radius + r - 2e-6]], r)
        if kind == "cylinder":
            sim.add_cylinder((0, 0, 0), (0, 1, 0), radius, 1, inside=True, omega_rad_s=w)
        else:
            drum = TriangleMesh(v, f, material_type=1, origin=(0, 0, 0))
            drum.set_pose((0, 0, 0), pose)
            drum.set_motion(angular_velocity=(0.0, w, 0.0))
            sim.add_geometry(drum)
            assert drum.vertices[:, 2].min() == pytest.approx(-radius, rel=1e-12)  # a flat bottom facet
        sims.append(sim)
    for sim in sims:
        sim.step(1600)  # 8 ms: dragged along by friction until it rolls (after ~4 ms)
    a, b = sims
    # the wall moves at omega x r = -w R x at the bottom; the sphere rolls at 2/7 of it, as on a belt
    assert a.state.v[0, 0] == pytest.approx(-2.0 / 7.0 * w * radius, rel=0.05)
    # the same to within the faceting: the facet under the sphere has turned with the drum by
    # w t = 8 mrad where the cylinder's normal at the sphere has turned by ~2 mrad
    assert np.allclose(b.state.v[0], a.state.v[0], rtol=0, atol=0.007 * w * radius)
    assert np.allclose(b.state.x[0], a.state.x[0], rtol=0, atol=4e-6)
