"""The compiled step loop: meshes in constant motion run inside it and give the Python loop's
results bitwise; the work is cut into chunks of equal pair counts."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import dem
from dem.errors import DemWarning
from dem.geometry.mesh import Motion
from dem.insertion import random_in_box
from dem.kernels.neighbours import chunk_bounds
from dem.materials import Materials


def _scene(compiled: bool, parallel: bool):
    """300 spheres dropped on a square mesh that rises and turns, inside a box of planes."""
    m = Materials(default_cof=0.4, default_cor=0.5, default_corf=0.1)
    m.add_type("p", 5e6, 0.3, 2500)
    m.add_type("steel", 2e8, 0.3, 7800)
    sim = dem.Simulation(dt=2e-5, materials=m, parallel=parallel)
    sim.add_box((0, 0, 0), (0.04, 0.04, 0.05), "steel")
    x, r = random_in_box((0.002, 0.002, 0.004), (0.038, 0.038, 0.03), np.full(300, 1.5e-3), seed=1)
    sim.add_particles(x, r, "p")
    verts = np.array([[0, 0, 0.002], [0.04, 0, 0.002], [0.04, 0.04, 0.002], [0, 0.04, 0.002]], float)
    floor = sim.add_mesh((verts, np.array([[0, 1, 2], [0, 2, 3]])), "steel", name="floor",
                         motion=Motion(velocity=(0, 0, 0.01), angular_velocity=(0, 0, 0.5),
                                       origin=(0.02, 0.02, 0.002)))
    if not compiled:
        sim._compiled_meshes = lambda: []  # force the Python loop (the reference)
    return sim, floor


# parallel: fewer steps (a 300-sphere step is all thread wake-ups on a loaded machine)
@pytest.mark.parametrize(("parallel", "settle"), [(False, 6000), (True, 600)], ids=["serial", "parallel"])
def test_meshes_in_constant_motion_run_compiled_and_equal_the_python_loop(parallel, settle):
    runs = {}
    for compiled in (True, False):
        sim, floor = _scene(compiled, parallel)
        assert bool(sim._compiled_meshes()) == compiled
        sim.step(settle)
        loaded = floor.force.copy()
        floor.set_pose((0.02, 0.02, 0.004), duration_s=0.001)  # 50 steps, then a Python step stops it
        sim.step(120)
        runs[compiled] = (sim.state.x.copy(), sim.state.v.copy(), sim.state.omega.copy(), loaded,
                          floor.force.copy(), floor.origin, floor.rotation, floor.velocity, sim.steps_done)
    a, b = runs[True], runs[False]
    if settle == 6000:
        assert a[3][2] < -0.05  # the bed presses on the mesh (about 0.1 N): its load is reported
    assert np.allclose(a[5], (0.02, 0.02, 0.004), rtol=0, atol=1e-12)  # the move ended at its target
    assert np.array_equal(a[7], np.zeros(3))  # and stopped
    assert a[8] == b[8] == settle + 120
    for got, want in zip(a[:8], b[:8], strict=True):
        assert np.array_equal(got, want)


def test_a_motion_function_falls_back_to_the_python_loop():
    sim, floor = _scene(True, False)
    floor.set_motion_function(lambda t: (0.02, 0.02, 0.002 + 0.01 * t))
    assert floor.compiled_steps(sim.dt, 100) == 0
    sim.step(200)
    assert floor.origin[2] == pytest.approx(0.002 + 0.01 * sim.time, abs=1e-12)


def test_mesh_overflow_warning_survives_the_compiled_loop():
    """A sphere on a mesh far finer than itself overflows the contact slots: it is reported."""
    m = Materials(default_cof=0.3, default_cor=0.5)
    m.add_type("p", 5e6, 0.3, 2500)
    sim = dem.Simulation(dt=1e-5, materials=m, parallel=False)
    sim.add_particles([(0.0, 0.0, 0.0045)], 0.005)  # ~120 triangles of 0.5 mm within its radius
    g = np.linspace(-0.01, 0.01, 41)
    xx, yy = np.meshgrid(g, g)
    verts = np.c_[xx.ravel(), yy.ravel(), np.zeros(xx.size)]
    k = np.arange(40 * 40).reshape(40, 40) + np.arange(40)[:, None]
    k = k.ravel()
    faces = np.r_[np.c_[k, k + 1, k + 42], np.c_[k, k + 42, k + 41]]
    mesh = sim.add_mesh((verts, faces), 0, name="fine")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sim.step(20)  # one compiled call
    assert sim._compiled_meshes()
    assert mesh.overflow_count >= 20
    said = [str(w.message) for w in caught if issubclass(w.category, DemWarning)]
    assert any("mesh 'fine'" in m and "over 20 steps" in m for m in said), said


def test_a_few_steps_with_meshes_stay_in_python():
    """A single step with meshes is as fast in Python (packing the meshes costs about a step)."""
    sim, floor = _scene(True, False)
    sim.step(1)
    calls = []
    sim._mesh_steps = lambda n: calls.append(n)
    sim.step(dem.simulation.MESH_COMPILED_MIN - 1)
    assert calls == []
    sim.step(dem.simulation.MESH_COMPILED_MIN)
    assert calls == [dem.simulation.MESH_COMPILED_MIN]


@pytest.mark.parametrize("nch", [1, 2, 3, 8])
def test_chunk_bounds_cut_equal_work(nch):
    """A bed whose low-index half is packed (many of its listed pairs touch at the build
    positions x0) and whose high half is loose: equal weights cnt + 2 + TOUCH_WEIGHT * touching,
    so the packed half is cut into more, smaller chunks."""
    from dem.kernels.neighbours import TOUCH_WEIGHT

    rng = np.random.default_rng(nch)
    n, k = 6000, 12
    x0 = rng.uniform(0.0, 1.0, (n, 3))
    x0[: n // 2] *= 0.02  # the packed half: 3000 points in a 2 cm cube
    radius = np.full(n, 0.004)
    cnt = rng.integers(2, k, n).astype(np.int32)
    nbr = np.zeros((n, k), dtype=np.int32)
    for i in range(n - 1):
        nbr[i] = rng.integers(i + 1, n, k) if i >= n // 2 else rng.integers(i + 1, n // 2 + 1, k)
    cnt[n - 1] = 0
    d2 = np.sum((x0[:, None, :] - x0[nbr]) ** 2, axis=2)
    touch = np.sum((d2 < (2 * 0.004) ** 2) & (np.arange(k)[None, :] < cnt[:, None]), axis=1)
    assert touch[: n // 2].sum() > 1000 > 10 * touch[n // 2:].sum()
    bounds = np.full(nch + 1, -1, dtype=np.int64)
    chunk_bounds(x0, radius, nbr, cnt, bounds)
    assert bounds[0] == 0 and bounds[-1] == n and np.all(np.diff(bounds) >= 0)
    weight = cnt + 2 + TOUCH_WEIGHT * touch
    work = np.array([weight[a:b].sum() for a, b in zip(bounds[:-1], bounds[1:], strict=True)])
    assert work.max() - work.min() <= 2 * weight.max()  # equal to within a row or two
    if nch == 2:
        assert bounds[1] < 0.45 * n  # the packed half weighs more than the loose one


def _pair_histories(sim, order=None):
    """{(i, j): (s, r)} of the touching pairs, in the numbering before ``order`` (i < j)."""
    nbr, cnt = sim.neighbour_list()
    p = int(sim.ctl[0])
    old = np.arange(sim.n) if order is None else order
    out = {}
    for i in range(sim.n):
        for k in range(cnt[i]):
            s, r = sim._ht2[p, i, k], sim._hr2[p, i, k]
            if np.any(s) or np.any(r):
                a, b = int(old[i]), int(old[nbr[i, k]])
                out[(a, b) if a < b else (b, a)] = (s.copy(), r.copy()) if a < b else (-s, -r)
    return out


def test_sort_particles_renumbers_by_cell_and_keeps_every_history():
    m = Materials(default_cof=0.5, default_cor=0.4, default_corf=0.1, default_cohesion_j_m3=1e4)
    m.add_type("p", 5e6, 0.3, 2500.0)
    sim = dem.Simulation(dt=2e-5, materials=m, parallel=False)
    sim.add_box((0, 0, 0), (0.03, 0.03, 0.05), 0)
    sim.add_cylinder((0.015, 0.0, 0.005), (0, 1, 0), 0.004, 0, inside=False, omega_rad_s=3.0)
    rng = np.random.default_rng(2)
    x, r = random_in_box((0, 0, 0.006), (0.03, 0.03, 0.025), rng.uniform(1e-3, 1.5e-3, 400), seed=3)
    sim.add_particles(x, r, 0)
    sim.step(6000)  # settled on the floor and the pin: histories in most contacts
    ref = dem.Simulation.load(_roundtrip(sim))
    before = _pair_histories(sim)
    nbr, cnt = sim.neighbour_list()
    gap_before = np.mean([abs(int(j) - i) for i in range(sim.n) for j in nbr[i, :cnt[i]]])
    wall_hist = sim._hwt[:sim.n].copy()
    order = sim.sort_particles()
    assert sorted(order.tolist()) == list(range(sim.n))
    assert np.array_equal(sim.state.x, ref.state.x[order])
    assert np.array_equal(sim._hwt[:sim.n], wall_hist[order])
    after = _pair_histories(sim, order)
    assert len(before) > 200 and set(after) == set(before)
    for key, (s, rr) in before.items():
        assert np.array_equal(after[key][0], s) and np.array_equal(after[key][1], rr)
    nbr, cnt = sim.neighbour_list()
    gap_after = np.mean([abs(int(j) - i) for i in range(sim.n) for j in nbr[i, :cnt[i]]])
    assert gap_after < 0.5 * gap_before  # neighbours are nearer in memory (cell rows of 9 x 9 here)
    sim.step(200)
    ref.step(200)
    assert np.max(np.abs(sim.state.x - ref.state.x[order])) < 1e-9  # m: the same run, renumbered
    assert np.max(np.abs(ref.state.v)) > 1e-4  # the pin turns: things move


def _roundtrip(sim):
    import io

    buf = io.BytesIO()
    sim.save(buf)
    return io.BytesIO(buf.getvalue())


def test_sort_particles_is_refused_with_meshes():
    sim, _ = _scene(True, False)
    with pytest.raises(dem.DemError, match="sort_particles: meshes or interactions"):
        sim.sort_particles()


def test_sort_particles_before_the_first_step():
    m = Materials()
    m.add_type("p", 5e6, 0.3, 2500.0)
    sim = dem.Simulation(dt=2e-5, materials=m, parallel=False)
    sim.add_box((0, 0, 0), (0.02, 0.02, 0.05), 0)
    x, r = random_in_box((0, 0, 0), (0.02, 0.02, 0.02), np.full(200, 1e-3), seed=4)
    sim.add_particles(x, r, 0)
    order = sim.sort_particles()
    assert sim.skin is None  # the default skin is still chosen at the first step
    assert np.array_equal(sim.state.x, x[order])
    sim.step(100)
    assert sim.skin == pytest.approx(0.4e-3)
    assert np.all(sim.state.x[:, 2] > 0)
