"""The draw-down validation scene (dem.scenes.draw_down): material leaves the upper box through
the flap, forms a heap on the platform and spills into the lower box; both angles are measured.
Wood pellets (Table 5.1: multi-sphere) fill the box as the lifting cylinder's four-sphere clumps;
the sphere materials are filled as before. A tiny channel (12 x 3 cm) keeps it fast; the default
channel is a DEM run of minutes on a loaded machine (slow)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dem.bodies_clumps import clump_set
from dem.calibration_materials import table_5_1
from dem.scenes.draw_down import DrawDown, DrawDownConfig
from dem.state import BODY_MEMBER

PARAMS = {"cof": 0.5, "cor": 0.4, "corf": 0.3, "cohesion_j_m3": 0.0}
TINY = DrawDownConfig(width_m=0.12, depth_m=0.03, z_box_m=0.12, fill_m=0.05, z_platform_m=0.05,
                      platform_half_m=0.04, fill_settle_s=0.3, run_s=0.8)


def _member_distances(sim, cs) -> np.ndarray:
    """(B, 4, 4) distances (m) between the members of every clump."""
    xm = sim.state.x[cs.members].reshape(len(cs), 4, 3)
    return np.linalg.norm(xm[:, :, None, :] - xm[:, None, :, :], axis=-1)


def test_wood_pellet_draw_down_fills_rigid_clumps_that_flow_and_give_both_angles(tmp_path):
    bulk = table_5_1("wood_pellets").with_density(1327.8)  # the calibrated set's adjusted density
    dd = DrawDown(bulk, TINY, cache_dir=tmp_path)
    path = dd._cache_path(PARAMS)
    stale = dd._walls(PARAMS)  # a fill of spheres under the same key (as the draw-down filled pellets in s3)
    stale.add_particles(np.array([[0.0, 0.0, TINY.z_box_m + 0.005]]), 4e-3, "particle")
    stale.save(path)
    sim, flap = dd.filled(PARAMS)  # refilled: the cached bed has no clumps
    cs = clump_set(sim)
    assert cs is not None and len(cs) > 40 and dd.fill_cpu_s > 0.0
    assert sim.n == 4 * len(cs) and np.all(np.diff(cs.first) == 4)
    assert np.all(sim.state.flags == BODY_MEMBER)
    assert np.all(sim.state.x[:, 2] > TINY.z_box_m)  # all in the upper box before the flap opens
    mass0 = float(np.sum(sim.state.mass))
    d0 = _member_distances(sim, cs)
    again, _ = DrawDown(bulk, TINY, cache_dir=tmp_path).filled(PARAMS)  # the cached fill, restored
    assert clump_set(again) is not None and np.array_equal(again.state.x, sim.state.x)

    flap.set_motion(velocity=(0.0, TINY.flap_speed_m_s, 0.0))
    y0 = float(np.mean(flap.vertices[:, 1]))
    sim.run(TINY.run_s)
    moved = float(np.mean(flap.vertices[:, 1])) - y0
    assert moved == pytest.approx(TINY.flap_speed_m_s * TINY.run_s, rel=1e-6)  # the flap slid open
    assert np.max(np.abs(_member_distances(sim, cs) - d0)) < 1e-9  # rigid bodies over the whole run
    assert float(np.sum(sim.state.mass)) == pytest.approx(mass0, rel=1e-12)
    out = dd.measure(sim)
    n = out["particles"]
    assert out["bodies"] == len(cs) and n == 4 * len(cs)
    # the pellets ran out: some stayed, some on the platform, the rest spilled into the lower box
    assert 0 < out["left_in_box"] < n and 0 < out["on_platform"] < n
    assert out["left_in_box"] + out["on_platform"] < n
    for key in ("shear_angle_deg", "aor_platform_deg"):
        assert math.isfinite(out[key]) and 1.0 < out[key] < 80.0, out


def test_sphere_materials_fill_spheres_as_before():
    out = DrawDown(table_5_1("plastic_granulate"), TINY).run(PARAMS)
    # the tiny run of the scene before it learnt clumps (git 2f05220, same config and seed):
    # the sphere path is unchanged, so the run is the same to round-off
    assert out["bodies"] == out["particles"] == 131
    assert (out["left_in_box"], out["on_platform"]) == (52, 39)
    assert out["shear_angle_deg"] == pytest.approx(10.928693969337782, abs=1e-6)
    assert out["aor_platform_deg"] == pytest.approx(21.35977267145822, abs=1e-6)


@pytest.mark.slow
def test_draw_down_runs_and_measures_both_angles():
    dd = DrawDown(table_5_1("plastic_granulate"), DrawDownConfig(run_s=1.5))
    out = dd.run({"cof": 0.5, "cor": 0.4, "corf": 0.3, "cohesion_j_m3": 0.0})
    n = out["particles"]
    # mass is conserved between the three compartments: some stays, some on the platform, the rest below
    assert 0 < out["left_in_box"] < n and 0 < out["on_platform"] < n
    assert out["left_in_box"] + out["on_platform"] < n
    for key in ("shear_angle_deg", "aor_platform_deg"):
        assert math.isfinite(out[key]) and 5.0 < out[key] < 80.0, out
