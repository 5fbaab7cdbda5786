"""Issue 3 verification: a mesh box and the equivalent analytic planes give the same settled bed
height within 1%; the box carries the bed's weight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dem import insertion, materials
from dem.geometry import stl_shapes
from dem.geometry.mesh import TriangleMesh
from dem.simulation import Simulation

LO, HI = (0.0, 0.0, 0.0), (0.03, 0.03, 0.12)
R = 0.002  # m
STEPS = 8000
DT = 3e-5  # s; about 6% of the Rayleigh time (soft, so the bed settles in few steps)


def _settled(use_mesh: bool) -> tuple[Simulation, TriangleMesh | None]:
    mat = materials.single(youngs_modulus_pa=1e6, poisson_ratio=0.3, density_kg_m3=2500.0, cof=0.5, cor=0.1,
                           corf=0.1)
    sim = Simulation(dt=DT, materials=mat)
    rng = np.random.default_rng(11)
    # a loose random packing (volume fraction ~0.3) just above the floor: a short fall, no lattice collapse
    x, r = insertion.random_in_box((0.0, 0.0, 0.0), (0.03, 0.03, 0.06), rng.uniform(0.95 * R, 1.05 * R, 400),
                                   seed=11)
    sim.add_particles(x, r)
    mesh = None
    if use_mesh:
        mesh = TriangleMesh(*stl_shapes.box(LO, HI, open_top=True, divisions=2), material_type=1, name="box")
        sim.add_geometry(mesh)
    else:
        sim.add_box(LO, HI, 1)
    sim.step(STEPS)
    return sim, mesh


@pytest.fixture(scope="module")
def beds():
    return _settled(False), _settled(True)


def _height(sim: Simulation) -> float:
    """Bed height (m) from the centre of mass: twice the mean centre height of a uniform bed."""
    return 2.0 * float(np.mean(sim.state.x[:, 2]))


def test_mesh_box_and_planes_settle_to_the_same_bed_height(beds):
    (planes, _), (meshed, _) = beds
    n = planes.n
    assert n == meshed.n > 370  # the random packing placed most of the 400
    for sim in (planes, meshed):
        m = float(np.mean(sim.state.mass))
        ke_t = sim.state.kinetic_energy()[0]
        assert ke_t / (n * m * 9.81 * 2 * R) < 1e-4  # settled: kinetic energy << one diameter of drop
        assert np.all(sim.state.x[:, :2] > 0) and np.all(sim.state.x[:, :2] < 0.03)  # nobody escaped
    h_planes, h_mesh = _height(planes), _height(meshed)
    assert 0.02 < h_planes < 0.05  # a bed of about 9 layers
    assert h_mesh == pytest.approx(h_planes, rel=0.01)


def test_the_mesh_box_carries_the_weight_of_the_bed(beds):
    _, (meshed, box) = beds
    weight = float(np.sum(meshed.state.mass)) * 9.81
    assert box.force[2] == pytest.approx(-weight, rel=0.01)  # the bed pushes the box down
    assert abs(box.force[0]) < 0.01 * weight and abs(box.force[1]) < 0.01 * weight
    assert box.n_contacts > 100
    # the bottom layer rests on the floor: as many floor contacts as particles touching z = 0
    touching = int(np.sum(meshed.state.x[:, 2] < meshed.state.radius))
    particles, _ = box.contacts()
    assert len(np.unique(particles)) >= touching
    assert math.isfinite(float(box.torque[0]))
