"""The lifting-cylinder test of the static angle of repose (reference 5.4.1, Fig. 5.10).

A hollow steel cylinder (100 mm diameter) standing on a steel floor is filled once with the
material and the settled state is cached as a checkpoint. Each evaluation restores it, sets the
calibration parameters, lifts the cylinder at 12 mm/s until its rim clears the bed, lets the heap
settle and measures the static angle (dem.measure.static_angle). The fill also gives the bulk
density (mass over the filled cylinder volume), used to adjust the particle density (5.2.1).
SI units.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from dem.calibration_materials import BulkMaterial, apply, materials
from dem.errors import DemError
from dem.insertion import random_in_box
from dem.measure import static_angle
from dem.simulation import Simulation

FILL_PARAMS = {"cof": 0.5, "cor": 0.3, "corf": 0.1, "cohesion_j_m3": 0.0}
"""Pair properties while filling and settling (the filled state is shared by all evaluations)."""
CACHE_DIR = Path("results/calibration_cache")


@dataclass(frozen=True)
class LiftingCylinderConfig:
    """Geometry and run lengths; defaults: the reference's cylinder, a short bed for speed."""

    diameter_m: float = 0.100
    fill_height_m: float = 0.06
    lift_speed_m_s: float = 0.012
    dt_s: float = 5e-5
    fill_settle_s: float = 0.6
    lift_clearance_m: float = 0.01
    """Lift until the rim is this far above the bed's top."""
    settle_s: float = 0.5
    """Run on after the cylinder is clear, for the heap to come to rest."""
    seed: int = 0


def settle(sim: Simulation, max_s: float, speed_m_s: float = 0.01, chunk_s: float = 0.05) -> float:
    """Run until the fastest particle is slower than ``speed_m_s`` (or ``max_s``); returns time run."""
    t = 0.0
    while t < max_s:
        sim.run(chunk_s)
        t += chunk_s
        if float(np.max(np.linalg.norm(sim.state.v, axis=1))) < speed_m_s:
            break
    return t


def cache_key(kind: str, bulk: BulkMaterial, cfg) -> str:
    blob = json.dumps({"kind": kind, "bulk": asdict(bulk), "cfg": asdict(cfg)}, sort_keys=True)
    return f"{kind}_{bulk.name}_{hashlib.sha1(blob.encode()).hexdigest()[:10]}"


def bed_top(x: np.ndarray, r: np.ndarray, radius_m: float, cell_m: float) -> float:
    """Mean height of the bed's surface: the highest particle top per x-y cell inside radius_m."""
    keep = np.hypot(x[:, 0], x[:, 1]) < radius_m
    cells = np.floor(x[keep, :2] / cell_m).astype(np.int64)
    top: dict[tuple[int, int], float] = {}
    for c, z in zip(map(tuple, cells), x[keep, 2] + r[keep], strict=True):
        top[c] = max(top.get(c, -math.inf), float(z))  # type: ignore[index]
    return float(np.mean(list(top.values())))


