"""The cheap proxy material of the pre-training table (reference 5.3.2) and its two scenes.

The reference notes that the proxy is free as long as it is simulated over the whole grid of
Table 5.2; what it must do is respond to the four parameters as a bulk material does. So the
proxy trades fidelity for speed:

* few, large, soft particles: spheres of 5-7 mm radius (polydisperse, so that the bed does not
  crystallise), E = 0.5 MPa (a tenth of Table 5.2's), which allows a ten-times larger time step
  (0.2 of the Rayleigh time, dem.timestep);
* ONE cached fill per scene, shared by every state, kept in memory: each state only simulates
  what depends on its parameters.

Static (a small lifting cylinder): from the cached settled fill, a short re-settle with the
state's parameters, a fast lift, a settle until the heap is at rest; dem.measure.static_angle.
Dynamic (the reference's 210 mm drum, shortened): from a cached bed already turning at 10 rpm
(with mid-grid parameters), a short run with the state's parameters so that the surface adapts,
then a few snapshots; dem.measure.dynamic_angle. SI units.
"""

from __future__ import annotations

import contextlib
import io
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from dem.errors import DemError
from dem.insertion import random_in_box
from dem.materials import Materials
from dem.measure import dynamic_angle, static_angle
from dem.simulation import Simulation
from dem.timestep import rayleigh_time

FILL_PARAMS = {"cof": 0.5, "cor": 0.5, "corf": 0.3, "cohesion_j_m3": 0.0}
"""Pair properties of the shared fills (mid-grid, no cohesion)."""
PARAM_KEYS = ("cof", "cor", "corf", "cohesion_j_m3")


@dataclass(frozen=True)
class ProxyMaterial:
    """Particles and walls of the proxy; radii m, density kg/m^3, E Pa."""

    radius_min_m: float = 5e-3
    radius_max_m: float = 7e-3
    density_kg_m3: float = 1000.0
    youngs_pa: float = 5e5
    poisson: float = 0.45
    cof_steel: float = 0.4
    cof_painted: float = 0.5
    dt_fraction: float = 0.2
    """Time step as a fraction of the smallest particle's Rayleigh time."""
    reference_youngs_pa: float = 5e6
    """Table 5.2's modulus, for which the grid's cohesion values are meant (see cohesion_scale)."""

    @property
    def cohesion_scale(self) -> float:
        """Factor on the grid's cohesion energy density: (E / E_ref)^(2/3).

        SJKR pulls a free contact in to the overlap where Hertz balances it, delta ~ (k_c / E*)^2,
        and the pull-off force there goes as k_c^3 / E*^2. Scaling k_c by (E / E_ref)^(2/3) keeps
        that force (the Bond number, cohesion over weight) of the stiff material, with overlaps
        below ~5 % of the radius; unscaled, the soft proxy's contacts would collapse above ~5e4 J/m^3.
        """
        return (self.youngs_pa / self.reference_youngs_pa) ** (2.0 / 3.0)

    @property
    def dt_s(self) -> float:
        return self.dt_fraction * rayleigh_time(self.radius_min_m, self.density_kg_m3, self.youngs_pa,
                                                self.poisson)

    def materials(self, params: dict[str, float]) -> Materials:
        """Types particle, steel (floor, cylinder), painted (drum) with the pair properties of one state."""
        m = Materials()
        m.add_type("particle", self.youngs_pa, self.poisson, self.density_kg_m3)
        m.add_type("steel", self.youngs_pa, self.poisson, 7800.0)
        m.add_type("painted", self.youngs_pa, self.poisson, 7800.0)
        self.apply(m, params)
        return m

    def apply(self, m: Materials, params: dict[str, float]) -> None:
        missing = [k for k in PARAM_KEYS if k not in params]
        if missing:
            raise DemError(f"proxy parameters {params}: missing {missing} (need {list(PARAM_KEYS)})")
        cof, cor, corf, coh = (float(params[k]) for k in PARAM_KEYS)
        coh *= self.cohesion_scale
        m.set_pair("particle", "particle", cof, cor, corf, coh)
        # walls do not stick: a cohesive tube carries the bed up with it, a cohesive drum turns a
        # cohesive bed round as a solid block (no surface to measure)
        m.set_pair("particle", "steel", self.cof_steel, cor, corf, 0.0)
        m.set_pair("particle", "painted", self.cof_painted, cor, corf, 0.0)


@dataclass(frozen=True)
class ProxyCylinderConfig:
    """The proxy's lifting cylinder (m, s)."""

    diameter_m: float = 0.10
    fill_height_m: float = 0.10
    lift_speed_m_s: float = 0.25
    lift_clearance_m: float = 0.01
    resettle_s: float = 0.05
    """With the state's parameters, before lifting (cohesive contacts form, frictionless beds sag)."""
    settle_max_s: float = 0.4
    rest_speed_m_s: float = 0.02
    seed: int = 0


