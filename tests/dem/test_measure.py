"""Angles of repose measured on synthetic heaps and drum beds of known angle (dem.measure)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dem.errors import DemError
from dem.measure import dynamic_angle, robust_line, static_angle, static_angle_outline

R_P = 2e-3  # particle radius, m


def cone_heap(angle_deg: float, base_radius_m: float = 0.08, n: int = 30000, seed: int = 0,
              center=(0.01, -0.02), floor_z: float = 0.0) -> np.ndarray:
    """Particle centres filling a cone of the given slope (surface offset inwards by one radius)."""
    rng = np.random.default_rng(seed)
    t = math.tan(math.radians(angle_deg))
    height = base_radius_m * t
    pts = []
    while sum(len(p) for p in pts) < n:
        q = rng.uniform([-base_radius_m, -base_radius_m, 0.0], [base_radius_m, base_radius_m, height], (n, 3))
        rad = np.hypot(q[:, 0], q[:, 1])
        surface = (height - q[:, 2]) / t  # radius of the cone at that height
        pts.append(q[rad + R_P / math.sin(math.radians(angle_deg)) <= surface])
    x = np.concatenate(pts)[:n]
    x[:, 0] += center[0]
    x[:, 1] += center[1]
    x[:, 2] += floor_z + R_P
    return x


def drum_bed(angle_deg: float, drum_r: float = 0.105, length: float = 0.275, n: int = 100000,
             seed: int = 1) -> np.ndarray:
    """Centres filling a drum (axis y through the origin) below a plane surface inclined at angle."""
    rng = np.random.default_rng(seed)
    s = math.tan(math.radians(angle_deg))
    out = []
    while sum(len(p) for p in out) < n:
        q = rng.uniform([-drum_r, -0.5 * length, -drum_r], [drum_r, 0.5 * length, drum_r], (n, 3))
        inside = np.hypot(q[:, 0], q[:, 2]) <= drum_r - R_P
        below = q[:, 2] <= s * q[:, 0] - 0.01 - R_P * math.sqrt(1 + s * s)
        out.append(q[inside & below])
    return np.concatenate(out)[:n]


@pytest.mark.parametrize("angle", [20.0, 25.7, 36.6, 45.0, 60.7])
def test_static_angle_of_synthetic_cone(angle):
    x = cone_heap(angle)
    res = static_angle(x, R_P, floor_z=0.0)
    assert abs(res.angle_deg - angle) < 0.5, res
    assert len(res.sides_deg) == 4
    assert max(res.sides_deg) - min(res.sides_deg) < 2.0


def test_static_angle_ignores_stray_particles():
    x = cone_heap(30.0)
    clean = static_angle(x, R_P, floor_z=0.0).angle_deg
    strays = np.array([[0.15, 0.0, R_P], [-0.02, 0.16, R_P], [0.01, -0.2, R_P + 0.01], [-0.14, -0.1, 0.03]])
    dirty = static_angle(np.vstack([x, strays]), R_P, floor_z=0.0)
    assert abs(dirty.angle_deg - clean) < 0.2
    assert abs(dirty.angle_deg - 30.0) < 0.5
    # a small clump of three touching strays far out is also not the heap's edge
    clump = np.array([[0.2, 0.0, R_P], [0.2 + 2 * R_P, 0.0, R_P], [0.2 + R_P, 1.7 * R_P, R_P]])
    again = static_angle(np.vstack([x, clump]), R_P, floor_z=0.0)
    assert abs(again.angle_deg - 30.0) < 0.5


@pytest.mark.parametrize("angle", [20.0, 25.7, 30.6, 36.6, 45.0, 60.7])
@pytest.mark.parametrize("directions", [4, 16])
def test_outline_angle_of_synthetic_cone(angle, directions):
    res = static_angle_outline(cone_heap(angle), R_P, floor_z=0.0, directions=directions)
    assert abs(res.angle_deg - angle) < 0.5, res
    assert len(res.sides_deg) == directions
    assert max(res.sides_deg) - min(res.sides_deg) < 2.0


def test_outline_of_an_off_centre_lopsided_heap():
    """The outline's slope per side does not depend on where the heap's axis is; a heap steeper on
    one side (+x) than on the other reads the mean of its sides."""
    x = cone_heap(30.0, center=(0.03, -0.04))
    assert abs(static_angle_outline(x, R_P).angle_deg - 30.0) < 0.5
    steep = cone_heap(40.0, n=30000, seed=3)
    flat = cone_heap(25.0, base_radius_m=0.08 * math.tan(math.radians(40.0)) / math.tan(math.radians(25.0)),
                     n=60000, seed=4)  # as high as the steep one
    half = np.vstack([steep[steep[:, 0] >= 0.0], flat[flat[:, 0] < 0.0]])
    res = static_angle_outline(half, R_P, directions=4)
    assert res.sides_deg[0] == pytest.approx(40.0, abs=1.0)  # +x
    assert res.sides_deg[2] == pytest.approx(25.0, abs=1.0)  # -x


def test_outline_ignores_stray_particles_and_names_a_flat_bed():
    x = cone_heap(30.0)
    strays = np.array([[0.15, 0.0, R_P], [-0.02, 0.16, R_P], [0.01, -0.2, R_P + 0.01], [-0.14, -0.1, 0.03]])
    assert abs(static_angle_outline(np.vstack([x, strays]), R_P).angle_deg - 30.0) < 0.5
    bed = np.random.default_rng(2).uniform([-0.05, -0.05, R_P], [0.05, 0.05, 1.2 * R_P], (3000, 3))
    with pytest.raises(DemError, match="too flat"):
        static_angle_outline(bed, R_P)


@pytest.mark.parametrize("angle", [25.0, 30.6, 42.8])
def test_dynamic_angle_of_synthetic_drum_bed(angle):
    x = drum_bed(angle)
    res = dynamic_angle(x, R_P, center=(0.0, 0.0, 0.0), drum_radius_m=0.105, length_m=0.275)
    assert abs(res.angle_deg - angle) < 0.5, res
    assert len(res.sides_deg) == 2


def test_dynamic_angle_with_strays_in_the_air():
    x = drum_bed(35.0)
    strays = np.array([[0.0, 0.13, 0.06], [0.03, -0.13, 0.08], [-0.05, 0.135, 0.02]])
    res = dynamic_angle(np.vstack([x, strays]), R_P, center=(0.0, 0.0, 0.0), drum_radius_m=0.105,
                        length_m=0.275)
    assert abs(res.angle_deg - 35.0) < 0.5


def test_robust_line_drops_an_outlier():
    u = np.linspace(0, 1, 12)
    v = 2.0 * u + 1.0
    v[5] += 3.0
    a, b, kept = robust_line(u, v)
    assert a == pytest.approx(2.0, abs=1e-9) and b == pytest.approx(1.0, abs=1e-9)
    assert kept == 11


def test_errors_name_the_problem():
    with pytest.raises(DemError, match="shape"):
        static_angle(np.zeros((20, 2)), R_P)
    spread = np.random.default_rng(0).uniform(-1, 1, (50, 3))  # nothing touches
    with pytest.raises(DemError, match="touch"):
        static_angle(spread, R_P)
