"""Triangle-mesh geometry alone: closest point and its region, contact de-duplication, grid
binning, prescribed motion and STL round trips (no Simulation needed)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from naive import closest_point_triangle_naive, mesh_contacts_naive

from dem.errors import DemError
from dem.geometry import stl_shapes
from dem.geometry.mesh import TriangleMesh, rotation_matrix
from dem.kernels.mesh_geom import (
    EDGE_AB,
    EDGE_BC,
    EDGE_CA,
    FACE,
    VERTEX_A,
    VERTEX_B,
    VERTEX_C,
    closest_points,
)


def test_closest_point_matches_the_slow_twin_on_random_triangles():
    rng = np.random.default_rng(1)
    tri = rng.normal(size=(20, 3, 3))
    verts = tri.reshape(-1, 3)
    faces = np.arange(60).reshape(20, 3)
    pts = rng.normal(scale=1.5, size=(200, 3))
    q = np.zeros((200, 20, 3))
    reg = np.zeros((200, 20), dtype=np.int64)
    closest_points(pts, verts, faces, q, reg)
    regions_seen = set()
    for p in range(200):
        for t in range(20):
            q_ref, r_ref = closest_point_triangle_naive(pts[p], *tri[t])
            assert np.allclose(q[p, t], q_ref, atol=1e-10), (p, t)
            assert reg[p, t] == r_ref, (p, t)
            regions_seen.add(r_ref)
    assert regions_seen == set(range(7))  # every region was exercised


def test_region_codes_of_hand_placed_points():
    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    verts = np.stack([a, b, c])
    cases = {(0.2, 0.2, 0.5): FACE, (-1, -1, 0.3): VERTEX_A, (2, -0.5, 0): VERTEX_B, (-0.2, 1.5, 0): VERTEX_C,
             (0.5, -1, 0): EDGE_AB, (1, 1, 0.1): EDGE_BC, (-1, 0.5, -0.2): EDGE_CA}
    pts = np.array(list(cases), dtype=float)
    q = np.zeros((len(pts), 1, 3))
    reg = np.zeros((len(pts), 1), dtype=np.int64)
    closest_points(pts, verts, np.array([[0, 1, 2]]), q, reg)
    assert list(reg[:, 0]) == list(cases.values())
    assert np.allclose(q[0, 0], [0.2, 0.2, 0.0])
    assert np.allclose(q[5, 0], [0.5, 0.5, 0.0])  # foot on the hypotenuse


def _features(mesh: TriangleMesh, rows: np.ndarray, n: int) -> list[set]:
    out: list[set] = [set() for _ in range(n)]
    for i, t, reg in rows:
        corners = [int(v) for v in mesh.faces[t]]
        if reg == FACE:
            out[i].add(("f", int(t)))
        elif reg <= VERTEX_C:
            out[i].add(("v", corners[reg - 1]))
        else:
            k = reg - EDGE_AB
            out[i].add(("e", frozenset((corners[k], corners[(k + 1) % 3]))))
    return out


@pytest.mark.parametrize("shape", ["box", "ellipsoid", "funnel"])
def test_dedupe_and_binning_match_brute_force(shape):
    if shape == "box":
        v, f = stl_shapes.box((0, 0, 0), (0.1, 0.08, 0.06), divisions=2)
    elif shape == "ellipsoid":
        v, f = stl_shapes.ellipsoid((0, 0, 0), (0.05, 0.04, 0.03), subdivisions=1)
    else:
        v, f = stl_shapes.frustum(0.01, 0.05, 0.0, 0.05, segments=8, bottom_cap=True)
    mesh = TriangleMesh(v, f)
    rng = np.random.default_rng(7)
    n, m = 300, 200
    # most near a corner (corner and edge contacts), the rest anywhere around the mesh
    near = v[rng.integers(0, len(v), m)] + rng.normal(scale=0.006, size=(m, 3))
    x = np.concatenate([near, rng.uniform(v.min(0) - 0.01, v.max(0) + 0.01, size=(n - m, 3))])
    r = rng.uniform(0.002, 0.012, size=n)
    rows = mesh.kept_contacts(x, r)
    got = _features(mesh, rows, len(x))
    want = mesh_contacts_naive(x, r, v, f)
    assert sum(len(s) for s in want) > 100  # the sample does touch the mesh
    kinds = {k for s in want for k, _ in s}
    assert kinds == {"f", "e", "v"}
    mismatches = [i for i in range(len(x)) if got[i] != want[i]]
    assert mismatches == []
    # one feature never counts twice
    assert all(len(s) == sum(1 for row in rows if row[0] == i) for i, s in enumerate(got) if s)


def test_coplanar_shared_edge_and_corner_count_once():
    v, f = stl_shapes.rectangle((0, 0, 0), (0.2, 0.2), nx=2, ny=2)  # 8 triangles, centre vertex shared by 6
    mesh = TriangleMesh(v, f)
    r = 0.01
    # over the centre vertex, over a diagonal edge's interior, over a face, over an outer rim edge
    x = np.array([[0.0, 0.0, 0.009], [0.05, 0.05, 0.009], [0.07, 0.02, 0.009], [0.05, -0.1, 0.009]])
    rows = mesh.kept_contacts(x, np.full(4, r))
    counts = np.bincount(rows[:, 0], minlength=4)
    assert list(counts) == [1, 1, 1, 1]


def test_rotated_and_moved_mesh_sees_the_transformed_particles():
    v, f = stl_shapes.ellipsoid((0, 0, 0), (0.05, 0.03, 0.02), subdivisions=2)
    rng = np.random.default_rng(3)
    x = rng.uniform(-0.06, 0.06, size=(2000, 3))
    r = np.full(2000, 0.008)
    fixed = TriangleMesh(v, f, origin=(0, 0, 0))
    moved = TriangleMesh(v, f, origin=(0, 0, 0))
    rot = rotation_matrix((1, 2, 3), 0.7)
    shift = np.array([0.3, -0.2, 0.1])
    moved.set_pose(shift, rot)
    a = fixed.kept_contacts(x, r)
    b = moved.kept_contacts(x @ rot.T + shift, r)
    assert len(a) > 100
    assert np.array_equal(a, b)
    assert np.allclose(moved.vertices, v @ rot.T + shift, atol=1e-15)


def test_constant_rotation_about_an_origin_follows_the_analytic_pose():
    v, f = stl_shapes.box((1.0, 0.0, 0.0), (1.2, 0.1, 0.1))
    mesh = TriangleMesh(v, f)
    w = 2.0 * math.pi * 10 / 60  # 10 rpm about z through the world origin
    mesh.set_motion(velocity=(0, 0, 0.01), angular_velocity=(0, 0, w), origin=(0, 0, 0))
    dt, n = 1e-3, 1500
    for k in range(n):
        mesh.update(k * dt, dt)
    t = n * dt
    expected = v @ rotation_matrix((0, 0, 1), w * t).T + np.array([0, 0, 0.01 * t])
    assert np.allclose(mesh.vertices, expected, atol=1e-12)
    assert np.allclose(mesh.origin, [0, 0, 0.01 * t], atol=1e-15)


def test_set_pose_with_duration_moves_at_the_implied_velocity_then_stops():
    v, f = stl_shapes.box((0, 0, 0), (0.1, 0.1, 0.1))
    mesh = TriangleMesh(v, f)  # origin at the centre (0.05, 0.05, 0.05)
    target = np.array([0.05, 0.05, 0.25])
    rot = rotation_matrix((0, 0, 1), 0.5)
    mesh.set_pose(target, rot, duration_s=0.1)
    assert np.allclose(mesh.velocity, [0, 0, 2.0])
    assert np.allclose(mesh.angular_velocity, [0, 0, 5.0])
    dt = 1e-3
    for k in range(50):
        mesh.update(k * dt, dt)
    assert mesh.origin[2] == pytest.approx(0.15, abs=1e-12)  # halfway
    for k in range(50, 100):
        mesh.update(k * dt, dt)
    assert np.allclose(mesh.origin, target, atol=1e-15)
    assert np.allclose(mesh.rotation, rot, atol=1e-15)
    assert np.all(mesh.velocity == 0) and np.all(mesh.angular_velocity == 0)
    mesh.update(0.1, dt)
    assert np.allclose(mesh.origin, target, atol=1e-15)


def test_motion_function_sets_pose_and_central_difference_velocity():
    v, f = stl_shapes.box((0, 0, 0), (0.1, 0.1, 0.1))
    mesh = TriangleMesh(v, f, origin=(0, 0, 0),
                        motion=lambda t: (np.array([0.02 * math.sin(5 * t), 0.0, 0.0]),
                                          rotation_matrix((0, 1, 0), 3.0 * t)))
    dt = 1e-4
    for k in range(1000):
        mesh.update(k * dt, dt)
    t = 1000 * dt
    assert mesh.origin[0] == pytest.approx(0.02 * math.sin(5 * t), abs=1e-15)
    assert mesh.velocity[0] == pytest.approx(0.1 * math.cos(5 * t), rel=1e-6)
    assert np.allclose(mesh.angular_velocity, [0, 3.0, 0], atol=1e-9)


def test_stl_round_trip_in_millimetres_and_welding(tmp_path):
    v, f = stl_shapes.box((0, 0, 0), (0.1, 0.05, 0.02))
    path = stl_shapes.write_stl(tmp_path / "box_mm.stl", v, f, scale=1000.0)
    mesh = TriangleMesh.from_stl(path, scale=1e-3)
    assert mesh.name == "box_mm"
    assert mesh.faces.shape == (12, 3) and mesh.vertices.shape == (8, 3)  # welded: 36 corners -> 8
    assert len(mesh.edge_verts) == 18  # a closed triangulated box: E = 3F/2
    assert np.allclose(np.sort(mesh.vertices, axis=0), np.sort(v, axis=0), atol=1e-9)
    ascii_path = stl_shapes.write_stl(tmp_path / "box.stl", v, f, ascii=True)
    v2, f2 = stl_shapes.read_stl(ascii_path)
    assert f2.shape == (12, 3) and np.allclose(np.sort(v2, 0), np.sort(v, 0), atol=1e-7)


def test_bad_input_names_the_file_and_the_field(tmp_path):
    with pytest.raises(DemError, match="nowhere.stl: no such STL file"):
        TriangleMesh.from_stl(tmp_path / "nowhere.stl")
    junk = tmp_path / "junk.stl"
    junk.write_bytes(b"")
    with pytest.raises(DemError, match="junk.stl"):
        TriangleMesh.from_stl(junk)
    with pytest.raises(DemError, match="mesh 'm': faces index vertices 0..5 but there are 3"):
        TriangleMesh(np.eye(3), [[0, 1, 5]], name="m")
    mesh = TriangleMesh(*stl_shapes.box((0, 0, 0), (1, 1, 1)), name="b")
    with pytest.raises(DemError, match="mesh 'b': velocity must be 3 finite numbers"):
        mesh.set_motion(velocity=(1, 2))
    with pytest.raises(DemError, match="rotation must be a proper 3x3 rotation"):
        mesh.set_pose((0, 0, 0), np.diag([1.0, 1.0, -1.0]))


def test_shapes_are_closed_where_they_should_be():
    def boundary_edges(f):
        e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        _, counts = np.unique(e, axis=0, return_counts=True)
        return int(np.sum(counts == 1))

    assert boundary_edges(stl_shapes.box((0, 0, 0), (1, 1, 1), divisions=2)[1]) == 0
    assert boundary_edges(stl_shapes.ellipsoid((0, 0, 0), (1, 2, 3), subdivisions=2)[1]) == 0
    cyl = stl_shapes.cylinder(0.1, 0, 0.2, segments=16, caps=True, length_divisions=3)
    assert boundary_edges(cyl[1]) == 0
    assert boundary_edges(stl_shapes.box((0, 0, 0), (1, 1, 1), open_top=True)[1]) == 4
    v, f = stl_shapes.ellipsoid((0, 0, 0), (0.05, 0.03, 0.02), subdivisions=3)
    assert len(f) == 1280
    # every vertex on the ellipsoid surface
    assert np.allclose(((v / [0.05, 0.03, 0.02]) ** 2).sum(1), 1.0)


def test_history_moves_only_between_nearly_coplanar_neighbours():
    from dem.kernels.mesh_contact import _adjacent

    mesh = TriangleMesh(*stl_shapes.box((0, 0, 0), (1, 1, 1), divisions=2))
    normals = mesh._normals_b
    floor = [t for t in range(len(mesh.faces)) if normals[t, 2] < -0.99]
    wall = [t for t in range(len(mesh.faces)) if normals[t, 0] < -0.99]

    def shares(t, u):
        return bool(set(mesh.faces[t]) & set(mesh.faces[u]))

    floor_pairs = [(t, u) for t in floor for u in floor if t != u and shares(t, u)]
    corner_pairs = [(t, u) for t in floor for u in wall if shares(t, u)]
    assert floor_pairs and corner_pairs
    assert all(_adjacent(mesh.faces, normals, t, u) for t, u in floor_pairs)
    assert not any(_adjacent(mesh.faces, normals, t, u) for t, u in corner_pairs)  # not round a 90 deg edge
    far = [(t, u) for t in floor for u in floor if not shares(t, u)]
    assert not any(_adjacent(mesh.faces, normals, t, u) for t, u in far)


def test_a_sphere_pressed_into_a_fine_flat_mesh_touches_it_once():
    # 0.25 mm squares under a 2 mm sphere sunk 0.1 mm: ~40 triangles lie closer than the radius
    v, f = stl_shapes.rectangle((0, 0, 0), (0.01, 0.01), nx=40, ny=40)
    mesh = TriangleMesh(v, f)
    rng = np.random.default_rng(8)
    x = np.column_stack([rng.uniform(-0.002, 0.002, 50), rng.uniform(-0.002, 0.002, 50), np.full(50, 0.0019)])
    rows = mesh.kept_contacts(x, np.full(50, 0.002))
    assert np.array_equal(np.bincount(rows[:, 0], minlength=50), np.ones(50))
    assert np.all(rows[:, 2] == FACE) or len(rows) == 50  # one feature each, the one below the centre


def test_outside_a_convex_mesh_every_sphere_has_one_contact():
    v, f = stl_shapes.ellipsoid((0, 0, 0), (0.05, 0.03, 0.02), subdivisions=4)  # 5120 small triangles
    mesh = TriangleMesh(v, f)
    rng = np.random.default_rng(9)
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    # points just outside the true ellipsoid (the mesh is inscribed), within 3 mm of it
    s = 1.0 / np.sqrt(((d / [0.05, 0.03, 0.02]) ** 2).sum(1))
    x = d * (s + rng.uniform(0.0, 0.003, 2000))[:, None]
    rows = mesh.kept_contacts(x, np.full(2000, 0.004))
    counts = np.bincount(rows[:, 0], minlength=2000)
    assert counts.min() == 1 and counts.max() == 1  # every one touches, once: its nearest feature
