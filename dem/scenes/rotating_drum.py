"""The rotating-drum test of the dynamic angle of repose (reference 5.4.1, Fig. 5.11).

A painted drum (210 mm diameter, 10 rpm, axis y) with two end faces turning with it is filled
once and the settled bed cached as a checkpoint. Each evaluation restores it, sets the
calibration parameters, turns the drum until the flow is steady and measures the surface angle
at both end faces (dem.measure.dynamic_angle), averaged over a few snapshots.

The config's default drum is shorter than the reference's 275 mm (``length_m`` 60 mm, about six
particle diameters, the DEM FMU's default); the live calibration uses the full length
(``live_config``): in a short drum the end plates' friction holds up the whole bed. The end plates
have their own material type ('end_plate', painted unless ``face_cof``/``face_corf`` say otherwise).
SI units.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dem.bodies_clumps import bed_matches, checkpoint_interactions, fill_with_pellets, pellet_template
from dem.calibration_materials import POISSON, YOUNGS_PA, BulkMaterial, apply, materials
from dem.errors import DemError
from dem.insertion import random_in_box
from dem.measure import dynamic_angle, dynamic_angle_surface
from dem.scenes.lifting_cylinder import CACHE_DIR, FILL_PARAMS, cache_key, settle
from dem.simulation import Simulation


@dataclass(frozen=True)
class RotatingDrumConfig:
    """Geometry and run lengths (defaults: the reference's drum, shortened; see the module doc)."""

    diameter_m: float = 0.210
    length_m: float = 0.060
    rpm: float = 10.0
    fill_fraction: float = 0.3
    """Share of the drum's cross-section filled (by bed height before turning)."""
    dt_s: float = 5e-5
    spin_up_s: float = 1.5
    """Turning before the first snapshot (a quarter turn at 10 rpm)."""
    snapshots: int = 5
    snapshot_every_s: float = 0.2
    seed: int = 0
    measure: str = "faces"
    """'faces': Fig. 5.13's surface line at each end face (dem.measure.dynamic_angle); 'surface':
    one line through the whole free surface (dynamic_angle_surface, less scatter); 'middle': the
    end-face reading applied to a slab in the middle of the drum (the bulk, away from the faces)."""
    face_cof: float = -1.0
    """COF between particles and the end plates; negative: the painted drum's (Table 5.1)."""
    face_corf: float = -1.0
    """CORF between particles and the end plates; negative: the calibrated one (as every wall)."""
    bed_only: bool = False
    """Read the surface as the top of the contiguous bed (not the highest particle): a cohesive bed
    coats the drum's upper wall (dem.measure.dynamic_angle's ``bed_only``)."""
    wall_cohesion: bool = True
    """Cohesion also between particles and walls (False: the material's own only; see
    dem.calibration_materials.apply)."""
    others_every: int = 1
    """The readings other than ``measure`` are taken at every this many snapshots (they are kept for
    comparison only; each costs 10-20 ms, and a live drum takes 200 snapshots)."""


EVAL_ONLY = ("measure", "bed_only", "wall_cohesion", "face_cof", "face_corf", "others_every")
"""Config fields that do not change the filled state (left out of the fill's cache key)."""


def _fill_height(radius: float, fraction: float) -> float:
    """Height h of a circular segment of the given area fraction (bisection)."""
    lo, hi = 0.0, 2 * radius
    for _ in range(60):
        h = 0.5 * (lo + hi)
        d = radius - h
        area = radius**2 * math.acos(d / radius) - d * math.sqrt(max(radius**2 - d * d, 0.0))
        lo, hi = (h, hi) if area < fraction * math.pi * radius**2 else (lo, h)
    return 0.5 * (lo + hi)


class RotatingDrum:
    """The dynamic scene of one bulk material; ``evaluate(params)`` returns the dynamic angle (deg)."""

    def __init__(self, bulk: BulkMaterial, cfg: RotatingDrumConfig | None = None,
                 cache_dir: Path = CACHE_DIR):
        self.bulk, self.cfg = bulk, cfg or RotatingDrumConfig()
        self.path = Path(cache_dir) / f"{cache_key('rotating_drum', bulk, self.cfg, EVAL_ONLY)}.npz"
        self.n_particles = 0
        self.last_radius = np.zeros(0)

    def _walls(self) -> Simulation:
        c = self.cfg
        rad, half = 0.5 * c.diameter_m, 0.5 * c.length_m
        m = materials(self.bulk, FILL_PARAMS)
        m.add_type("end_plate", YOUNGS_PA, POISSON, 7800.0)  # painted until evaluate sets its pair
        m.set_pair("particle", "end_plate", *m.pair(m.index("particle"), m.index("painted")))
        sim = Simulation(c.dt_s, m, parallel=False)
        sim.add_cylinder((0, 0, 0), (0, 1, 0), rad, "painted", inside=True, axial_range_m=(-half, half),
                         name="drum")
        sim.add_plane((0, -half, 0), (0, 1, 0), "end_plate", name="face_lo")
        sim.add_plane((0, half, 0), (0, -1, 0), "end_plate", name="face_hi")
        return sim

    def _apply(self, sim: Simulation, params: dict[str, float]) -> None:
        """The calibration state on the bed and the walls; the end plates per the config."""
        c, m = self.cfg, sim.materials
        apply(sim, self.bulk, params, c.wall_cohesion)
        cof = self.bulk.cof_painted if c.face_cof < 0 else c.face_cof
        corf = float(params["corf"]) if c.face_corf < 0 else c.face_corf
        coh = float(params["cohesion_j_m3"]) if c.wall_cohesion else 0.0
        m.set_pair("particle", "end_plate", cof, float(params["cor"]), corf, coh)

    def fill(self) -> Simulation:
        """Fill and settle once (or load the cached checkpoint)."""
        sim = Simulation.load(self.path, interactions=checkpoint_interactions(self.path)) \
            if self.path.exists() else None
        if sim is not None and "end_plate" not in [t.name for t in sim.materials.types]:
            sim = None  # filled before the end plates had their own type: fill again (same physics)
        if sim is not None and not bed_matches(sim, self.bulk.shape):
            sim = None  # a bed of spheres cached before multi-sphere materials were clumps: fill again
        if sim is None:
            c, b = self.cfg, self.bulk
            sim = self._walls()
            rad, half = 0.5 * c.diameter_m, 0.5 * c.length_m
            h = _fill_height(rad, c.fill_fraction)
            vol = c.fill_fraction * math.pi * rad**2 * c.length_m
            if b.shape == "multi-sphere":  # wood pellets: four-sphere clumps, inserted loosely (taller)
                n = int(0.55 * vol * b.density / pellet_template(b.radius_max_m, b.density).mass_kg)
                fill_with_pellets(sim, b.radius_max_m, b.density, (-rad, -half, -rad),
                                  (rad, half, -rad + 4 * h), c.seed,
                                  lambda xm, r: (np.hypot(xm[:, 0], xm[:, 2]) < rad - r)
                                  & (np.abs(xm[:, 1]) < half - r), n)
            else:
                rng = np.random.default_rng(c.seed)
                n = int(0.62 * vol / (4 / 3 * math.pi * (0.5 * (b.radius_min_m + b.radius_max_m)) ** 3))
                radii = rng.uniform(b.radius_min_m, b.radius_max_m, 3 * n)
                lo = (-rad + b.radius_max_m, -half + b.radius_max_m, -rad + b.radius_max_m)
                hi = (rad - b.radius_max_m, half - b.radius_max_m, -rad + 2.5 * h)
                x, r = random_in_box(lo, hi, radii, seed=c.seed)
                inside = np.hypot(x[:, 0], x[:, 2]) < rad - r
                sim.add_particles(x[inside][:n], r[inside][:n], "particle")
            settle(sim, 1.0)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sim.save(self.path)
            sim = Simulation.load(self.path, interactions=checkpoint_interactions(self.path))  # every
            # evaluation starts from the same restored state
        self.n_particles = sim.state.n
        return sim

    def evaluate(self, params: dict[str, float]) -> float:
        """Dynamic angle of repose (deg), the mean over the snapshots; 0.0 if none could be measured."""
        return self.evaluate_detail(params)[self.cfg.measure]

    def evaluate_detail(self, params: dict[str, float]) -> dict:
        """Both measurements, each the mean over the snapshots (0.0 if none), and the per-snapshot
        values: {'faces': deg, 'surface': deg, 'faces_snapshots': [...], 'surface_snapshots': [...]}."""
        c = self.cfg
        if c.measure not in ("faces", "surface", "middle"):
            raise DemError(f"RotatingDrumConfig.measure='{c.measure}': use 'faces', 'surface' or 'middle'")
        snaps: dict[str, list[float]] = {"faces": [], "surface": [], "middle": []}
        fits = {"faces": (dynamic_angle, c.length_m), "surface": (dynamic_angle_surface, c.length_m),
                "middle": (dynamic_angle, 0.0)}  # length 0: both 'faces' at the drum's middle
        if c.others_every < 1:
            raise DemError(f"RotatingDrumConfig.others_every={c.others_every}: need at least 1")
        for i, x in enumerate(self.snapshots(params, c.spin_up_s, c.snapshot_every_s, c.snapshots)):
            for name, (fit, length) in fits.items():
                if name != c.measure and (i + 1) % c.others_every:
                    continue
                with contextlib.suppress(DemError):  # a snapshot without a readable surface is skipped
                    snaps[name].append(fit(x, self.last_radius, (0.0, 0.0, 0.0), 0.5 * c.diameter_m, length,
                                           bed_only=c.bed_only).angle_deg)
        out: dict = {k: (float(np.mean(v)) if v else 0.0) for k, v in snaps.items()}
        return {**out, **{f"{k}_snapshots": v for k, v in snaps.items()},
                "n_particles": float(len(self.last_radius))}

    def snapshots(self, params: dict[str, float], spin_up_s: float, every_s: float, count: int):
        """Restore the fill, set ``params``, turn the drum for ``spin_up_s``, then yield the particle
        positions (m, a copy) ``count`` times, ``every_s`` apart; radii in ``self.last_radius``."""
        sim = self.fill()
        self._apply(sim, params)
        om = self.cfg.rpm * 2 * math.pi / 60.0
        walls = {g.name: g for g in sim.geometries}
        walls["drum"].omega = om
        walls["face_lo"].omega = om  # the face's normal is +y: the same sense as the drum
        walls["face_hi"].omega = -om  # normal -y
        self.last_radius = sim.state.radius.copy()
        sim.run(spin_up_s)
        for _ in range(count):
            sim.run(every_s)
            yield sim.state.x.copy()


def live_config(material: str) -> RotatingDrumConfig:
    """The drum of the live calibration of ``material``: the surface read at both end faces as the
    top of the contiguous bed, no cohesion with the walls (cohesive beds coat them).

    Plastic granulate and wood pellets: the reference's drum (5.4.1: 210 mm, 275 mm long) with
    the reference's particle count (Table 5.3: 2347; fill fraction 0.157 gives 2349) and end
    plates of the drum's painted surface (Table 5.1 measures no other drum material): a 60 mm drum
    read its end faces' friction all over (docs/calibration.md, section 2b). Plastic granulate
    (session 6): 200 snapshots 0.02 s apart over 4 s after the 1.5 s spin-up (a snapshot's reading
    scatters by ~2 deg and forgets itself in ~0.1 s: the mean of 4 s scatters by ~0.4 deg between
    fills, the session-3 mean of ten snapshots over 1 s by up to ~1; docs/calibration.md, S6);
    wood pellets: ten snapshots 0.1 s apart. Wet sand (particles down to 1 mm) in a 150 mm drum
    30 mm long, ten snapshots (a full drum is ~20x its particles)."""
    from dem.scenes.lifting_cylinder import LIVE_DT_S

    dt = LIVE_DT_S.get(material, 5e-5)
    if material == "wet_sand":
        return RotatingDrumConfig(diameter_m=0.15, length_m=0.03, dt_s=dt, snapshots=10, snapshot_every_s=0.1,
                                  bed_only=True, wall_cohesion=False)
    if material == "wood_pellets":
        return RotatingDrumConfig(length_m=0.275, fill_fraction=0.157, dt_s=dt, snapshots=10,
                                  snapshot_every_s=0.1, bed_only=True, wall_cohesion=False)
    return RotatingDrumConfig(length_m=0.275, fill_fraction=0.157, dt_s=dt, snapshots=200,
                              snapshot_every_s=0.02, bed_only=True, wall_cohesion=False, others_every=5)