@dataclass(frozen=True)
class ProxyDrumConfig:
    """The proxy's rotating drum (m, s, rpm)."""

    diameter_m: float = 0.21
    length_m: float = 0.06
    rpm: float = 10.0
    fill_fraction: float = 0.3
    prerun_s: float = 1.5
    """Turning with FILL_PARAMS when the cache is made (the bed every state starts from)."""
    adapt_s: float = 0.3
    """Turning with the state's parameters before the first snapshot."""
    snapshots: int = 3
    snapshot_every_s: float = 0.15
    seed: int = 0


def _settle(sim: Simulation, max_s: float, speed_m_s: float, chunk_s: float = 0.05) -> float:
    """Run until the fastest particle is slower than ``speed_m_s`` (or ``max_s``); returns time run."""
    t = 0.0
    while t < max_s - 1e-12:
        sim.run(chunk_s)
        t += chunk_s
        if float(np.max(np.linalg.norm(sim.state.v, axis=1))) < speed_m_s:
            break
    return t


def _snapshot(sim: Simulation) -> bytes:
    buf = io.BytesIO()
    sim.save(buf)
    return buf.getvalue()


class _CachedScene:
    """A scene whose parameter-independent start is simulated once and kept as checkpoint bytes."""

    kind = "scene"

    def __init__(self, material: ProxyMaterial, cfg, cache_dir: Path | None = None):
        self.material, self.cfg = material, cfg
        self.cache_dir = None if cache_dir is None else Path(cache_dir)
        self._start: bytes | None = None
        self.n_particles = 0

    @property
    def cache_path(self) -> Path | None:
        if self.cache_dir is None:
            return None
        import hashlib
        import json

        blob = json.dumps({"m": asdict(self.material), "c": asdict(self.cfg), "k": self.kind}, sort_keys=True)
        return self.cache_dir / f"proxy_{self.kind}_{hashlib.sha1(blob.encode()).hexdigest()[:10]}.npz"

    def _make_start(self) -> Simulation:
        raise NotImplementedError

    def start(self) -> Simulation:
        """A fresh copy of the cached start (made, and saved to cache_dir, the first time)."""
        if self._start is None:
            path = self.cache_path
            if path is not None and path.exists():
                self._start = path.read_bytes()
            else:
                self._start = _snapshot(self._make_start())
                if path is not None:
                    path.parent.mkdir(parents=True, exist_ok=True)
                    tmp = path.with_name(path.name + ".tmp")
                    tmp.write_bytes(self._start)
                    tmp.replace(path)
        sim = Simulation.load(io.BytesIO(self._start))
        self.n_particles = sim.n
        return sim

    def provenance(self) -> dict:
        return {"scene": f"{__name__}.{type(self).__name__}", **asdict(self.cfg), "dt_s": self.material.dt_s,
                "particles": self.start().n}


class ProxyCylinder(_CachedScene):
    """Static angle of repose of the proxy: a cylinder lifted off a steel floor."""

    kind = "cylinder"

    def _walls(self) -> Simulation:
        c, mat = self.cfg, self.material
        sim = Simulation(mat.dt_s, mat.materials(FILL_PARAMS), parallel=False)
        sim.add_plane((0, 0, 0), (0, 0, 1), "steel", name="floor")
        sim.add_cylinder((0, 0, 0), (0, 0, 1), 0.5 * c.diameter_m, "steel", inside=True,
                         axial_range_m=(0.0, 1.6 * c.fill_height_m), name="cylinder")
        return sim

    def _make_start(self) -> Simulation:
        c, mat = self.cfg, self.material
        rad, rmax = 0.5 * c.diameter_m, mat.radius_max_m
        rng = np.random.default_rng(c.seed)
        top = 1.5 * c.fill_height_m
        n_try = int(2 * math.pi * rad**2 * top / (4 / 3 * math.pi * rmax**3))
        radii = rng.uniform(mat.radius_min_m, rmax, n_try)
        x, r = random_in_box((-rad + rmax, -rad + rmax, rmax), (rad - rmax, rad - rmax, top), radii,
                             seed=c.seed)
        inside = np.hypot(x[:, 0], x[:, 1]) < rad - r
        sim = self._walls()
        sim.add_particles(x[inside], r[inside], "particle")
        _settle(sim, 1.0, 0.01)
        keep = sim.state.x[:, 2] + sim.state.radius <= c.fill_height_m
        out = self._walls()
        out.add_particles(sim.state.x[keep], sim.state.radius[keep], "particle")
        _settle(out, 0.5, 0.005)
        return out

    def evaluate(self, params: dict[str, float]) -> float:
        """Static angle (deg); a bed that ran out flat gives its overall slope (>= 0.1)."""
        c = self.cfg
        sim = self.start()
        self.material.apply(sim.materials, params)
        sim.run(c.resettle_s)
        cyl = next(g for g in sim.geometries if g.name == "cylinder")
        top = float(np.max(sim.state.x[:, 2] + sim.state.radius))
        cyl.velocity = (0.0, 0.0, c.lift_speed_m_s)
        sim.run((top + c.lift_clearance_m) / c.lift_speed_m_s)
        cyl.velocity = (0.0, 0.0, 0.0)
        cyl.active = False  # clear of the heap
        _settle(sim, c.settle_max_s, c.rest_speed_m_s)
        x, r = sim.state.x, sim.state.radius
        on_floor = x[:, 2] > -0.01  # particles that rolled off the floor's edge (none: it is infinite)
        x, r = x[on_floor], r[on_floor]
        try:
            return static_angle(x, r, floor_z=0.0, center_xy=(0.0, 0.0)).angle_deg
        except DemError:
            spread = float(np.percentile(np.hypot(x[:, 0], x[:, 1]), 95))
            slope = math.degrees(math.atan2(float(np.max(x[:, 2] - r)), max(spread, 1e-9)))
            return max(slope, 0.1)  # 0 is reserved for 'left the grid' (eq. 5.8)


