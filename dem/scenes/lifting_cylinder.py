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
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from dem.bodies_clumps import bed_matches, checkpoint_interactions, fill_with_pellets, keep_whole_clumps
from dem.calibration_materials import BulkMaterial, apply, materials
from dem.errors import DemError
from dem.insertion import random_in_box
from dem.measure import static_angle, static_angle_outline, static_angle_surface
from dem.provenance import engine_version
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
    measure: str = "sides"
    """'sides': Fig. 5.12's outermost particle per layer on ``directions`` sides (dem.measure.static_angle);
    'outline': Fig. 5.12's silhouette as a camera sees it, from ``directions`` sides
    (dem.measure.static_angle_outline); 'surface': a cone fitted to the whole heap surface
    (dem.measure.static_angle_surface)."""
    directions: int = 4
    """Sides of the heap measured by 'sides' and 'outline' (the reference: 4)."""
    heaps: int = 1
    """Heaps per evaluation, from fills of seeds seed, seed + 1, ...; the angle is their mean (one
    heap of ~560 particles scatters by ~1.3 deg between fills, see docs/calibration.md)."""
    wall_cohesion: bool = True
    """Cohesion also between particles and walls (False: the material's own only; see
    dem.calibration_materials.apply)."""
    density_fill_height_m: float = 0.0
    """Bed height of the cylinder fill that adjusts the particle density (adjust_density); 0: this
    config's own ``fill_height_m`` (a taller bed packs a little denser)."""


EVAL_ONLY = ("measure", "directions", "heaps", "wall_cohesion", "density_fill_height_m")
"""Config fields that do not change the filled state (left out of the fill's cache key)."""
MEASURES = ("sides", "outline", "surface")
"""The static readings every evaluation takes (``measure`` picks the one it returns)."""
STOOD_FRACTION = 0.1
"""Below this share of the particles outside the cylinder's footprint the bed stood as a column."""


def settle(sim: Simulation, max_s: float, speed_m_s: float = 0.01, chunk_s: float = 0.05) -> float:
    """Run until the fastest particle is slower than ``speed_m_s`` (or ``max_s``); returns time run."""
    t = 0.0
    while t < max_s:
        sim.run(chunk_s)
        t += chunk_s
        if float(np.max(np.linalg.norm(sim.state.v, axis=1))) < speed_m_s:
            break
    return t


