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
A material whose Table 5.1 shape is "multi-sphere" (wood pellets) fills the upper box with the
four-sphere clumps of the lifting cylinder (dem.bodies_clumps.fill_with_pellets), poured from a
taller layer because random insertion packs rods loosely. With a ``cache_dir`` the settled fill
(before the flap opens) is kept as a checkpoint per material, config and parameter set (the fill
settles with the evaluated parameters); a cached fill of spheres for a multi-sphere material is
refilled. SI units.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dem.bodies_clumps import bed_matches, checkpoint_interactions, clump_set, fill_with_pellets
from dem.calibration_materials import BulkMaterial, apply, materials
from dem.errors import DemError
from dem.insertion import random_in_box
from dem.measure import robust_line
from dem.scenes.lifting_cylinder import cache_key, settle
from dem.simulation import Simulation

PELLET_POUR = 2.2
"""Pellets are inserted in a layer this many times fill_m deep: random insertion of rods packs at
a solid fraction of ~0.25 and the settled bed at ~0.5 (docs/calibration.md, section 6)."""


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
    wall_cohesion: bool = True
    """Cohesion also between particles and the steel walls (False: the material's own only, as the
    live calibration scenes read it: lifting_cylinder.live_config; see calibration_materials.apply)."""


def _rect(x0: float, x1: float, y0: float, y1: float, z: float) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], dtype=float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def _profile(x: np.ndarray, z: np.ndarray, lo: float, hi: float, bin_m: float) -> tuple[np.ndarray, ...]:
    """The highest particle (x, z) per bin of x in lo..hi (m)."""
    edges = np.arange(lo, hi + 1e-12, bin_m)
    pu, pv = [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        inb = (x >= a) & (x < b)
        if np.any(inb):
            k = np.argmax(z[inb])
            pu.append(float(x[inb][k]))
            pv.append(float(z[inb][k]))
    return np.array(pu), np.array(pv)


def _line_angle(pu: np.ndarray, pv: np.ndarray) -> float:
    """Angle (deg) of the robust line through the points, NaN for fewer than three."""
    if len(pu) < 3:
        return math.nan
    slope, _, _ = robust_line(pu, pv)
    return math.degrees(math.atan(abs(slope)))


def _profile_angle(x: np.ndarray, z: np.ndarray, lo: float, hi: float, bin_m: float) -> float:
    """Slope angle (deg) of the highest particle per bin of x in lo..hi."""
    return _line_angle(*_profile(x, z, lo, hi, bin_m))


class DrawDown:
    """Build, run and measure the draw-down test of one parameter set."""

    def __init__(self, bulk: BulkMaterial, cfg: DrawDownConfig | None = None, cache_dir: Path | None = None):
        self.bulk, self.cfg = bulk, cfg or DrawDownConfig()
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self.fill_cpu_s = 0.0
        """CPU seconds of the last fill and settle (0 when it came from the cache)."""

    def _walls(self, params: dict[str, float]) -> Simulation:
        """The channel, the box floor, the flap and the platform (no particles)."""
        c = self.cfg
        hw, hd = 0.5 * c.width_m, 0.5 * c.depth_m
        sim = Simulation(c.dt_s, materials(self.bulk, params), parallel=False)
        if not c.wall_cohesion:
            apply(sim, self.bulk, params, wall_cohesion=False)
        sim.add_plane((0, 0, 0), (0, 0, 1), "steel", name="floor")
        sim.add_plane((-hw, 0, 0), (1, 0, 0), "steel", name="x_lo")
        sim.add_plane((hw, 0, 0), (-1, 0, 0), "steel", name="x_hi")
        sim.add_plane((0, -hd, 0), (0, 1, 0), "steel", name="y_lo")
        sim.add_plane((0, hd, 0), (0, -1, 0), "steel", name="y_hi")
        sim.add_mesh(_rect(-hw, 0.0, -hd, hd, c.z_box_m), "steel", name="box_floor")
        sim.add_mesh(_rect(0.0, hw, -hd, hd, c.z_box_m), "steel", name="flap")
        sim.add_mesh(_rect(-c.platform_half_m, c.platform_half_m, -hd, hd, c.z_platform_m), "steel",
                     name="platform")
        return sim

    def build(self, params: dict[str, float]) -> tuple[Simulation, object]:
        """The channel filled (not settled) with the material; returns it and the flap."""
        c, b = self.cfg, self.bulk
        hw, hd = 0.5 * c.width_m, 0.5 * c.depth_m
        sim = self._walls(params)
        rmax = b.radius_max_m
        if b.shape == "multi-sphere":
            top = c.z_box_m + PELLET_POUR * c.fill_m
            fill_with_pellets(sim, rmax, b.density, (-hw, -hd, c.z_box_m), (hw, hd, top), c.seed,
                              inside=lambda xm, r: _inside_box(xm, r, hw, hd, c.z_box_m))
            return sim, _flap(sim)
        rng = np.random.default_rng(c.seed)
        lo = (-hw + rmax, -hd + rmax, c.z_box_m + rmax)
        hi = (hw - rmax, hd - rmax, c.z_box_m + 1.6 * c.fill_m)
        n = int(1.6 * c.fill_m * c.width_m * c.depth_m / (4 / 3 * math.pi * rmax**3))
        x, r = random_in_box(lo, hi, rng.uniform(b.radius_min_m, rmax, n), seed=c.seed)
        sim.add_particles(x, r, "particle")
        return sim, _flap(sim)

    def _cache_path(self, params: dict[str, float]) -> Path | None:
        if self.cache_dir is None:
            return None
        p = hashlib.sha1(json.dumps({k: float(v) for k, v in params.items()}, sort_keys=True).encode())
        return self.cache_dir / f"{cache_key('draw_down', self.bulk, self.cfg)}_{p.hexdigest()[:8]}.npz"

    def filled(self, params: dict[str, float]) -> tuple[Simulation, object]:
        """The settled fill with the flap still closed: built and settled, or restored from the cache."""
        path = self._cache_path(params)
        if path is not None and path.exists():
            walls = self._walls(params)
            meshes = [g for g in walls.geometries if g.wall_row() is None]
            sim = Simulation.load(path, geometries=meshes, interactions=checkpoint_interactions(path))
            if bed_matches(sim, self.bulk.shape):
                self.fill_cpu_s = 0.0
                return sim, _flap(sim)
            # a fill of spheres cached for a multi-sphere material (or the reverse): fill again
        t0 = time.process_time()
        sim, flap = self.build(params)
        settle(sim, self.cfg.fill_settle_s)
        self.fill_cpu_s = time.process_time() - t0
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            sim.save(path)
        return sim, flap

    def simulate(self, params: dict[str, float]) -> Simulation:
        """Fill, open the flap and let the material run for ``run_s``; the final state."""
        sim, flap = self.filled(params)
        flap.set_motion(velocity=(0.0, self.cfg.flap_speed_m_s, 0.0))  # slides out sideways, a gate
        sim.run(self.cfg.run_s)
        return sim

    def measure(self, sim: Simulation) -> dict[str, float]:
        """Shear angle (upper box) and angle of repose (platform), deg, with the counts: particles
        (spheres; for clumps their members), bodies (clumps, or spheres) and where they lie. The
        shear angle fits the profile of the whole left half of the upper box (its undisturbed flat
        top included); the platform's flanks are its halves either side of x = 0."""
        c = self.cfg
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
        cs = clump_set(sim)
        return {"shear_angle_deg": shear, "aor_platform_deg": float(np.mean(flanks)),
                "particles": float(sim.state.n), "bodies": float(len(cs) if cs is not None else sim.state.n),
                "left_in_box": float(upper.sum()), "on_platform": float(on_platform.sum())}

    def run(self, params: dict[str, float]) -> dict[str, float]:
        """Shear angle (upper box) and angle of repose (platform), deg, with the particle count."""
        return self.measure(self.simulate(params))


def _flap(sim: Simulation):
    return next(g for g in sim.geometries if g.name == "flap")


def _inside_box(xm: np.ndarray, r: np.ndarray, hw: float, hd: float, z0: float) -> np.ndarray:
    """Members inside the upper box: clear of its side walls and above its floor (m)."""
    return (np.abs(xm[:, 0]) < hw - r) & (np.abs(xm[:, 1]) < hd - r) & (xm[:, 2] > z0 + r)


def main(argv: list[str] | None = None) -> dict:
    """``python -m dem.scenes.draw_down --material wood_pellets --density 1327.8 --params JSON``: one
    validation run in the default channel, logged per 0.1 s simulated, the result as JSON."""
    import argparse

    from tqdm import tqdm

    from dem.calibration_materials import table_5_1

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--material", default="wood_pellets")
    ap.add_argument("--density", type=float, default=0.0, help="particle density kg/m^3 (0: a guess)")
    ap.add_argument("--params", default='{"cof": 0.2, "cor": 0.4, "corf": 0.3, "cohesion_j_m3": 30000.0}')
    ap.add_argument("--cache-dir", default="results/calibration_cache")
    ap.add_argument("--no-wall-cohesion", action="store_true", help="no cohesion with the walls")
    ap.add_argument("--seed", type=int, default=0, help="seed of the fill")
    ap.add_argument("--out", default="", help="also write the result here (JSON)")
    ap.add_argument("--state", default="", help="write the final positions and radii (m) here (.npz)")
    a = ap.parse_args(argv)
    bulk = table_5_1(a.material)
    bulk = bulk.with_density(a.density) if a.density > 0 else bulk
    params = json.loads(a.params)
    cfg = DrawDownConfig(wall_cohesion=not a.no_wall_cohesion, seed=a.seed)
    dd = DrawDown(bulk, cfg, cache_dir=Path(a.cache_dir))
    t0 = time.process_time()
    sim, flap = dd.filled(params)
    top = float(np.percentile(sim.state.x[:, 2] + sim.state.radius, 95)) - dd.cfg.z_box_m
    vmax = float(np.max(np.linalg.norm(sim.state.v, axis=1)))
    print(f"fill: {sim.state.n} spheres (max speed {vmax:.4f} m/s), bed top (95th percentile) "
          f"{1e3 * top:.1f} mm over the box floor (fill_m {1e3 * dd.cfg.fill_m:.0f} mm), "
          f"fill CPU {dd.fill_cpu_s:.1f} s (0: cached)", flush=True)
    flap.set_motion(velocity=(0.0, dd.cfg.flap_speed_m_s, 0.0))
    chunks = max(1, round(dd.cfg.run_s / 0.1))
    for k in tqdm(range(chunks), desc="draw-down", mininterval=30):
        sim.run(dd.cfg.run_s / chunks)
        z = sim.state.x[:, 2]
        print(f"t {0.1 * (k + 1):.1f} s: above the box floor {int(np.sum(z > dd.cfg.z_box_m))}, "
              f"max speed {float(np.max(np.linalg.norm(sim.state.v, axis=1))):.3f} m/s", flush=True)
    out = {**dd.measure(sim), "cpu_s": time.process_time() - t0, "fill_cpu_s": dd.fill_cpu_s,
           "params": params, "material": bulk.provenance(), "config": dd.cfg.__dict__}
    print(json.dumps(out), flush=True)
    if a.out:
        Path(a.out).write_text(json.dumps(out, indent=1) + "\n")
    if a.state:
        np.savez_compressed(a.state, x=sim.state.x, radius=sim.state.radius)
    return out


if __name__ == "__main__":
    main()