class ProxyDrum(_CachedScene):
    """Dynamic angle of repose of the proxy: a drum (axis y) turning at ``rpm``."""

    kind = "drum"

    @property
    def omega_rad_s(self) -> float:
        return self.cfg.rpm * 2.0 * math.pi / 60.0

    def _make_start(self) -> Simulation:
        c, mat = self.cfg, self.material
        rad, half = 0.5 * c.diameter_m, 0.5 * c.length_m
        sim = Simulation(mat.dt_s, mat.materials(FILL_PARAMS), parallel=False)
        sim.add_cylinder((0, 0, 0), (0, 1, 0), rad, "painted", inside=True, axial_range_m=(-half, half),
                         name="drum")
        sim.add_plane((0, -half, 0), (0, 1, 0), "painted", name="face_lo")
        sim.add_plane((0, half, 0), (0, -1, 0), "painted", name="face_hi")
        rmean = 0.5 * (mat.radius_min_m + mat.radius_max_m)
        n = int(0.6 * c.fill_fraction * math.pi * rad**2 * c.length_m / (4 / 3 * math.pi * rmean**3))
        rng = np.random.default_rng(c.seed)
        radii = rng.uniform(mat.radius_min_m, mat.radius_max_m, 3 * n)
        rmax = mat.radius_max_m
        x, r = random_in_box((-rad + rmax, -half + rmax, -rad + rmax), (rad - rmax, half - rmax, 0.6 * rad),
                             radii, seed=c.seed)
        inside = np.hypot(x[:, 0], x[:, 2]) < rad - r
        x, r = x[inside][:n], r[inside][:n]
        sim.add_particles(x, r, "particle")
        _settle(sim, 1.0, 0.02)
        walls = {g.name: g for g in sim.geometries}
        walls["drum"].omega = self.omega_rad_s
        walls["face_lo"].omega = self.omega_rad_s  # normal +y: the drum's sense
        walls["face_hi"].omega = -self.omega_rad_s
        sim.run(c.prerun_s)
        return sim

    def evaluate(self, params: dict[str, float]) -> float:
        """Dynamic angle (deg), the mean over the snapshots; 0.0 if none could be measured."""
        c = self.cfg
        sim = self.start()
        self.material.apply(sim.materials, params)
        sim.run(c.adapt_s)
        angles = []
        for _ in range(c.snapshots):
            sim.run(c.snapshot_every_s)
            with contextlib.suppress(DemError):  # a snapshot without a readable surface is skipped
                angles.append(dynamic_angle(sim.state.x, sim.state.radius, (0.0, 0.0, 0.0),
                                            0.5 * c.diameter_m, c.length_m).angle_deg)
        return float(np.mean(angles)) if angles else 0.0


def proxy_scenes(cache_dir: Path | None = None, material: ProxyMaterial | None = None,
                 cylinder: ProxyCylinderConfig | None = None,
                 drum: ProxyDrumConfig | None = None) -> tuple[ProxyCylinder, ProxyDrum]:
    """The proxy's static and dynamic scenes (defaults: the pre-training table's)."""
    mat = material or ProxyMaterial()
    return (ProxyCylinder(mat, cylinder or ProxyCylinderConfig(), cache_dir),
            ProxyDrum(mat, drum or ProxyDrumConfig(), cache_dir))
