"""The draw-down validation test (reference 5.1, Fig. 5.4), as a quasi-2D channel.

An upper box is filled; a flap in one half of its floor slides away; the material runs out onto
a middle platform, where it forms a heap, and over its edges into the lower box. Measured: the
shear angle of the material left in the upper box (its free surface, sloping down towards the
opening) and the angle of repose of the heap on the platform (both flanks).

Layout (x across, z up, y the channel's depth between two steel walls)::

    |  upper box    |      z_box + fill
    |_______|~flap~ |      z_box       (fixed floor x < 0, flap x > 0)
    |    ___=___    |      z_platform  (platform |x| < platform_half_m)
    |_______________|      0           (lower box floor)

The flap and the platform are triangle meshes (finite walls); everything else is analytic.
The reference gives no dimensions; these are chosen to hold a few particle diameters of depth.
SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dem.calibration_materials import BulkMaterial, materials
from dem.errors import DemError
from dem.insertion import random_in_box
from dem.measure import robust_line
from dem.scenes.lifting_cylinder import settle
from dem.simulation import Simulation


@dataclass(frozen=True)
class DrawDownConfig:
    """Geometry (m) and run lengths (s) of the channel."""

    width_m: float = 0.20
    depth_m: float = 0.05
    z_box_m: float = 0.20
    fill_m: float = 0.08
    z_platform_m: float = 0.08
    platform_half_m: float = 0.06
    dt_s: float = 5e-5
    fill_settle_s: float = 0.5
    run_s: float = 2.0
    flap_speed_m_s: float = 3.0
    seed: int = 0


def _rect(x0: float, x1: float, y0: float, y1: float, z: float) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def _profile_angle(x: np.ndarray, z: np.ndarray, lo: float, hi: float, bin_m: float) -> float:
    """Slope angle (deg) of the highest particle per bin of x in lo..hi."""
    edges = np.arange(lo, hi + 1e-12, bin_m)
    pu, pv = [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        inb = (x >= a) & (x < b)
        if np.any(inb):
            k = np.argmax(z[inb])
            pu.append(float(x[inb][k]))
            pv.append(float(z[inb][k]))
    if len(pu) < 3:
        return math.nan
    slope, _, _ = robust_line(np.array(pu), np.array(pv))
    return math.degrees(math.atan(abs(slope)))


class DrawDown:
    """Build, run and measure the draw-down test of one parameter set."""

    def __init__(self, bulk: BulkMaterial, cfg: DrawDownConfig | None = None):
        self.bulk, self.cfg = bulk, cfg or DrawDownConfig()

    def build(self, params: dict[str, float]) -> tuple[Simulation, object]:
        c, b = self.cfg, self.bulk
        hw, hd = 0.5 * c.width_m, 0.5 * c.depth_m
        sim = Simulation(c.dt_s, materials(b, params), parallel=False)
        sim.add_plane((0, 0, 0), (0, 0, 1), "steel", name="floor")
        sim.add_plane((-hw, 0, 0), (1, 0, 0), "steel", name="x_lo")
        sim.add_plane((hw, 0, 0), (-1, 0, 0), "steel", name="x_hi")
        sim.add_plane((0, -hd, 0), (0, 1, 0), "steel", name="y_lo")
        sim.add_plane((0, hd, 0), (0, -1, 0), "steel", name="y_hi")
        sim.add_mesh(_rect(-hw, 0.0, -hd, hd, c.z_box_m), "steel", name="box_floor")
        flap = sim.add_mesh(_rect(0.0, hw, -hd, hd, c.z_box_m), "steel", name="flap")
        sim.add_mesh(_rect(-c.platform_half_m, c.platform_half_m, -hd, hd, c.z_platform_m), "steel",
                     name="platform")
        rng = np.random.default_rng(c.seed)
        rmax = b.radius_max_m
        lo = (-hw + rmax, -hd + rmax, c.z_box_m + rmax)
        hi = (hw - rmax, hd - rmax, c.z_box_m + 1.6 * c.fill_m)
        n = int(1.6 * c.fill_m * c.width_m * c.depth_m / (4 / 3 * math.pi * rmax**3))
        x, r = random_in_box(lo, hi, rng.uniform(b.radius_min_m, rmax, n), seed=c.seed)
        sim.add_particles(x, r, "particle")
        return sim, flap

    def run(self, params: dict[str, float]) -> dict[str, float]:
        """Shear angle (upper box) and angle of repose (platform), deg, with the particle count."""
        c = self.cfg
        sim, flap = self.build(params)
        settle(sim, c.fill_settle_s)
        flap.set_motion(velocity=(0.0, c.flap_speed_m_s, 0.0))  # slides out sideways, a gate
        sim.run(c.run_s)
        x, r = sim.state.x, sim.state.radius
        d = 2.0 * float(np.mean(r))
        upper = x[:, 2] > c.z_box_m
        on_platform = (x[:, 2] > c.z_platform_m) & (x[:, 2] < c.z_box_m) & \
            (np.abs(x[:, 0]) < c.platform_half_m)
        hw = 0.5 * c.width_m
        shear = _profile_angle(x[upper, 0], x[upper, 2] + r[upper], -hw + d, 0.0, d)
        flanks = [_profile_angle(x[on_platform, 0], x[on_platform, 2] + r[on_platform], a, b, d)
                  for a, b in ((-c.platform_half_m, -0.2 * c.platform_half_m),
                               (0.2 * c.platform_half_m, c.platform_half_m))]
        flanks = [f for f in flanks if math.isfinite(f)]
        if not flanks or not math.isfinite(shear):
            raise DemError(f"draw_down: nothing to measure ({int(upper.sum())} particles left above, "
                           f"{int(on_platform.sum())} on the platform); longer run_s or a larger fill_m")
        return {"shear_angle_deg": shear, "aor_platform_deg": float(np.mean(flanks)),
                "particles": float(sim.state.n), "left_in_box": float(upper.sum()),
                "on_platform": float(on_platform.sum())}
