"""The compiled kernels against their slow twins in tests/naive.py."""

from __future__ import annotations

import numpy as np
import pytest
from naive import naive_pairs_within, naive_step

import dem
from dem.insertion import random_in_box
from dem.materials import Materials


def _scene(parallel: bool) -> dem.Simulation:
    m = Materials(default_cof=0.4, default_cor=0.6, default_corf=0.2, default_cohesion_j_m3=2e4)
    m.add_type("a", 5e6, 0.3, 2500)
    m.add_type("b", 2e7, 0.25, 1500)
    m.add_type("wall", 1e8, 0.3, 7800)
    m.set_pair("a", "b", cof=0.7, cor=0.3, corf=0.05)
    m.set_pair("b", "wall", cof=0.2, cor=0.8, cohesion_j_m3=0.0)
    sim = dem.Simulation(dt=8e-6, materials=m, parallel=False)
    sim.add_box((0, 0, 0), (0.02, 0.02, 0.03), "wall")
    radii = np.random.default_rng(3).uniform(1e-3, 1.6e-3, 80)
    x, r = random_in_box((0, 0, 0), (0.02, 0.02, 0.009), radii, seed=5)
    rng = np.random.default_rng(4)
    sim.add_particles(x, r, rng.integers(0, 2, len(r)), v=rng.normal(0, 0.05, (len(r), 3)))
    sim.step(6000)  # a settled, touching bed with history in most contacts
    sim.parallel = parallel  # the kernels compared from here on (serial and parallel agree bitwise)
    return sim


@pytest.fixture(scope="module", params=[False, True], ids=["serial", "parallel"])
def scene(request):
    return _scene(request.param)


def _histories(sim):
    nbr, cnt = sim.neighbour_list()
    p = int(sim.ctl[0])
    hist = {}
    for i in range(sim.n):
        for k in range(cnt[i]):
            s, r = sim._ht2[p, i, k].copy(), sim._hr2[p, i, k].copy()
            if np.any(s) or np.any(r):
                hist[(i, int(nbr[i, k]))] = (s, r)
    whist = {(i, w): (sim._hwt[i, w].copy(), sim._hwr[i, w].copy())
             for i in range(sim.n) for w in range(len(sim.walls)) if np.any(sim._hwt[i, w])}
    return hist, whist


def test_neighbour_list_holds_every_pair_within_the_cutoff(scene):
    sim = scene
    sim.request_rebuild()
    sim.step(1)
    nbr, cnt = sim.neighbour_list()
    listed = {(i, int(nbr[i, k])) for i in range(sim.n) for k in range(cnt[i])}
    expect = naive_pairs_within(sim.state.x, sim.state.radius, sim.skin)
    assert len(expect) > 60
    assert listed == expect


def test_one_step_equals_the_naive_step(scene):
    sim = scene
    st = sim.state
    names = ("x", "v", "omega", "force", "torque", "radius", "mass", "mtype")
    before = {k: getattr(st, k).copy() for k in names}
    hist, whist = _histories(sim)
    touching = len(hist)
    assert touching > 20 and len(whist) > 10
    planes = [(w.point.copy(), w.normal.copy(), w.material_type) for w in sim.walls]
    want = naive_step(before, sim.pair_table, planes, hist, whist, sim.dt, sim.gravity, True, True)
    sim.step(1)
    for k in ("x", "v", "omega", "force", "torque"):
        scale = np.max(np.abs(want[k]))
        assert np.max(np.abs(getattr(st, k) - want[k])) <= 1e-9 * scale, k
    got_hist, _ = _histories(sim)
    assert set(got_hist) == set(hist)
    for key, (s, r) in hist.items():
        np.testing.assert_allclose(got_hist[key][0], s, rtol=1e-8, atol=1e-18)
        np.testing.assert_allclose(got_hist[key][1], r, rtol=1e-8, atol=1e-22)
