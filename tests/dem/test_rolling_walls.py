"""EPSD2 rolling friction (stopping distance, incline) and moving walls (a belt, a drum)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import dem
from dem.materials import Materials

R, RHO, E, NU, G = 2e-3, 2500.0, 5e6, 0.3, 9.81


def _sim(mu_r, mu=0.8, cor=0.3, dt=1e-5, gravity=(0.0, 0.0, -G)):
    m = Materials(default_cof=mu, default_cor=cor, default_corf=mu_r)
    m.add_type("p", E, NU, RHO)
    m.add_type("wall", E, NU, RHO)
    return dem.Simulation(dt=dt, materials=m, gravity=gravity, parallel=False)


def _rest_overlap(normal_load_n):
    e_eff = 1.0 / (2 * (1 - NU**2) / E)
    return (normal_load_n / (4.0 / 3.0 * e_eff * math.sqrt(R))) ** (2.0 / 3.0)


def test_epsd2_rolling_distance():
    mu_r, v0 = 0.1, 0.05
    sim = _sim(mu_r)
    sim.add_plane((0, 0, 0), (0, 0, 1), "wall")
    mass = RHO * 4 / 3 * math.pi * R**3
    sim.add_particles([[0, 0, R - _rest_overlap(mass * G)]], R, 0, v=[[v0, 0, 0]], omega=[[0, v0 / R, 0]])
    expect = 7 * v0**2 / (10 * mu_r * G)
    t_stop = 2 * expect / v0
    st = sim.state
    for _ in range(int(1.5 * t_stop / sim.dt / 50)):
        sim.step(50)
        if st.v[0, 0] <= 0.0:
            break
    assert st.v[0, 0] <= 1e-3 * v0  # it did stop
    assert st.x[0, 0] == pytest.approx(expect, rel=0.05)


@pytest.mark.parametrize("ratio, rolls", [(0.9, False), (1.1, True)])
def test_epsd2_incline(ratio, rolls):
    mu_r = 0.2
    alpha = math.atan(ratio * mu_r)
    sim = _sim(mu_r)
    normal = (-math.sin(alpha), 0.0, math.cos(alpha))
    sim.add_plane((0, 0, 0), normal, "wall")
    mass = RHO * 4 / 3 * math.pi * R**3
    d = R - _rest_overlap(mass * G * math.cos(alpha))
    start = np.array(normal) * d
    sim.add_particles([start], R, 0)
    sim.run(0.2)
    moved = float(np.linalg.norm(sim.state.x[0] - start))
    # rolling against the capped torque: a = 5/7 g (sin a - mu_r cos a)
    a = 5.0 / 7.0 * G * (math.sin(alpha) - mu_r * math.cos(alpha))
    if rolls:
        assert moved == pytest.approx(0.5 * a * 0.2**2, rel=0.15)
    else:
        assert moved < 0.02 * R


def test_moving_plane_drags_a_sphere_to_two_sevenths_of_its_speed():
    """A belt (plane moving in its own plane) under a sphere at rest: slip stops at v = 2/7 V."""
    belt = 0.1
    sim = _sim(0.0, mu=0.3, cor=0.5)
    plane = sim.add_plane((0, 0, 0), (0, 0, 1), "wall", velocity=(belt, 0.0, 0.0))
    mass = RHO * 4 / 3 * math.pi * R**3
    sim.add_particles([[0, 0, R - _rest_overlap(mass * G)]], R, 0)
    sim.run(0.05)  # sliding lasts 2 V / (7 mu g) = 0.01 s
    v, w = sim.state.v[0], sim.state.omega[0]
    assert v[0] == pytest.approx(2.0 / 7.0 * belt, rel=0.02)
    assert v[0] - w[1] * R == pytest.approx(belt, rel=0.02)  # no slip: contact point moves with the belt
    assert plane.point[0] == pytest.approx(belt * sim.time, rel=1e-9)  # the plane itself moved


def test_rotating_drum_drags_a_sphere_at_its_surface_speed():
    """210 mm drum at 10 rpm (reference 5.4.1): the wall's velocity enters friction."""
    sim = _sim(0.0, mu=0.5, cor=0.5, gravity=(0.0, 0.0, -G))
    drum = dem.geometry.cylinder.Cylinder.drum(1, diameter_m=0.21, rpm=10.0)
    sim.add_geometry(drum)
    assert drum.omega == pytest.approx(10 * 2 * math.pi / 60)
    mass = RHO * 4 / 3 * math.pi * R**3
    sim.add_particles([[0, 0, -0.105 + R - _rest_overlap(mass * G)]], R, 0)
    sim.run(0.02)
    v, w = sim.state.v[0], sim.state.omega[0]
    surface = drum.omega * 0.105  # m/s; the wall at the bottom moves along -x for +omega about +y
    assert v[0] == pytest.approx(-2.0 / 7.0 * surface, rel=0.05)
    # rolling on the wall: the contact point moves with the wall surface
    contact_v = v[0] + (w[1] * (-R))  # v + omega x (-R ez), x component
    assert contact_v == pytest.approx(-surface, rel=0.05)
    # an outer cylinder (inside=False) holds a sphere off its axis
    sim2 = _sim(0.0)
    sim2.add_cylinder((0, 0, 0), (0, 1, 0), 0.01, "wall", inside=False)
    sim2.add_particles([[0, 0, 0.01 + R]], R, 0)
    sim2.run(0.05)
    assert np.hypot(sim2.state.x[0, 0], sim2.state.x[0, 2]) > 0.01 + 0.9 * R
