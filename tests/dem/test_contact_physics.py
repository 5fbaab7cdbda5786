"""Contact mechanics against analytic results: Hertz impacts (Chung and Ooi 2011, tests 1
and 2), restitution, oblique impact, SJKR cohesion. Short, stiff cases."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import dem
from dem.materials import Materials
from dem.timestep import hertz_time

RIGID = 1e40  # Pa: a wall that does not deform


def _pair_sim(e_mod, nu, rho, cor=0.9999999, cof=0.0, wall_e=None, corf=0.0, ced=0.0, gravity=(0, 0, 0)):
    m = Materials(default_cof=cof, default_cor=cor, default_corf=corf, default_cohesion_j_m3=ced)
    m.add_type("p", e_mod, nu, rho)
    m.add_type("wall", wall_e or e_mod, nu, rho)
    sim = dem.Simulation(dt=1.0, materials=m, gravity=gravity, parallel=False)
    return sim


def hertz_expect(m_eff, r_eff, e_eff, v):
    d = (15 * m_eff * v**2 / (16 * e_eff * math.sqrt(r_eff))) ** 0.4
    f = 4.0 / 3.0 * e_eff * math.sqrt(r_eff) * d**1.5
    return d, f, 2.868 * (m_eff**2 / (r_eff * e_eff**2 * v)) ** 0.2


def _monitor_impact(sim, steps, overlap_fn):
    dmax = fmax = 0.0
    touching = 0
    for _ in range(steps):
        sim.step(1)
        d = overlap_fn()
        if d > 0:
            touching += 1
            dmax = max(dmax, d)
            fmax = max(fmax, float(np.linalg.norm(sim.state.force[0])))
    return dmax, fmax, touching * sim.dt


def test_chung_ooi_test1_sphere_sphere():
    """Two alumina spheres, R = 10 mm, E = 380 GPa, nu = 0.23, rho = 4000, at +-10 m/s."""
    r, e_mod, nu, rho, v = 0.01, 380e9, 0.23, 4000.0, 10.0
    sim = _pair_sim(e_mod, nu, rho)
    sim.add_particles([[0, 0, 0], [2 * r + 1e-7, 0, 0]], r, 0, v=[[v, 0, 0], [-v, 0, 0]])
    mass = rho * 4 / 3 * math.pi * r**3
    d, f, tc = hertz_expect(mass / 2, r / 2, e_mod / (2 * (1 - nu**2)), 2 * v)
    assert d == pytest.approx(1.374e-4, rel=2e-3) and f == pytest.approx(3.048e4, rel=2e-3)
    assert tc == pytest.approx(2.022e-5, rel=2e-3)
    sim.set_dt(tc / 1000)
    st = sim.state
    dmax, fmax, tmeas = _monitor_impact(sim, 1300, lambda: 2 * r - float(np.linalg.norm(st.x[1] - st.x[0])))
    assert dmax == pytest.approx(d, rel=0.01)
    assert fmax == pytest.approx(f, rel=0.01)
    assert tmeas == pytest.approx(tc, rel=0.01)


def test_chung_ooi_test2_sphere_rigid_wall():
    """A sphere on a rigid wall, R = 10 mm, E = 48 GPa, nu = 0.2, rho = 2800, at 0.2 m/s."""
    r, e_mod, nu, rho, v = 0.01, 48e9, 0.2, 2800.0, 0.2
    sim = _pair_sim(e_mod, nu, rho, wall_e=RIGID)
    sim.add_plane((0, 0, 0), (0, 0, 1), "wall")
    sim.add_particles([[0, 0, r + 1e-8]], r, 0, v=[[0, 0, -v]])
    mass = rho * 4 / 3 * math.pi * r**3
    d, f, tc = hertz_expect(mass, r, e_mod / (1 - nu**2), v)
    assert (d, f, tc) == pytest.approx((5.994e-6, 97.83, 8.820e-5), rel=2e-3)
    sim.set_dt(tc / 1000)
    st = sim.state
    dmax, fmax, tmeas = _monitor_impact(sim, 1300, lambda: r - float(st.x[0, 2]))
    assert (dmax, fmax, tmeas) == pytest.approx((d, f, tc), rel=0.01)


def _rebound(e, v0, wall: bool) -> float:
    r = 2e-3
    sim = _pair_sim(5e6, 0.3, 2500.0, cor=e)
    if wall:
        sim.add_plane((0, 0, 0), (0, 0, 1), "wall")
        sim.add_particles([[0, 0, r + 1e-9]], r, 0, v=[[0, 0, -v0]])
        m_eff, r_eff, e_eff = 2500 * 4 / 3 * math.pi * r**3, r, 5e6 / (2 * (1 - 0.09))
    else:
        sim.add_particles([[0, 0, 0], [2 * r + 1e-9, 0, 0]], r, 0, v=[[v0 / 2, 0, 0], [-v0 / 2, 0, 0]])
        m_eff, r_eff, e_eff = 2500 * 4 / 6 * math.pi * r**3, r / 2, 5e6 / (2 * (1 - 0.09))
    tc = hertz_expect(m_eff, r_eff, e_eff, v0)[2]
    sim.set_dt(tc / 200)
    sim.step(300)
    v = sim.state.v
    return float(v[0, 2] / v0) if wall else float((v[1, 0] - v[0, 0]) / v0)


@pytest.mark.parametrize("wall", [False, True], ids=["sphere-sphere", "sphere-wall"])
def test_restitution_equals_input_cor(wall):
    worst = 0.0
    for e in (0.1, 0.3, 0.5, 0.7, 0.9):
        for v0 in (0.1, 1.0, 5.0):
            measured = _rebound(e, v0, wall)
            worst = max(worst, abs(measured / e - 1))
            assert measured == pytest.approx(e, rel=0.01), (e, v0)
    assert worst > 0.0  # the damping is really acting (not an elastic shortcut)


def _oblique(vn, vt, mu, e):
    r = 5e-3
    sim = _pair_sim(7e10, 0.3, 2700.0, cor=e, cof=mu, wall_e=RIGID)
    sim.add_plane((0, 0, 0), (0, 0, 1), "wall")
    sim.add_particles([[0, 0, r + 1e-9]], r, 0, v=[[vt, 0, -vn]])
    tc = hertz_expect(2700 * 4 / 3 * math.pi * r**3, r, 7e10 / 0.91, vn)[2]
    sim.set_dt(tc / 400)
    sim.step(600)
    return sim.state.v[0].copy(), sim.state.omega[0].copy(), r


@pytest.mark.parametrize("vt", [3.0, 6.0])
def test_oblique_impact_gross_sliding(vt):
    """vt > 3.5 mu (1 + e) vn: sliding throughout. e = 0.9: the rigid-body formulas assume
    F_n >= 0, while the LIGGGHTS damper pulls near separation and friction sees |F_n| (at
    e = 0.7 that adds 4.7 % to the spin), so a weakly damped impact is the clean check."""
    vn, mu, e = 1.0, 0.2, 0.9
    v, w, r = _oblique(vn, vt, mu, e)
    assert v[0] == pytest.approx(vt - mu * (1 + e) * vn, rel=0.03)
    assert w[1] * r == pytest.approx(2.5 * mu * (1 + e) * vn, rel=0.03)  # +x motion spins about +y
    assert v[2] == pytest.approx(e * vn, rel=0.01)


@pytest.mark.parametrize("e", [0.1, 0.3])
def test_oblique_impact_rolling_regime(e):
    """vt << 3.5 mu (1 + e) vn: the contact sticks and the sphere leaves rolling at 5/7 vt. With
    little damping (e >= 0.5) the Mindlin spring's recoil (Maw et al. 1976) departs from 5/7."""
    vn, vt, mu = 1.0, 0.3, 0.5
    v, w, r = _oblique(vn, vt, mu, e)
    assert v[0] == pytest.approx(5.0 / 7.0 * vt, rel=0.03)
    assert w[1] * r == pytest.approx(v[0], rel=0.03)  # rolling: contact point at rest


