"""Bulk checks: a mesh box settles a bed like the equivalent planes; a pour with rolling
friction builds a steeper heap than one without (a trend check)."""

from __future__ import annotations

import numpy as np
import pytest

import dem
from dem.geometry.mesh import add_mesh
from dem.geometry.stl_shapes import box
from dem.insertion import Pour, RadiusDistribution, random_in_box
from dem.materials import Materials

SIDE, HEIGHT = 0.02, 0.02  # m


def _materials(mu_r=0.0):
    m = Materials(default_cof=0.5, default_cor=0.3, default_corf=mu_r)
    m.add_type("p", 5e6, 0.3, 2500.0)
    m.add_type("wall", 5e6, 0.3, 2500.0)
    return m


def _settled_height(walls: str) -> float:
    sim = dem.Simulation(dt=3e-5, materials=_materials(), parallel=False)
    if walls == "planes":
        sim.add_box((0, 0, 0), (SIDE, SIDE, HEIGHT), "wall")
    else:
        add_mesh(sim, box((0, 0, 0), (SIDE, SIDE, HEIGHT), open_top=True), material_type="wall")
    x, r = random_in_box((0, 0, 0), (SIDE, SIDE, 0.015), np.full(120, 1.5e-3), seed=11)
    sim.add_particles(x, r, 0)
    sim.run(0.25)
    mass = float(sim.state.mass[0])
    assert sim.state.kinetic_energy()[0] < len(r) * 0.5 * mass * 3e-3**2  # settled: rms speed < 3 mm/s
    return float(np.mean(sim.state.x[:, 2]))


def test_mesh_box_and_planes_settle_to_the_same_bed_height():
    h_planes = _settled_height("planes")
    h_mesh = _settled_height("mesh")
    assert 2e-3 < h_planes < 0.01  # a real bed a few layers deep
    assert h_mesh == pytest.approx(h_planes, rel=0.01)


def _heap_slope(mu_r: float) -> float:
    """Pour 400 spheres onto a frictional floor; the heap's height over its radius (2 sigma)."""
    sim = dem.Simulation(dt=2e-5, materials=_materials(mu_r), parallel=False)
    sim.add_plane((0, 0, 0), (0, 0, 1), "wall")
    rough = sim.add_particles(np.array([[x, y, 0.0] for x in np.arange(-0.03, 0.0301, 0.002)
                                        for y in np.arange(-0.03, 0.0301, 0.002)]), 1e-3, 0)
    sim.freeze(rough)  # a rough floor of frozen spheres keeps the heap from spreading on the plane
    pour = Pour(lo=(-0.006, -0.006, 0.02), hi=(0.006, 0.006, 0.03), total=400, rate_per_s=1600,
                radius=RadiusDistribution("uniform", 1e-3, 1.2e-3), interval_s=0.01, seed=1)
    pour.run(sim, 0.3)
    sim.run(0.15)
    assert pour.inserted >= 390
    st = sim.state
    heap = st.x[len(rough):]
    spread = float(np.sqrt(np.mean(heap[:, 0] ** 2 + heap[:, 1] ** 2)))
    return float(np.max(heap[:, 2])) / spread


def test_pouring_with_rolling_friction_builds_a_steeper_heap():
    flat, steep = _heap_slope(0.0), _heap_slope(0.3)
    assert steep > 1.2 * flat
