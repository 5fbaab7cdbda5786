"""Wood pellets (Table 5.1: four-sphere clumps) in the calibration scenes: random insertion without
overlaps, fills trimmed to whole clumps and cached with their ClumpSet, the cylinder-fill density
adjustment (5.2.1), both angles read from a small lifting cylinder and drum."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from dem.bodies_clumps import clump_set, pellet_template, random_clumps
from dem.calibration_materials import table_5_1
from dem.scenes.lifting_cylinder import LiftingCylinder, LiftingCylinderConfig, adjust_density
from dem.scenes.rotating_drum import RotatingDrum, RotatingDrumConfig
from dem.state import BODY_MEMBER

PARAMS = {"cof": 0.4, "cor": 0.4, "corf": 0.3, "cohesion_j_m3": 0.0}  # Table 5.4's wood pellets
SMALL_CYL = LiftingCylinderConfig(diameter_m=0.08, fill_height_m=0.03, lift_speed_m_s=0.05, fill_settle_s=0.5,
                                  settle_s=0.3, measure="surface", wall_cohesion=False)
SMALL_DRUM = RotatingDrumConfig(diameter_m=0.15, length_m=0.05, fill_fraction=0.3, spin_up_s=0.6, snapshots=3,
                                snapshot_every_s=0.1, bed_only=True, wall_cohesion=False)


def test_random_pellets_do_not_overlap_and_stay_inside():
    t = pellet_template(4e-3, 1000.0)
    rad = 0.04

    def inside(xm, r):
        return np.hypot(xm[:, 0], xm[:, 1]) < rad - r

    c, q = random_clumps(t, 60, (-rad, -rad, 0.0), (rad, rad, 0.05), seed=1, inside=inside)
    assert len(c) == 60 and q.shape == (60, 4)
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    rot = np.array([[[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]
                    for w, x, y, z in q])
    xm = (c[:, None, :] + np.einsum("bij,mj->bmi", rot, t.offsets_m)).reshape(-1, 3)
    assert np.all(inside(xm, 4e-3))
    body = np.repeat(np.arange(60), 4)
    d = np.linalg.norm(xm[:, None] - xm[None], axis=-1)
    other = body[:, None] != body[None, :]
    assert d[other].min() >= 8e-3  # members of different pellets at least two radii apart
    # a full container: the insertion gives up instead of looping
    c2, _ = random_clumps(t, 10**5, (-rad, -rad, 0.0), (rad, rad, 0.02), seed=1, inside=inside)
    assert 10 < len(c2) < 400


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("pellets")


def test_lifting_cylinder_with_pellets_fills_whole_clumps_and_reads_a_heap(cache):
    bulk = table_5_1("wood_pellets").with_density(1000.0)
    scene = LiftingCylinder(bulk, SMALL_CYL, cache)
    stale = scene._walls()  # a bed of spheres under the same key (as session 2 cached wood pellets)
    stale.add_particles(np.array([[0.0, 0.0, 0.005]]), 4e-3, "particle")
    scene.path.parent.mkdir(parents=True, exist_ok=True)
    stale.save(scene.path)
    sim = scene.fill()  # refills: the cached bed has no clumps
    cs = clump_set(sim)
    assert cs is not None and sim._compiled_clumps() is cs  # restored from the checkpoint, compiled
    assert sim.n == 4 * len(cs) and len(cs) > 40
    assert np.all(sim.state.flags == BODY_MEMBER)
    assert np.all(np.diff(cs.first) == 4)
    top = float(np.max(sim.state.x[:, 2] + sim.state.radius))
    assert SMALL_CYL.fill_height_m - 0.01 < top <= SMALL_CYL.fill_height_m + 2e-3  # trimmed, whole pellets
    solid = scene.bulk_density / bulk.density  # a thin bed of 20 mm rods: its mean top is rough
    assert 0.3 < solid < 0.9
    angle = scene.evaluate(PARAMS)
    assert 5.0 < angle < 70.0
    heap = clump_set(scene.run(PARAMS))
    assert np.abs(heap.bodies.vel).max() < 0.05  # it settled


def test_cylinder_fill_density_adjustment_with_pellets(cache):
    bulk = table_5_1("wood_pellets")
    adjusted, measured = adjust_density(bulk, SMALL_CYL, cache, iterations=1, rel_tol=1e-3)
    assert len(measured) == 2
    assert adjusted.density != pytest.approx(bulk.density)
    assert abs(measured[1] / bulk.bulk_density - 1) < abs(measured[0] / bulk.bulk_density - 1)
    assert adjusted.provenance()["shape"] == "multi-sphere" and adjusted.upscaling == 1.0


def test_drum_with_pellets_reads_a_dynamic_angle(cache):
    bulk = table_5_1("wood_pellets").with_density(1000.0)
    drum = RotatingDrum(bulk, SMALL_DRUM, cache)
    sim = drum.fill()
    cs = clump_set(sim)
    assert cs is not None and sim._compiled_clumps() is cs
    t = pellet_template(bulk.radius_max_m, bulk.density)
    vol = SMALL_DRUM.fill_fraction * math.pi * 0.075**2 * SMALL_DRUM.length_m
    assert len(cs) == int(0.55 * vol * bulk.density / t.mass_kg)
    r = math.hypot  # every member inside the drum
    assert max(r(x, z) for x, _, z in sim.state.x) < 0.075
    out = drum.evaluate_detail(PARAMS)
    assert len(out["faces_snapshots"]) == 3
    assert 15.0 < out["faces"] < 75.0
    assert replace(SMALL_DRUM, seed=1) != SMALL_DRUM  # (seeds give other fills; used by the scatter study)