def test_sjkr_force_of_a_static_pair_is_kc_times_area():
    r, delta, kc = 2e-3, 4e-5, 5e4
    forces = {}
    for coh in (0.0, kc):
        sim = _pair_sim(5e6, 0.3, 2500.0, cor=0.5, ced=coh)
        sim.set_dt(1e-6)
        sim.add_plane((0, 0, 0), (0, 0, 1), "wall")
        sim.add_particles([[0, 0, 0.02], [2 * r - delta, 0, 0.02], [0.05, 0, r - delta]], r, 0)
        sim.compute_forces()
        forces[coh] = sim.state.force.copy()
    d = 2 * r - delta
    area_pair = math.pi * (r**2 - (d / 2) ** 2)
    area_wall = math.pi * (2 * r * delta - delta**2)
    diff = forces[kc] - forces[0.0]
    assert diff[0, 0] == pytest.approx(kc * area_pair, rel=1e-9)  # pulls sphere 0 towards +x
    assert diff[1, 0] == pytest.approx(-kc * area_pair, rel=1e-9)
    assert diff[2, 2] == pytest.approx(-kc * area_wall, rel=1e-9)  # pulls towards the wall
    assert forces[0.0][0, 0] < 0  # and the Hertz repulsion was there to begin with


def test_rayleigh_warning_names_the_safe_step():
    sim = _pair_sim(5e6, 0.3, 2500.0)
    sim.add_particles([[0, 0, 0]], 1e-3, 0)
    sim.set_dt(1e-4)
    with pytest.warns(dem.DemWarning, match="Rayleigh time"):
        sim.step(1)
    sim2 = _pair_sim(5e6, 0.3, 2500.0)
    sim2.add_particles([[0, 0, 0]], 1e-3, 0)
    sim2.set_dt(1e-6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sim2.step(1)


def test_recommended_dt_is_a_fifth_of_the_rayleigh_time():
    from dem.timestep import rayleigh_time, recommended_dt

    m = Materials()
    m.add_type("small", 5e6, 0.3, 2500.0)
    m.add_type("stiff", 5e7, 0.3, 2500.0)
    t_small = rayleigh_time(1e-3, 2500.0, 5e6, 0.3)
    assert t_small == pytest.approx(math.pi * 1e-3 * math.sqrt(2500 / (5e6 / 2.6)) / (0.1631 * 0.3 + 0.8766))
    dt = recommended_dt(np.array([1e-3, 3e-3]), np.array([0, 1]), m)
    assert dt == pytest.approx(0.2 * min(t_small, rayleigh_time(3e-3, 2500.0, 5e7, 0.3)))


def test_hertz_time_helper_matches_chung_ooi():
    assert hertz_time(0.01, 4000.0, 380e9, 0.23, 20.0) == pytest.approx(2.022e-5, rel=2e-3)
