"""The PSM scene: initialisation (4.2.3), its cache, the API the DEM FMU wraps, checkpoints,
clear errors, and the VTK/PNG views."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dem.errors import DemError
from dem.kernels.rigid import sphere_convex_mesh, sphere_rounded_box
from dem.scenes.psm import PsmParams, PsmScene, cache_dir
from dem.scenes.psm_view import PsmVtkSeries, plot_png, write_vtk
from dem.vtk import read_vtp


def test_settled_film_and_parcel(scene07):
    s = scene07
    p = s.params
    nx, ny = s.shape
    assert s.n_film == nx * ny
    frozen = s.flags == 1
    # outer particles in X frozen at the span ends, Y ends open (4.2.3)
    assert set(np.round(s.x[frozen, 0], 9)) == {0.0, p.film_length_m}
    assert frozen.sum() == 2 * ny
    counts = np.bincount(s.bonds.pairs.ravel(), minlength=s.n_film)
    assert counts.max() <= 5 and counts.min() >= 2
    # the film hangs between its frozen edges and is at rest
    mid = s.film_height_at(0.5 * p.film_length_m)
    assert p.film_edge_height_m - 0.8 < mid < p.film_edge_height_m - 0.1
    assert np.abs(s.v).max() == 0.0
    # the parcel lies on the film at x = 1300 mm, not sunk into it
    pos, quat = s.parcel_pose()
    assert pos[0] == pytest.approx(p.parcel_x_m, abs=0.03)
    pb = s.parcels
    overlap = np.array([sphere_rounded_box(*s.x[a], s.radius[a], *pb.pos[0], *pb.quat[0], *pb.core[0],
                                           pb.rounding[0])[0] for a in range(s.n_film)])
    assert 0.0 < overlap.max() < 2e-3  # touching, by less than 2 mm
    assert s.counts[1] > 5  # resting on several film spheres


def test_build_uses_the_cache_and_state_round_trips_bitwise(scene07):
    s = scene07
    assert (cache_dir() / f"{s.params.key()}.npz").is_file()
    again = PsmScene.build(s.params)
    assert np.array_equal(again.x, s.x) and np.array_equal(again.parcels.pos, s.parcels.pos)
    a = PsmScene.build(s.params)
    a.set_effector_pose(0, (a.params.effector_x_m[0], 0.0, a.params.effector_z_m + 0.01), (0.3, 0.0, 0.36))
    a.advance(0.05)
    blob = a.save_state()
    a.advance(0.05)
    ref = a.x.copy(), a.parcels.pos.copy(), a.effector_force(0)
    b = PsmScene(s.params)
    b.load_state(blob)
    b.advance(0.05)
    assert np.array_equal(b.x, ref[0]) and np.array_equal(b.parcels.pos, ref[1])
    assert np.array_equal(b.effector_force(0), ref[2])
    assert b.time == pytest.approx(a.time)


def test_advance_carries_remainders_and_effector_moves_with_its_velocity(scene07, fresh):
    s = fresh(scene07)
    dt = s.params.dt_s
    s.set_effector_pose(0, (0.9, 0.0, 1.0), (0.5, 0.0, 0.0))  # far below the film
    for _ in range(4):
        s.advance(0.25 * dt)
    assert s.time == pytest.approx(dt)
    s.advance(0.01)
    assert s.mpos[0, 0] == pytest.approx(0.9 + 0.5 * s.time, rel=1e-9)
    assert s.tri[0].reshape(-1, 3)[:, 0].mean() == pytest.approx(s.mpos[0, 0], abs=1e-6)


def test_bad_parameters_are_reported_together(scene07):
    bad = replace(PsmParams(), particle_diameter_m=-1.0, effector_x_m=(), parcel_x_m=9.0)
    with pytest.raises(DemError) as err:
        PsmScene(bad)
    msg = str(err.value)
    assert "particle_diameter_m=-1.0" in msg and "effector_x_m" in msg and "parcel_x_m=9.0" in msg
    s = scene07
    with pytest.raises(DemError, match="effector 3 does not exist"):
        s.set_effector_pose(3, (0, 0, 0))
    other = PsmScene(replace(s.params, parcel_mass_kg=1.0))
    with pytest.raises(DemError, match="other parameters"):
        other.load_state(s.save_state())


def _points(path):
    return next(iter(read_vtp(path)["Points"].values()))


def test_vtk_and_png(scene07, tmp_path):
    s = scene07
    files = write_vtk(s, tmp_path)
    assert np.allclose(_points(files[0]), s.x)
    assert np.allclose(_points(files[1]).mean(0), s.parcels.pos[0])
    assert np.allclose(_points(files[2]).mean(0), s.mpos[0], atol=1e-3)
    series = PsmVtkSeries(tmp_path / "series")
    series.write(s)
    series.write(s)
    assert (tmp_path / "series" / "film.pvd").read_text().count("<DataSet") == 2
    png = plot_png(s, tmp_path / "psm.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_the_parked_effector_does_not_touch_the_film(scene07):
    """Stroke 0 at the start x: the film hangs clear above the effector."""
    for s in (scene07,):
        s.prime()
        assert np.all(s.effector_force(0) == 0.0)
        gap = min(-sphere_convex_mesh(*s.x[a], s.radius[a], s.tri[0], s.fnormal[0])[0]
                  for a in range(s.n_film))
        assert gap > 0.005, f"the film is {gap * 1e3:.1f} mm above the parked effector"


def test_two_effectors_lift_the_film_where_they_are(scene07):
    p = replace(scene07.params, effector_x_m=(scene07.params.effector_x_m[0], 3.0))
    s = PsmScene.build(p)
    assert len(s.mpos) == 2
    before = s.film_height_at(3.0)
    z0 = p.effector_z_m
    for k in range(75):  # 1.5 s: the second unit lifts 0.54 m, the first stays down
        s.set_effector_pose(1, (3.0, 0.0, z0 + 0.36 * 0.02 * k), (0.0, 0.0, 0.36))
        s.advance(0.02)
    assert s.film_height_at(3.0) > before + 0.1
    assert s.effector_force(1)[2] < -1.0  # the film presses down on the lifting unit
    assert np.all(s.effector_force(0) == 0.0)  # the parked one does not touch the film


def test_fast_mesh_contact_matches_the_full_search():
    """bonds_psm.convex_mesh_contact (face fast path) against rigid.sphere_convex_mesh (all triangles)."""
    from dem.kernels.bonds_psm import convex_mesh_contact, mesh_planes
    from dem.scenes.effector import EffectorShape, ellipsoid_triangles, face_normals

    tri = ellipsoid_triangles(EffectorShape())
    normals = face_normals(tri)
    normals[np.einsum("ij,ij->i", tri[:, 0] - tri.reshape(-1, 3).mean(0), normals) < 0] *= -1
    planes = mesh_planes(tri, normals, 0.025)
    assert len(planes[0]) == 16 * 2 + 16 * 6  # the two caps' triangles, one plane per quad
    rng = np.random.default_rng(0)
    touching = 0
    # uniform in a box round the mesh, and just off its surface (spheres over edges and vertices)
    u = rng.normal(size=(4000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    near = u * np.array(EffectorShape().semi_axes_m) + u * rng.uniform(-0.01, 0.03, (4000, 1))
    for p in np.vstack([rng.uniform(-0.5, 0.5, (4000, 3)) * np.array([0.3, 1.0, 0.3]), near]):
        ref = sphere_convex_mesh(*p, 0.025, tri, normals)
        got = convex_mesh_contact(*p, 0.025, tri, normals, planes)
        assert (got[0] > 0) == (ref[0] > 0)
        if ref[0] > 0:
            assert got[0] == pytest.approx(ref[0], abs=1e-12)
            touching += 1
            np.testing.assert_allclose(got[1:], ref[1:], atol=1e-9)
    assert touching > 2000