class LiftingCylinder:
    """The static scene of one bulk material; ``evaluate(params)`` returns the static angle (deg)."""

    def __init__(self, bulk: BulkMaterial, cfg: LiftingCylinderConfig | None = None,
                 cache_dir: Path = CACHE_DIR):
        self.bulk, self.cfg = bulk, cfg or LiftingCylinderConfig()
        self.path = Path(cache_dir) / f"{cache_key('lifting_cylinder', bulk, self.cfg)}.npz"
        self.n_particles = 0
        self.bulk_density = math.nan

    def _walls(self) -> Simulation:
        c = self.cfg
        sim = Simulation(c.dt_s, materials(self.bulk, FILL_PARAMS), parallel=False)
        sim.add_plane((0, 0, 0), (0, 0, 1), "steel", name="floor")
        sim.add_cylinder((0, 0, 0), (0, 0, 1), 0.5 * c.diameter_m, "steel", inside=True,
                         axial_range_m=(0.0, 1.5 * c.fill_height_m), name="cylinder")
        return sim

    def _build(self) -> Simulation:
        c, b = self.cfg, self.bulk
        rad = 0.5 * c.diameter_m
        sim = self._walls()
        rng = np.random.default_rng(c.seed)
        n_try = int(3 * math.pi * rad**2 * 1.6 * c.fill_height_m / (4 / 3 * math.pi * b.radius_max_m**3))
        radii = rng.uniform(b.radius_min_m, b.radius_max_m, n_try)
        lo = (-rad + b.radius_max_m, -rad + b.radius_max_m, b.radius_max_m)
        hi = (rad - b.radius_max_m, rad - b.radius_max_m, 1.6 * c.fill_height_m)
        x, r = random_in_box(lo, hi, radii, seed=c.seed)
        inside = np.hypot(x[:, 0], x[:, 1]) < rad - r
        sim.add_particles(x[inside], r[inside], "particle")
        return sim

    def fill(self) -> Simulation:
        """Fill and settle once (or load the cached checkpoint); trims the bed to the fill height."""
        if self.path.exists():
            sim = Simulation.load(self.path)
        else:
            sim = self._build()
            settle(sim, self.cfg.fill_settle_s)
            keep = sim.state.x[:, 2] + sim.state.radius <= self.cfg.fill_height_m
            sim = _rebuilt_with(sim, keep, self)
            settle(sim, 0.3)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sim.save(self.path)
        st = sim.state
        self.n_particles = st.n
        top = bed_top(st.x, st.radius, 0.5 * self.cfg.diameter_m - 2 * self.bulk.radius_max_m,
                      4 * self.bulk.radius_max_m)
        self.bulk_density = float(np.sum(st.mass) / (math.pi * (0.5 * self.cfg.diameter_m) ** 2 * top))
        return sim

    def evaluate(self, params: dict[str, float]) -> float:
        """Static angle of repose (deg) of one parameter set (a flat bed: its overall slope)."""
        sim = self.fill()
        apply(sim, self.bulk, params)
        cyl = next(g for g in sim.geometries if g.name == "cylinder")
        top = float(np.max(sim.state.x[:, 2] + sim.state.radius))
        cyl.velocity = (0.0, 0.0, self.cfg.lift_speed_m_s)
        sim.run((top + self.cfg.lift_clearance_m) / self.cfg.lift_speed_m_s)
        cyl.velocity = (0.0, 0.0, 0.0)
        cyl.active = False  # clear of the heap: no more contacts to look for
        settle(sim, self.cfg.settle_s)
        x, r = sim.state.x, sim.state.radius
        try:
            return static_angle(x, r, floor_z=0.0, center_xy=(0.0, 0.0)).angle_deg
        except DemError:
            # no heap to fit (the bed ran out flat): the overall slope, height over the spread
            spread = float(np.percentile(np.hypot(x[:, 0], x[:, 1]), 95))
            slope = math.degrees(math.atan2(float(np.max(x[:, 2] - r)), max(spread, 1e-9)))
            return max(slope, 0.1)  # 0 is reserved for 'left the grid' (eq. 5.8)


def _rebuilt_with(sim: Simulation, keep: np.ndarray, scene: LiftingCylinder) -> Simulation:
    """A fresh simulation with the same walls and only the kept particles (at rest)."""
    out = scene._walls()
    st = sim.state
    out.add_particles(st.x[keep], st.radius[keep], "particle")
    return out


def adjust_density(bulk: BulkMaterial, cfg: LiftingCylinderConfig | None = None, cache_dir: Path = CACHE_DIR,
                   iterations: int = 2, rel_tol: float = 0.01) -> tuple[BulkMaterial, list[float]]:
    """Cylinder-fill density adjustment (5.2.1): fill, measure the bulk density, scale the particle
    density by target / measured; repeat until within ``rel_tol``. Returns the material and the
    measured bulk densities (kg/m^3) of each fill."""
    measured = []
    for _ in range(iterations + 1):
        scene = LiftingCylinder(bulk, cfg, cache_dir)
        scene.fill()
        measured.append(scene.bulk_density)
        if abs(scene.bulk_density / bulk.bulk_density - 1.0) <= rel_tol:
            break
        bulk = bulk.with_density(bulk.density * bulk.bulk_density / scene.bulk_density)
    return bulk, measured