def cache_key(kind: str, bulk: BulkMaterial, cfg, eval_only: tuple[str, ...] = ()) -> str:
    """File stem of a filled scene: kind, material, the config fields that shape the fill and the
    engine that fills it (a fill of another engine settles differently and reads other angles)."""
    c = {k: v for k, v in asdict(cfg).items() if k not in eval_only}
    blob = json.dumps({"kind": kind, "bulk": asdict(bulk), "cfg": c, "engine": engine_version()},
                      sort_keys=True)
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
        self.path = Path(cache_dir) / f"{cache_key('lifting_cylinder', bulk, self.cfg, EVAL_ONLY)}.npz"
        self.n_particles = 0
        self.bulk_density = math.nan
        self.last_heap: tuple[np.ndarray, np.ndarray] | None = None

    def _walls(self) -> Simulation:
        c = self.cfg
        sim = Simulation(c.dt_s, materials(self.bulk, FILL_PARAMS), parallel=False)
        sim.add_plane((0, 0, 0), (0, 0, 1), "steel", name="floor")
        tall = 4.2 if self.bulk.shape == "multi-sphere" else 1.5  # pellets are poured from 4x the bed height
        sim.add_cylinder((0, 0, 0), (0, 0, 1), 0.5 * c.diameter_m, "steel", inside=True,
                         axial_range_m=(0.0, tall * c.fill_height_m), name="cylinder")
        return sim

    def _build(self) -> Simulation:
        c, b = self.cfg, self.bulk
        rad = 0.5 * c.diameter_m
        sim = self._walls()
        if b.shape == "multi-sphere":  # wood pellets: four-sphere clumps, inserted loosely (a taller column)
            top = 4.0 * c.fill_height_m  # random insertion of rods packs loosely (solid fraction ~0.25)
            fill_with_pellets(sim, b.radius_max_m, b.density, (-rad, -rad, 0.0), (rad, rad, top), c.seed,
                              inside=lambda xm, r: np.hypot(xm[:, 0], xm[:, 1]) < rad - r)
            return sim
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
        sim = Simulation.load(self.path, interactions=checkpoint_interactions(self.path)) \
            if self.path.exists() else None
        if sim is not None and not bed_matches(sim, self.bulk.shape):
            sim = None  # a bed of spheres cached before multi-sphere materials were clumps: fill again
        if sim is None:
            sim = self._build()
            settle(sim, self.cfg.fill_settle_s)
            keep = sim.state.x[:, 2] + sim.state.radius <= self.cfg.fill_height_m
            sim = _rebuilt_with(sim, keep, self)
            settle(sim, 0.3)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sim.save(self.path)
            sim = Simulation.load(self.path, interactions=checkpoint_interactions(self.path))  # every
            # evaluation starts from the same restored state
        st = sim.state
        self.n_particles = st.n
        top = bed_top(st.x, st.radius, 0.5 * self.cfg.diameter_m - 2 * self.bulk.radius_max_m,
                      4 * self.bulk.radius_max_m)
        self.bulk_density = float(np.sum(st.mass) / (math.pi * (0.5 * self.cfg.diameter_m) ** 2 * top))
        return sim

    def evaluate(self, params: dict[str, float]) -> float:
        """Static angle of repose (deg) of one parameter set (a flat bed: its overall slope)."""
        return self.evaluate_detail(params)[self.cfg.measure]

    def evaluate_detail(self, params: dict[str, float]) -> dict:
        """Every reading, each the mean over ``cfg.heaps`` heaps: {'sides': deg, 'outline': deg,
        'surface': deg, 'sides_heaps': [...], ..., 'n_particles': N of the first heap}."""
        return self.combine([self.heap(k).heap_detail(params) for k in range(self.heaps())])

    def heaps(self) -> int:
        """Heaps per evaluation (checked, with the reading's name)."""
        c = self.cfg
        if c.measure not in MEASURES:
            raise DemError(f"LiftingCylinderConfig.measure='{c.measure}': use one of {', '.join(MEASURES)}")
        if c.heaps < 1:
            raise DemError(f"LiftingCylinderConfig.heaps={c.heaps}: need at least one heap")
        return c.heaps

    def heap(self, k: int) -> LiftingCylinder:
        """The scene of heap ``k`` of an evaluation: the fill of seed ``cfg.seed + k``."""
        if k == 0:
            return self
        cfg = replace(self.cfg, seed=self.cfg.seed + k, heaps=1)
        return LiftingCylinder(self.bulk, cfg, self.path.parent)

    @staticmethod
    def combine(runs: list[dict[str, float]]) -> dict:
        """The evaluation's readings from its heaps' (``heap_detail`` of heaps 0, 1, ... in order)."""
        out: dict = {m: float(np.mean([r[m] for r in runs])) for m in MEASURES}
        out.update({f"{m}_heaps": [r[m] for r in runs] for m in MEASURES})
        return {**out, "n_particles": runs[0]["n_particles"]}

    def heap_detail(self, params: dict[str, float]) -> dict[str, float]:
        """Every reading of this scene's one heap (its own fill; ``cfg.heaps`` is not used)."""
        sim = self.run(params)
        x, r = sim.state.x.copy(), sim.state.radius.copy()
        self.last_heap = (x, r)  # the settled heap (m), for diagnostics
        out = {m: read_heap(m, x, r, self.cfg.directions)[0] for m in MEASURES}
        outside = float(np.mean(np.hypot(x[:, 0], x[:, 1]) > 0.5 * self.cfg.diameter_m))
        if outside < STOOD_FRACTION:
            # the bed stood as a column (cohesion): its flat top is no slope; its wall is, as the
            # outermost particles per layer read it
            out["surface"] = out["sides"]
        return {**out, "n_particles": float(sim.state.n)}

    def run(self, params: dict[str, float]) -> Simulation:
        """Restore the fill, lift the cylinder at the configured speed, let the heap settle."""
        sim = self.fill()
        apply(sim, self.bulk, params, self.cfg.wall_cohesion)
        cyl = next(g for g in sim.geometries if g.name == "cylinder")
        top = float(np.max(sim.state.x[:, 2] + sim.state.radius))
        cyl.velocity = (0.0, 0.0, self.cfg.lift_speed_m_s)
        sim.run((top + self.cfg.lift_clearance_m) / self.cfg.lift_speed_m_s)
        cyl.velocity = (0.0, 0.0, 0.0)
        cyl.active = False  # clear of the heap: no more contacts to look for
        settle(sim, self.cfg.settle_s)
        return sim


