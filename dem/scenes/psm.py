"""The PSM digital twin (reference 4.2): a bonded film, parcels and end-effectors.

Coordinates (4.4.1): X along the machine from its front (m), Y across from the middle, Z up
from the ground floor. The film is one layer of bonded spheres on a square lattice; its outer
particles in X (the first and last column) are frozen, its Y ends are open (4.2.3), so a
section of width ``film_width_m`` of the 2000 mm film is simulated. Initialisation (4.2.3):
the lattice is generated longer than the span, its edges are moved together without gravity,
frozen, and the film settles under gravity; the result (with the parcel settled on it) is
computed once and cached as a checkpoint keyed by the parameters.

Coarse films keep the behaviour: the film's areal mass is that of the 1 mm PVC film and the
bond radius stays the reference's 2.5 mm, and the bond moduli are scaled by d / d_ref, so the
membrane's stretch stiffness per width (Y pi r_b^2 / d) and bending stiffness per width
(Y pi r_b^4 / (4 d)) are those of the reference's 5 mm film whatever the sphere size d.

Defaults (4.4.4; the margin: ``python -m dem.scenes.psm_margin``): the full 3.5 m span, a
0.8 m wide section (16 rows: on a 0.4 m section the parcel rolls off sideways), 50 mm spheres,
edges frozen at 1.70 m, 2 % slack, the effector parked at x = 0.15 m, dt = 1e-4 s. Why these:
with the bonds of Table 4.3 the film (1571 N/m stretch stiffness per width, 13.7 N/m^2 weight)
sags ~0.5 m under its own weight whatever the slack, and the parcel only moves where the film's
slope in front of the wave exceeds the parcel-film friction angle (atan 0.6 = 31 deg; Fig. 4.7).
That needs slack (a taut, pre-stretched film lifts the parcel onto the crest and the wave slides
under it) and the crest well above the film ahead at the end of the travel: the effector's top
reaches 2.116 m (eq 4.18 + 0.1 m semi-axis), so the edges sit ~0.4 m lower. The film then hangs
below the parked effector's top (1.566 m) in the middle of the span, so the effector parks near
the front edge, where the film is still above it (the reference parks at 0.6 m on a film that
"is kept at a distinct height above the actuator-unit": its real PVC film does not stretch).

Scene API for the DEM FMU: ``PsmScene.build(params)``, ``set_effector_pose(i, position,
velocity)``, ``advance(dt)``, ``parcel_pose()``, ``parcel_velocity()``, ``save_state()`` /
``load_state(bytes)``.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from dem.bodies import RigidBodies, RoundedBox
from dem.contact.bonds import BondModel, BondSet
from dem.errors import DemError
from dem.kernels.bonds_psm import SKIN_M, mesh_half_extents, mesh_planes, place_meshes
from dem.kernels.psm_stepper import psm_forces, psm_run, refresh_candidates
from dem.materials import TABLE_4_2, Materials
from dem.scenes.effector import EffectorShape, load_convex_stl, write_effector_stl
from dem.scenes.psm_threads import StepperChoice, team_work

SCENE_VERSION = 6  # bump when the initialisation changes: it keys the cache
REFERENCE_DIAMETER_M = 5e-3  # Table 4.3
FILM, PARCEL, EFFECTOR = 0, 1, 2  # material types
GRAVITY = (0.0, 0.0, -9.81)


@dataclass(frozen=True)
class PsmParams:
    """Everything that defines a PSM scene; all of it keys the initialisation cache."""

    film_length_m: float = 3.5
    """Span in X between the frozen edges (4.4.1: 3500 mm)."""
    film_width_m: float = 0.8
    """Simulated section in Y (the real film is 2.0 m wide; the Y ends are open)."""
    particle_diameter_m: float = 0.05
    """Film sphere diameter d (the reference: 5 mm); also the lattice spacing."""
    film_areal_density_kg_m2: float = 1.4
    """Mass per film area: 1 mm PVC (4.2.3)."""
    film_edge_height_m: float = 1.70
    """Z of the frozen edges (m)."""
    slack_fraction: float = 0.02
    """How much longer the lattice is than the span before the edges are moved together."""
    bond_youngs_modulus_pa: float = 4e5
    """Table 4.3 (at d = 5 mm; scaled by d / 5 mm)."""
    bond_shear_modulus_pa: float = 1e5
    """Table 4.3 (at d = 5 mm; scaled by d / 5 mm)."""
    bond_radius_m: float = 2.5e-3
    """Table 4.3: bond diameter 5 mm."""
    bond_damping: float = 0.5
    """Local bond damping beta_b (eqs 3.49-3.52)."""
    parcel_size_m: tuple[float, float, float] = (0.4, 0.2, 0.1)
    """Parcel edges along X, Y, Z (4.2.2: 200 x 400 x 100 mm; long side along X)."""
    parcel_mass_kg: float = 0.7
    parcel_x_m: float = 1.3
    """Initial parcel centre in X (m)."""
    parcel_y_m: float = 0.0
    """Initial parcel centre in Y (m): off the middle to test that the transport does not rely on symmetry."""
    parcel_rounding_m: float = 0.01
    effector_x_m: tuple[float, ...] = (0.15,)
    """Start X of each effector (one or two), at stroke 0 (the scripted wave's start). Near the
    front edge the sagging film hangs clear above the effector's top; further in it rests on it."""
    effector_z_m: float = 1.466
    """Start Z of the effectors' reference point: stroke 0, no tilt (eq 4.18: 150 + 966 + 350 mm)."""
    effector: EffectorShape = field(default_factory=EffectorShape)
    """The ellipsoid written as the effector's STL (when ``effector_stl`` is empty)."""
    effector_stl: str = ""
    """An STL file of a convex effector (mm, origin at its reference point) instead of the ellipsoid."""
    film_effector_cof: float = 0.5
    """Film-effector COF across the travel direction: the wheels are free-wheeling and auto-aligning
    (4.1), so along X they roll (no friction, ``wheel_sphere_forces``) and across it their rubber
    grips the film (without that grip the film strip slides sideways off the effector's crest)."""
    dt_s: float = 1e-4
    """Time step (s); the reference used 5e-5 s with 5 mm spheres."""
    settle_time_s: float = 3.0
    """Settling of the film under gravity (and again with the parcel on it), s."""
    init_damping_per_s: float = 10.0
    """Viscous damping used during the initialisation only (1/s)."""

    def check(self) -> None:
        """Raise one DemError listing every bad field."""
        p = []
        for name in ("film_length_m", "film_width_m", "particle_diameter_m", "film_areal_density_kg_m2",
                     "bond_youngs_modulus_pa", "bond_shear_modulus_pa", "bond_radius_m", "parcel_mass_kg",
                     "dt_s"):
            if not getattr(self, name) > 0:
                p.append(f"{name}={getattr(self, name)} must be > 0")
        if self.particle_diameter_m > 0 and self.film_width_m < self.particle_diameter_m:
            p.append(f"film_width_m={self.film_width_m} must hold at least one sphere "
                     f"(particle_diameter_m={self.particle_diameter_m})")
        if not 1 <= len(self.effector_x_m) <= 2:
            p.append(f"effector_x_m={self.effector_x_m}: one or two effectors")
        if not -0.2 < self.slack_fraction < 0.2:
            p.append(f"slack_fraction={self.slack_fraction} must be in (-0.2, 0.2) (< 0: pre-stretched)")
        if not 0 < self.parcel_x_m < self.film_length_m:
            p.append(f"parcel_x_m={self.parcel_x_m} must lie on the film (0, {self.film_length_m})")
        if not abs(self.parcel_y_m) < 0.5 * self.film_width_m:
            p.append(f"parcel_y_m={self.parcel_y_m} must lie on the film (|y| < {0.5 * self.film_width_m})")
        try:
            RoundedBox(self.parcel_size_m, max(self.parcel_mass_kg, 1e-9), self.parcel_rounding_m).check(
                "PsmParams.parcel")
        except DemError as exc:
            p.append(str(exc))
        if p:
            raise DemError("PsmParams: " + "; ".join(p))

    def key(self) -> str:
        blob = json.dumps({"v": SCENE_VERSION, **asdict(self)}, sort_keys=True, default=list)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def bond_model(self) -> BondModel:
        scale = self.particle_diameter_m / REFERENCE_DIAMETER_M
        return BondModel(radius_m=self.bond_radius_m, youngs_modulus_pa=self.bond_youngs_modulus_pa * scale,
                         shear_modulus_pa=self.bond_shear_modulus_pa * scale, damping=self.bond_damping)


def psm_materials(p: PsmParams) -> Materials:
    """Table 4.2: Y = 5e6 Pa, nu = 0.3, e = 0.055; COF and CORF per pair (film density: areal mass)."""
    t = TABLE_4_2
    m = Materials(default_cof=0.5, default_cor=t["cor"], default_corf=0.0)
    d = p.particle_diameter_m
    rho = p.film_areal_density_kg_m2 * d * d / (math.pi / 6 * d**3)
    m.add_type("film", t["youngs_modulus_pa"], t["poisson_ratio"], rho)
    m.add_type("parcel", t["youngs_modulus_pa"], t["poisson_ratio"], 1000.0)
    m.add_type("effector", t["youngs_modulus_pa"], t["poisson_ratio"], 1000.0)
    for (a, b), cof in t["cof"].items():
        m.set_pair(a, b, cof=cof, corf=t["corf"][(a, b)])
    m.set_pair("film", "effector", cof=p.film_effector_cof, corf=0.0)
    return m


def cache_dir() -> Path:
    """Where initialised scenes are kept: $DEM_COSIM_CACHE or ~/.cache/dem-cosim, then psm/."""
    return Path(os.environ.get("DEM_COSIM_CACHE", Path.home() / ".cache" / "dem-cosim")) / "psm"


def effector_stl_path(p: PsmParams) -> Path:
    """The effector's STL: ``p.effector_stl``, or the ellipsoid written once into the cache."""
    if p.effector_stl:
        return Path(p.effector_stl)
    e = p.effector
    path = cache_dir() / "effector_{:.0f}x{:.0f}x{:.0f}mm_{}x{}_sym.stl".format(
        *(1000 * a for a in e.semi_axes_m), e.n_longitude, e.n_latitude)
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        write_effector_stl(tmp, e)
        tmp.replace(path)
    return path


class PsmScene:
    """A running PSM twin. Build with ``PsmScene.build(params)``.

    ``threads``: 1 or 2 threads for the stepper, or None to time both now and then and keep the
    faster (dem.scenes.psm_threads); the results are bitwise equal either way.
    """

    def __init__(self, params: PsmParams, threads: int | None = None):
        params.check()
        self.params = p = params
        self.materials = psm_materials(p)
        self.table = np.ascontiguousarray(self.materials.pair_table())
        self._init_film(p)
        n = len(self.x)
        self.bonds = BondSet.between_neighbours(self.x, self.radius, p.bond_model(), cutoff_factor=1.01,
                                                max_bonds=4)
        self._work: tuple = ()
        self.stepper = StepperChoice(threads)
        self.parcels = RigidBodies()
        self.phist = np.zeros((0, n, 6))
        self._init_effectors(p)
        self.counts = np.zeros(3, np.int64)  # bonds broken, parcel contacts, effector contacts
        self.pcand = np.zeros((0, n), np.int32)  # film spheres near each parcel / effector
        self.pncand = np.zeros(0, np.int64)
        self.mcand = np.zeros((0, n), np.int32)
        self.mncand = np.zeros(0, np.int64)
        self.time = 0.0
        self.damping_per_s = 0.0
        self.gravity = np.array(GRAVITY)
        self._steps_carry = 0.0

    def _init_film(self, p: PsmParams) -> None:
        """The film's spheres on a lattice with the parameter's slack, outer columns frozen."""
        d = p.particle_diameter_m
        lattice_m = p.film_length_m * (1 + p.slack_fraction)
        nx = int(round(lattice_m / d)) + 1
        ny = max(1, int(round(p.film_width_m / d)))
        self.shape = (nx, ny)
        # spacing along X within 0.6 % of d, so that the slack (or pre-stretch) is exactly the
        # parameter's and not rounded to a whole sphere (at d = 40 mm one sphere is 1.1 % of 3.5 m)
        self.spacing_m = lattice_m / (nx - 1)
        gx = np.arange(nx) * self.spacing_m
        gx += 0.5 * (p.film_length_m - gx[-1])  # centred; the edges move to 0 and L
        gy = (np.arange(ny) - 0.5 * (ny - 1)) * d
        X, Y = np.meshgrid(gx, gy, indexing="ij")
        n = nx * ny
        self.x = np.zeros((n, 3))
        self.x[:, 0], self.x[:, 1] = X.ravel(), Y.ravel()
        # a slight downward bow so that the compressed film buckles down, not up
        bow = np.sin(np.pi * np.clip(self.x[:, 0] / p.film_length_m, 0, 1))
        self.x[:, 2] = p.film_edge_height_m - 1e-3 * bow
        self.radius = np.full(n, 0.5 * d)
        self.mass = np.full(n, p.film_areal_density_kg_m2 * self.spacing_m * d)
        self.inertia = 0.4 * self.mass * self.radius**2
        self.mtype = np.full(n, FILM, np.int32)
        self.flags = np.zeros(n, np.uint8)
        col = np.repeat(np.arange(nx), ny)
        self.flags[(col == 0) | (col == nx - 1)] = 1  # outer particles in X frozen (4.2.3)
        self.v = np.zeros((n, 3))
        self.omega = np.zeros((n, 3))
        self.force = np.zeros((n, 3))
        self.torque = np.zeros((n, 3))

    def _init_effectors(self, p: PsmParams) -> None:
        """The end-effectors (a convex STL body each), parked at their x, and their contact caches."""
        self.body_tri, self.body_normal = load_convex_stl(effector_stl_path(p), scale=1e-3)
        m, n = len(p.effector_x_m), len(self.x)
        self.mpos = np.array([[ex, 0.0, p.effector_z_m] for ex in p.effector_x_m])
        self.mvel = np.zeros((m, 3))
        self.mangle = np.zeros(m)
        self.mspin = np.zeros((m, 3))
        self.mbound = np.full(m, float(np.abs(self.body_tri).max()))
        self.mmtype = np.full(m, EFFECTOR, np.int32)
        # body-frame geometry for the contact kernel, and per sphere the plane that last separated
        # it from each effector or was farthest (caches: they change no result)
        self.body_planes = mesh_planes(self.body_tri, self.body_normal, float(self.radius.max()))
        self.body_half = mesh_half_extents(self.body_tri)
        self.mface = np.zeros((m, n), np.int32)
        self.mseen = np.zeros((m, n, 4))  # centre at the last full search, and the plane's lead
        self.tri = np.zeros((m, *self.body_tri.shape))
        self.fnormal = np.zeros((m, *self.body_normal.shape))
        self.mforce = np.zeros((m, 3))
        self.mhist = np.zeros((m, n, 6))

    # -- building -------------------------------------------------------------------------
    @classmethod
    def build(cls, params: PsmParams | None = None, use_cache: bool = True,
              progress: bool = False) -> PsmScene:
        """The initialised scene (film settled, parcel settled on it), from the cache if present."""
        params = params or PsmParams()
        scene = cls(params)
        path = cache_dir() / f"{params.key()}.npz"
        if use_cache and path.is_file():
            try:
                scene.load_state(path.read_bytes())
                return scene
            except (DemError, KeyError, ValueError, OSError):
                pass  # stale or broken cache: recompute below
        scene.initialise(progress=progress)
        if use_cache:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(f".{os.getpid()}.tmp")
            tmp.write_bytes(scene.save_state())
            tmp.replace(path)
        return scene

    def initialise(self, progress: bool = False) -> None:
        """4.2.3: edges moved together without gravity, frozen, settled under gravity; then the
        parcel is placed on the film and settles. Effectors wait 1 m lower until then."""
        p = self.params
        home = self.mpos.copy()
        self.mpos[:, 2] -= 1.0
        self.damping_per_s = p.init_damping_per_s
        frozen = self.flags == 1
        shift = 0.5 * ((self.shape[0] - 1) * self.spacing_m - p.film_length_m)
        t_move = 0.5
        left = frozen & (self.x[:, 0] < 0.5 * p.film_length_m)
        self.v[left, 0] = shift / t_move
        self.v[frozen & ~left, 0] = -shift / t_move
        self.gravity = np.zeros(3)
        self._run_chunked(t_move, progress, "edges moving together")
        self.v[frozen] = 0.0
        self.x[left, 0] = 0.0
        self.x[frozen & ~left, 0] = p.film_length_m
        self.gravity = np.array(GRAVITY)
        self._run_chunked(p.settle_time_s, progress, "film settling")
        self.add_parcel(RoundedBox(p.parcel_size_m, p.parcel_mass_kg, p.parcel_rounding_m), p.parcel_x_m,
                        p.parcel_y_m)
        # the effectors rise to their lowest stroke while the parcel settles: a film that a
        # heavy parcel pulls down then comes to rest on them instead of being placed inside them
        rise_s = 2.0
        self.mvel[:, 2] = 1.0 / rise_s
        self._run_chunked(rise_s, progress, "effectors rising")
        self.mpos[:] = home
        self.mvel[:] = 0.0
        self._run_chunked(p.settle_time_s, progress, "parcel settling")
        self.v[:] = 0.0
        self.omega[:] = 0.0
        self.parcels.vel[:] = 0.0
        self.parcels.ang_mom[:] = 0.0
        self.parcels.refresh_omega()
        self.damping_per_s = 0.0
        self.time = 0.0
        self.counts[:] = 0
        self.prime()

    def _run_chunked(self, seconds: float, progress: bool, what: str) -> None:
        steps = int(round(seconds / self.params.dt_s))
        chunk = 2000
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=steps, desc=what, unit="step")
        self.prime()
        done = 0
        while done < steps:
            k = min(chunk, steps - done)
            self.stepper.run(k, psm_run, self._packed())
            done += k
            if bar is not None:
                bar.update(k)
        if bar is not None:
            bar.close()

    def add_parcel(self, shape: RoundedBox, x_m: float, y_m: float = 0.0, gap_m: float = 2e-3) -> int:
        """Drop a parcel onto the film at (x, y): just above the film's highest sphere under it."""
        half = 0.5 * np.asarray(shape.size_m)
        under = (np.abs(self.x[:, 0] - x_m) < half[0] + self.radius) & (np.abs(self.x[:, 1] - y_m) < half[1])
        if not under.any():
            raise DemError(f"add_parcel: no film under x={x_m} m, y={y_m} m (film "
                           f"{self.params.film_length_m} x {self.params.film_width_m} m)")
        z = float((self.x[under, 2] + self.radius[under]).max()) + half[2] + gap_m
        b = self.parcels.add_rounded_box(shape, np.array([x_m, y_m, z]), PARCEL)
        self.phist = np.zeros((len(self.parcels), len(self.x), 6))
        return b

    # -- stepping ---------------------------------------------------------------------------
    def _packed(self) -> tuple:
        f = (self.x, self.v, self.omega, self.radius, self.mass, self.inertia, self.mtype, self.flags,
             self.force, self.torque)
        bs = self.bonds
        b = (bs.pairs, bs.rest, bs.coefficients(self.mass, self.inertia), bs.hist, bs.broken, bs.params)
        pb = self.parcels
        n = len(self.x)
        fresh_lists = False
        if self.pcand.shape != (len(pb), n):
            self.pcand = np.zeros((len(pb), n), np.int32)
            self.pncand = np.zeros(len(pb), np.int64)
            fresh_lists = True
        if self.mcand.shape != (len(self.mpos), n):
            self.mcand = np.zeros((len(self.mpos), n), np.int32)
            self.mncand = np.zeros(len(self.mpos), np.int64)
            fresh_lists = True
        p = (pb.pos, pb.quat, pb.vel, pb.ang_mom, pb.omega, pb.mass, pb.inertia, pb.core, pb.rounding,
             pb.bound, pb.mtype, pb.fixed, pb.force, pb.torque, self.phist, self.pcand, self.pncand)
        if self.mface.shape != (len(self.mpos), n):
            self.mface = np.zeros((len(self.mpos), n), np.int32)
            self.mseen = np.zeros((len(self.mpos), n, 4))
        body = (self.body_tri, self.body_normal, self.body_planes, self.body_half, self.mface, self.mseen)
        e = (body, self.mpos, self.mvel, self.mangle, self.mspin, self.mbound, self.mmtype, self.tri,
             self.fnormal, self.mforce, self.mhist, self.mcand, self.mncand)
        return (f, b, p, e, self.table, self.gravity, self.damping_per_s, self.params.dt_s, self.counts,
                self._work_tuple(stale=fresh_lists))

    def _work_tuple(self, stale: bool) -> tuple:
        """The stepper's work arrays; the bond history lives in layer 0 of a (2, nb, 9) array whose
        layer 1 holds the thread team's copies (psm_stepper). ``stale``: the candidate lists were
        replaced, so the contact buffer is cleared."""
        bs = self.bonds
        if not self._work or bs.hist.base is not self._work[2] or len(self._work[0]) != len(self.x):
            hist2 = np.zeros((2, *bs.hist.shape))
            hist2[0] = bs.hist
            bs.hist = hist2[0]
            self._work = team_work(self.shape[1], bs.pairs, hist2, self.mass, self.inertia, self.flags,
                                   self.stepper.split)
        elif self.stepper.balance(self._work[10], self.shape[0]):
            self._work = team_work(self.shape[1], bs.pairs, self._work[2], self.mass, self.inertia,
                                   self.flags, self.stepper.split)
        elif stale:
            self._work[0][:] = 0.0
            self._work[1][:] = 0.0
        moving = (self.flags & 1) == 0  # the flags may have been loaded or set since
        self._work[11][:] = np.where(moving, 1.0 / self.mass, 0.0)
        self._work[12][:] = np.where(moving, 1.0 / self.inertia, 0.0)
        return self._work

    def prime(self) -> None:
        """Forces of the current state (after building, loading or moving things by hand)."""
        f, b, p, e, table, g, damp, dt, counts, w = self._packed()
        place_meshes(self.body_tri, self.body_normal, self.mpos, self.mangle, self.tri, self.fnormal)
        refresh_candidates(f, p, e, SKIN_M, w)
        psm_forces(f, b, p, e, table, g, damp, 0.0, counts, w)

    def set_effector_pose(self, i: int, position: tuple[float, float, float],
                          velocity: tuple[float, float, float] = (0.0, 0.0, 0.0), tilt_rad: float = 0.0,
                          tilt_rate_rad_s: float = 0.0) -> None:
        """Place effector i (m) and set the velocity (m/s) and tilt rate it keeps during ``advance``."""
        if not 0 <= i < len(self.mpos):
            raise DemError(f"set_effector_pose: effector {i} does not exist (the scene has {len(self.mpos)})")
        pos = np.asarray(position, dtype=np.float64)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise DemError(f"set_effector_pose: position {position} must be three finite numbers (m)")
        self.mpos[i] = pos
        self.mvel[i] = velocity
        self.mangle[i] = tilt_rad
        self.mspin[i] = (tilt_rate_rad_s, 0.0, 0.0)
        place_meshes(self.body_tri, self.body_normal, self.mpos, self.mangle, self.tri, self.fnormal)

    def advance(self, dt_s: float) -> None:
        """Advance the scene by dt_s (s), a whole number of time steps (remainders carry over)."""
        steps_f = dt_s / self.params.dt_s + self._steps_carry
        steps = int(math.floor(steps_f + 1e-9))
        self._steps_carry = steps_f - steps
        if steps > 0:
            self.stepper.run(steps, psm_run, self._packed())
            self.time += steps * self.params.dt_s
            if not (np.isfinite(self.x).all() and np.isfinite(self.parcels.pos).all()):
                raise DemError(f"PsmScene.advance: the state became non-finite by t = {self.time:.4f} s "
                               f"(dt_s = {self.params.dt_s} s); lower dt_s, or move the effectors in "
                               "steps instead of placing them deep inside the film")

    # -- observing --------------------------------------------------------------------------
    def parcel_pose(self, b: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(position (3,) m, orientation quaternion (w, x, y, z)) of parcel b."""
        return self.parcels.pos[b].copy(), self.parcels.quat[b].copy()

    def parcel_velocity(self, b: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(velocity (3,) m/s, angular velocity (3,) rad/s) of parcel b."""
        return self.parcels.vel[b].copy(), self.parcels.omega[b].copy()

    def effector_force(self, i: int = 0) -> np.ndarray:
        """Total contact force of the film on effector i (N)."""
        return self.mforce[i].copy()

    def film_height_at(self, x_m: float) -> float:
        """Mean Z (m) of the film spheres in the lattice column nearest to x."""
        col = np.abs(self.x[:, 0] - x_m) < 0.5 * self.params.particle_diameter_m + 1e-12
        if not col.any():
            col = np.abs(self.x[:, 0] - x_m) == np.abs(self.x[:, 0] - x_m).min()
        return float(self.x[col, 2].mean())

    @property
    def n_film(self) -> int:
        return len(self.x)

    # -- checkpoints ------------------------------------------------------------------------
    _FILM = ("x", "v", "omega", "force", "torque", "flags", "phist", "mpos", "mvel", "mangle", "mspin",
             "mforce", "mhist", "counts", "gravity")

    def save_state(self) -> bytes:
        """The whole dynamic state as .npz bytes (continues bitwise after ``load_state``)."""
        arrays = {name: getattr(self, name) for name in self._FILM}
        arrays.update({f"bond_{k}": v for k, v in self.bonds.state_dict().items()})
        arrays.update({f"parcel_{k}": v for k, v in self.parcels.state_dict().items()})
        arrays["scalars"] = np.array([self.time, self.damping_per_s, self._steps_carry])
        arrays["key"] = np.array(self.params.key())
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        return buf.getvalue()

    def load_state(self, blob: bytes) -> None:
        with np.load(io.BytesIO(blob)) as z:
            if str(z["key"]) != self.params.key():
                raise DemError("PsmScene.load_state: the state was saved by a scene with other parameters "
                               f"(key {z['key']} != {self.params.key()}); build a scene with those "
                               "parameters")
            for name in self._FILM:
                setattr(self, name, np.ascontiguousarray(z[name]))
            self.bonds.load_state_dict({k[5:]: z[k] for k in z.files if k.startswith("bond_")})
            self.parcels.load_state_dict({k[7:]: z[k] for k in z.files if k.startswith("parcel_")})
            self.time, self.damping_per_s, self._steps_carry = (float(s) for s in z["scalars"])
        place_meshes(self.body_tri, self.body_normal, self.mpos, self.mangle, self.tri, self.fnormal)
