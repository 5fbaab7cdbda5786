"""Bulk check: a pour with rolling friction builds a steeper heap than one without (a trend
check). The mesh-box-versus-planes bed height is tests/dem/test_mesh_bed.py (by "mesh")."""

from __future__ import annotations

import numpy as np

import dem
from dem.insertion import Pour, RadiusDistribution
from dem.materials import Materials


def _materials(mu_r=0.0):
    m = Materials(default_cof=0.5, default_cor=0.3, default_corf=mu_r)
    m.add_type("p", 5e6, 0.3, 2500.0)
    m.add_type("wall", 5e6, 0.3, 2500.0)
    return m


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