def read_heap(measure: str, x: np.ndarray, r: np.ndarray, directions: int) -> tuple[float, bool]:
    """(deg, fitted): the heap's static angle by reading ``measure`` (one of MEASURES), or for a
    bed too flat to fit its overall slope (height over spread) and False."""
    readings = {"sides": lambda: static_angle(x, r, floor_z=0.0, center_xy=(0.0, 0.0), directions=directions),
                "outline": lambda: static_angle_outline(x, r, 0.0, directions),
                "surface": lambda: static_angle_surface(x, r, 0.0, (0.0, 0.0))}
    try:
        return readings[measure]().angle_deg, True
    except DemError:
        spread = float(np.percentile(np.hypot(x[:, 0], x[:, 1]), 95))
        slope = math.degrees(math.atan2(float(np.max(x[:, 2] - r)), max(spread, 1e-9)))
        return max(slope, 0.1), False  # 0 is reserved for 'left the grid' (eq. 5.8)


def _rebuilt_with(sim: Simulation, keep: np.ndarray, scene: LiftingCylinder) -> Simulation:
    """A fresh simulation with the same walls and only the kept particles (at rest)."""
    out = scene._walls()
    st = sim.state
    if sim.interactions:  # clumps: those with every member kept
        keep_whole_clumps(sim, out, keep)
        return out
    out.add_particles(st.x[keep], st.radius[keep], "particle")
    return out


def adjust_density(bulk: BulkMaterial, cfg: LiftingCylinderConfig | None = None, cache_dir: Path = CACHE_DIR,
                   iterations: int = 2, rel_tol: float = 0.01) -> tuple[BulkMaterial, list[float]]:
    """Cylinder-fill density adjustment (5.2.1): fill, measure the bulk density, scale the particle
    density by target / measured; repeat until within ``rel_tol``. Returns the material and the
    measured bulk densities (kg/m^3) of each fill."""
    measured = []
    if cfg is not None and cfg.density_fill_height_m > 0:
        cfg = replace(cfg, fill_height_m=cfg.density_fill_height_m, heaps=1)
    for _ in range(iterations + 1):
        scene = LiftingCylinder(bulk, cfg, cache_dir)
        scene.fill()
        measured.append(scene.bulk_density)
        if abs(scene.bulk_density / bulk.bulk_density - 1.0) <= rel_tol:
            break
        bulk = bulk.with_density(bulk.density * bulk.bulk_density / scene.bulk_density)
    return bulk, measured


LIVE_DT_S = {"plastic_granulate": 5e-5, "wood_pellets": 6.5e-5, "wet_sand": 3.6e-5}
"""Time steps of the live calibration: 16-20 % of the smallest particle's Rayleigh time (at 8e-5 s,
26 %, heaps of plastic granulate scattered twice as much between fills; docs/calibration.md).
Wood pellets (4 mm members, 1107-1337 kg/m^3 during the density adjustment): 19-18 %."""


def live_config(material: str) -> LiftingCylinderConfig:
    """The static scene of the live calibration of ``material`` (Table 5.1 name): the reference's
    100 mm cylinder and lift speed, no cohesion with the walls, read as the reference reads it
    (Fig. 5.12: the heap's silhouette).

    Plastic granulate (session 6): two heaps of a 120 mm bed (~1190 particles each, nearer the
    reference's 3021 than session 3's three heaps of a 60 mm bed), read by the outline a camera
    sees from 16 sides (dem.measure.static_angle_outline). On the same fills the old reading (the
    outermost particle centre per layer on four sides, three 560-particle heaps) scattered by 3.4
    deg sd between fills, with single heaps reading 42-44 deg among 25-30 (the floor layer's
    random spread in the lowest layer); the new one by ~0.5 (docs/calibration.md, S6). Its
    particle density is still adjusted in the 60 mm bed (``density_fill_height_m``): the material
    of sessions 3-5. Wood pellets: the old reading, two heaps of the 60 mm bed. Wet sand
    (particles down to 1 mm, 4x as many per volume): a 60 mm cylinder with a 40 mm bed, two heaps,
    the surface fit (session 2's scene)."""
    dt = LIVE_DT_S.get(material, 5e-5)
    if material == "wet_sand":
        return LiftingCylinderConfig(diameter_m=0.06, fill_height_m=0.04, dt_s=dt, measure="surface",
                                     heaps=2, wall_cohesion=False)
    if material == "wood_pellets":  # a pellet bed has 4 spheres per pellet
        return LiftingCylinderConfig(dt_s=dt, measure="sides", heaps=2, wall_cohesion=False)
    return LiftingCylinderConfig(dt_s=dt, fill_height_m=0.12, measure="outline", directions=16, heaps=2,
                                 wall_cohesion=False, density_fill_height_m=0.06)  # the material of S3-S5
