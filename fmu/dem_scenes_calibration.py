"""The calibration scenes of the DEM FMU: lifting cylinder and rotating drum (reference 5.4.1).

``open_dem_scene(params)`` is the DEM FMU's way into every scene: ``lifting_cylinder`` and
``rotating_drum`` here, anything else through ``fmu.dem_scenes.open_scene`` (the PSM).

The scenes of ``dem.scenes.lifting_cylinder`` / ``rotating_drum`` measure an angle in one call
(``evaluate``); an FMU must advance by communication steps instead, so the adapters run the same
procedure as a sequence of DEM steps with events between them, on the scene's cached fill
(``fill()``) and its calibration state (``dem.calibration_materials.apply``):

    lifting cylinder  lift at lift_speed until the rim is lift_clearance above the bed, stop the
                      cylinder, settle in 0.05 s chunks until the fastest particle is below
                      0.01 m/s (at most settle_time), measure ``dem.measure.static_angle``
                      (or ``static_angle_outline`` / ``static_angle_surface``: the config's
                      ``measure``);
    rotating drum     turn for spin_up_time, then take a ``dem.measure.dynamic_angle`` (or
                      ``dynamic_angle_surface``) snapshot every snapshot_interval; the angle is
                      the mean of the snapshots that found a surface.

tests/fmu/test_dem_fmu_calibration.py checks that the FMU's angle equals the scene's own
``evaluate`` for the same config: a change of the scenes' procedure shows up there.

FMU time is DEM time (one communication step of h runs round(h / dt) steps, the remainder
carried). Once measured the scene holds still: further steps cost nothing and report 0
sub-steps. The FMU state is the DEM checkpoint plus the procedure's counters. SI units;
angles in rad on the FMU side.
"""

from __future__ import annotations

import importlib
import io
import math
import pickle
from dataclasses import fields, replace
from typing import Any

import numpy as np

from fmu.fmu_vars import CALIBRATION_VARIABLES

SETTLE_CHUNK_S = 0.05  # s, as dem.scenes.lifting_cylinder.settle
SETTLE_SPEED_M_S = 0.01  # m/s: the heap is at rest below this peak speed (same source)
MATERIALS = ("proxy", "plastic_granulate", "wood_pellets", "wet_sand")
_PROCEDURE_STATE = ("phase", "valid", "angle_rad", "_steps", "_t_s", "_samples", "_valid_heaps", "_settled_s",
                    "_event", "_total")
"""What an FMU state carries besides the DEM checkpoint (the rest follows from the parameters)."""


def calibration_defaults() -> dict[str, Any]:
    """Start values of ``CALIBRATION_VARIABLES``: the scenes' fill state (COF 0.5, COR 0.3, CORF 0.1,
    no cohesion) on the cheap proxy material; 0 for every scene setting means the scene's own."""
    zero = {"Integer": 0, "Boolean": False, "String": "", "Real": 0.0}
    values: dict[str, Any] = {v.name: zero[v.type] for v in CALIBRATION_VARIABLES}
    values.update(material="proxy", material_cof=0.5, material_cor=0.3, material_corf=0.1)
    return values


def open_dem_scene(params: dict[str, Any]) -> Any:
    """The adapter of ``params['scene']``: a calibration scene here, the others in fmu.dem_scenes."""
    name = str(params.get("scene", ""))
    if name == "lifting_cylinder":
        return LiftingCylinderAdapter(params)
    if name == "rotating_drum":
        return RotatingDrumAdapter(params)
    from fmu.dem_scenes import open_scene

    return open_scene(params)


def _positive_or_default(params: dict[str, Any], fmu_name: str) -> float | None:
    value = float(params.get(fmu_name, 0.0))
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"parameter '{fmu_name}' = {value!r}: must be > 0, or 0 for the scene's default")
    return value or None


def _material(params: dict[str, Any]) -> Any:
    from dem.calibration_materials import PROXY, table_5_1

    name = str(params.get("material", "proxy"))
    if name not in MATERIALS:
        raise ValueError(f"parameter 'material' = '{name}': choose one of {', '.join(MATERIALS)}")
    bulk = PROXY if name == "proxy" else table_5_1(name)
    rho = _positive_or_default(params, "material_density")
    return bulk.with_density(rho) if rho else bulk


def _calibration_state(params: dict[str, Any]) -> dict[str, float]:
    """The four Table 5.2 parameters under the names dem.calibration_materials uses."""
    state = {"cof": params["material_cof"], "cor": params["material_cor"], "corf": params["material_corf"],
             "cohesion_j_m3": params["material_cohesion"]}
    for key, fmu_name in zip(state, ("material_cof", "material_cor", "material_corf", "material_cohesion"),
                             strict=True):
        value = float(state[key])
        if not math.isfinite(value) or value < 0 or (key == "cor" and not 0 < value <= 1):
            raise ValueError(f"parameter '{fmu_name}' = {value!r}: must be >= 0"
                             + (" and a restitution in (0, 1]" if key == "cor" else ""))
        state[key] = value
    return state


class _ProcedureAdapter:
    """A calibration scene stepped through its procedure; subclasses name the events."""

    scene_name = ""
    scene_class = ""
    """'module.Class' of the scene and of its config (imported when a scene opens: numba)."""
    config_class = ""
    config_fields: tuple[tuple[str, str], ...] = ()
    """(FMU parameter, config field) pairs taken over when the parameter is > 0."""
    measures: tuple[str, ...] = ()
    """The config's ``measure`` choices (dem.measure functions), the default first."""

    def __init__(self, params: dict[str, Any]):
        self.bulk = _material(params)
        self.cfg = self.config(params)
        self._cache = str(params.get("cache_dir") or "")
        self._state = _calibration_state(params)
        scene = self._open_fill(self.cfg)
        self.bulk_density = float(getattr(scene, "bulk_density", 0.0))
        self.dt_s = float(self.sim.dt)
        self.n_effectors = 0
        self.phase, self.valid, self.angle_rad = 0, False, 0.0
        self._steps = 0  # DEM steps of the procedure so far
        self._t_s = 0.0  # FMU time advanced (s), for the carried remainder
        self._samples: list[float] = []  # drum snapshots (deg)
        self._settled_s = 0.0  # lifting cylinder: settling time run so far (s)
        self._valid_heaps: list[bool] = []  # lifting cylinder: which heaps gave a fit
        first, length = self._begin()
        self._event, self._total = self._steps + first, length * int(getattr(self.cfg, "heaps", 1))

    @classmethod
    def config(cls, params: dict[str, Any]) -> Any:
        """The scene's config from the FMU parameters (0 or absent: the scene's default)."""
        over = {field: value for fmu_name, field in cls.config_fields
                if (value := _positive_or_default(params, fmu_name)) is not None}
        over.update(cls._config_extra(params))
        preset = str(params.get("scene_preset", ""))
        if preset not in ("", "live"):
            raise ValueError(f"parameter 'scene_preset' = '{preset}': use '' (scene defaults) or 'live'")
        base = (_class(cls.config_class.rsplit(".", 1)[0] + ".live_config")(str(params.get("material")))
                if preset == "live" else _class(cls.config_class)())
        measure = str(params.get("aor_measure", "")) or base.measure
        if measure not in cls.measures:
            raise ValueError(f"parameter 'aor_measure' = '{measure}': scene '{cls.scene_name}' measures "
                             f"{' or '.join(repr(m) for m in cls.measures)} (empty: the preset's)")
        return replace(base, seed=int(params.get("fill_seed", 0)), measure=measure, **over)

    # -- what a scene supplies -------------------------------------------------------------
    @classmethod
    def _config_extra(cls, params: dict[str, Any]) -> dict[str, Any]:
        """Config fields that need more than taking a parameter over."""
        return {}

    def _begin(self) -> tuple[int, int]:
        """Set the walls in motion; returns (steps to the first event, longest procedure in steps),
        both counted from the current step."""
        raise NotImplementedError

    def _open_fill(self, cfg: Any) -> Any:
        """Load (or make) the fill of ``cfg`` into ``self.sim`` with the calibration state applied."""
        from dem.calibration_materials import apply

        where = {"cache_dir": self._cache} if self._cache else {}
        scene = _class(self.scene_class)(self.bulk, cfg, **where)
        try:
            self.sim = scene.fill()  # the cached fill, or a new one written to the cache
            apply(self.sim, self.bulk, self._state)
        except Exception as exc:  # DemError and numba's errors alike: name the scene and the params
            raise ValueError(f"scene '{self.scene_name}' could not be built from the FMU parameters: "
                             f"{type(exc).__name__}: {exc}") from exc
        return scene

    def _on_event(self) -> int | None:
        """Handle the event at the current step; the step of the next one, None when measured."""
        raise NotImplementedError

    # -- the adapter interface of fmu.dem_scenes --------------------------------------------
    def _wall(self, name: str) -> Any:
        return next(g for g in self.sim.geometries if g.name == name)

    @property
    def n_particles(self) -> int:
        return int(self.sim.state.n)

    def set_effector(self, i: int, pos: tuple[float, ...], vel: tuple[float, ...], tilt: float,
                     omega: float) -> None:
        """Calibration scenes have no effectors: the inputs are ignored."""

    def advance(self, h_s: float, n_substeps: int) -> int:
        """Advance the FMU clock by h_s; returns the DEM steps taken (0 once measured)."""
        self._t_s += h_s
        goal = round(self._t_s / self.dt_s)
        taken = 0
        while self.phase < 2 and self._steps < goal:
            n = min(goal, self._event) - self._steps
            self.sim.step(n)
            self._steps += n
            taken += n
            if self._steps == self._event:
                nxt = self._on_event()
                if nxt is None:
                    self.phase = 2
                else:
                    self._event = nxt
        return taken

    def outputs(self) -> dict[str, Any]:
        done = self.phase == 2
        key = "aor_static" if self.scene_name == "lifting_cylinder" else "aor_dynamic"
        return {"angle_of_repose": self.angle_rad, key: self.angle_rad, "calibration_phase": self.phase,
                "calibration_valid": self.valid, "bulk_density": self.bulk_density,
                "calibration_progress": 1.0 if done else min(self._steps / max(self._total, 1), 0.999)}

    def particle_positions(self) -> np.ndarray:
        return self.sim.state.x

    def save_state(self) -> bytes:
        from dem.io import save_checkpoint

        buf = io.BytesIO()
        save_checkpoint(self.sim, buf)
        proc = {k: getattr(self, k) for k in _PROCEDURE_STATE}
        return pickle.dumps({"scene": self.scene_name, "sim": buf.getvalue(), "proc": proc},
                            protocol=pickle.HIGHEST_PROTOCOL)

    def load_state(self, blob: bytes) -> None:
        from dem.simulation import Simulation

        state = pickle.loads(blob)
        if state.get("scene") != self.scene_name:
            raise ValueError(f"a state of scene '{state.get('scene')}' cannot be loaded into scene "
                             f"'{self.scene_name}'; set the parameter 'scene' as when it was saved")
        self.sim = Simulation.load(io.BytesIO(state["sim"]))
        for key, value in state["proc"].items():
            setattr(self, key, list(value) if isinstance(value, list) else value)


class LiftingCylinderAdapter(_ProcedureAdapter):
    """The static angle of repose: lift, settle, measure (dem.scenes.lifting_cylinder)."""

    scene_name = "lifting_cylinder"
    scene_class = "dem.scenes.lifting_cylinder.LiftingCylinder"
    config_class = "dem.scenes.lifting_cylinder.LiftingCylinderConfig"
    config_fields = (("container_diameter", "diameter_m"), ("fill_height", "fill_height_m"),
                     ("lift_speed", "lift_speed_m_s"), ("settle_time", "settle_s"), ("dem_dt", "dt_s"))
    measures = ("sides", "outline", "surface")

    @classmethod
    def _config_extra(cls, params: dict[str, Any]) -> dict[str, Any]:
        directions = int(params.get("aor_directions", 0))
        if directions < 0 or directions in (1, 2, 3):
            raise ValueError(f"parameter 'aor_directions' = {directions}: at least 4, or 0 (preset's)")
        heaps = int(params.get("aor_heaps", 0))
        if heaps < 0:
            raise ValueError(f"parameter 'aor_heaps' = {heaps}: at least 1, or 0 (preset's)")
        if heaps and "heaps" not in {f.name for f in fields(_class(cls.config_class))}:
            raise ValueError(f"parameter 'aor_heaps' = {heaps}: this dem-cosim's lifting cylinder measures "
                             "one heap per evaluation; leave it 0")
        return {k: v for k, v in (("directions", directions), ("heaps", heaps)) if v}

    @property
    def surface_range_m(self) -> tuple[float, float]:
        """x range of the FMI 3.0 surface profile: wide enough for a heap of a 5 deg slope."""
        return (-2.0 * self.cfg.diameter_m, 2.0 * self.cfg.diameter_m)

    def _begin(self) -> tuple[int, int]:
        c = self.cfg
        st = self.sim.state
        top = float(np.max(st.x[:, 2] + st.radius))
        self._wall("cylinder").velocity = (0.0, 0.0, c.lift_speed_m_s)
        lift = int(round((top + c.lift_clearance_m) / c.lift_speed_m_s / self.dt_s))
        self._chunk = int(round(SETTLE_CHUNK_S / self.dt_s))
        return lift, lift + math.ceil(c.settle_s / SETTLE_CHUNK_S - 1e-9) * self._chunk

    @property
    def heaps(self) -> int:
        """Heaps averaged (fills of seeds seed, seed + 1, ...), where the scene's config has them."""
        return int(getattr(self.cfg, "heaps", 1))

    def _on_event(self) -> int | None:
        if self.phase == 0:  # the rim is clear of the bed: no more contacts to look for
            cyl = self._wall("cylinder")
            cyl.velocity = (0.0, 0.0, 0.0)
            cyl.active = False
            self.phase = 1
            return self._steps + self._chunk
        self._settled_s += SETTLE_CHUNK_S
        at_rest = float(np.max(np.linalg.norm(self.sim.state.v, axis=1))) < SETTLE_SPEED_M_S
        if not at_rest and self._settled_s < self.cfg.settle_s:
            return self._steps + self._chunk
        deg, valid = self._measure()
        self._samples.append(deg)
        self._valid_heaps.append(valid)
        if len(self._samples) < self.heaps:  # the next heap, on the fill of the next seed
            self._open_fill(replace(self.cfg, seed=self.cfg.seed + len(self._samples), heaps=1))
            self.phase, self._settled_s = 0, 0.0
            return self._steps + self._begin()[0]
        self.angle_rad = math.radians(float(np.mean(self._samples)))
        self.valid = all(self._valid_heaps)
        return None

    def _measure(self) -> tuple[float, bool]:
        """(deg, fitted) by the config's measure, the scene's own reading (lifting_cylinder.read_heap)."""
        from dem.scenes.lifting_cylinder import read_heap

        return read_heap(self.cfg.measure, self.sim.state.x, self.sim.state.radius, self.cfg.directions)


class RotatingDrumAdapter(_ProcedureAdapter):
    """The dynamic angle of repose: spin up, snapshots, mean (dem.scenes.rotating_drum)."""

    scene_name = "rotating_drum"
    scene_class = "dem.scenes.rotating_drum.RotatingDrum"
    config_class = "dem.scenes.rotating_drum.RotatingDrumConfig"
    config_fields = (("container_diameter", "diameter_m"), ("drum_length", "length_m"),
                     ("fill_fraction", "fill_fraction"), ("spin_up_time", "spin_up_s"),
                     ("snapshot_interval", "snapshot_every_s"), ("dem_dt", "dt_s"))
    measures = ("faces", "surface")

    @classmethod
    def _config_extra(cls, params: dict[str, Any]) -> dict[str, Any]:
        extra: dict[str, Any] = {}
        omega = _positive_or_default(params, "drum_omega")
        if omega is not None:
            extra["rpm"] = omega * 60.0 / (2.0 * math.pi)  # the scene counts turns per minute
        snapshots = int(params.get("snapshots", 0))
        if snapshots < 0:
            raise ValueError(f"parameter 'snapshots' = {snapshots}: must be > 0, or 0 for the default")
        if snapshots:
            extra["snapshots"] = snapshots
        if params.get("drum_bed_only"):
            extra["bed_only"] = True
        fraction = float(params.get("fill_fraction", 0.0))
        if fraction >= 1.0:
            raise ValueError(f"parameter 'fill_fraction' = {fraction}: must lie in (0, 1) or 0")
        return extra

    @property
    def surface_range_m(self) -> tuple[float, float]:
        """x range of the FMI 3.0 surface profile: the drum's inner diameter."""
        return (-0.5 * self.cfg.diameter_m, 0.5 * self.cfg.diameter_m)

    def _begin(self) -> tuple[int, int]:
        c = self.cfg
        om = c.rpm * 2.0 * math.pi / 60.0  # rad/s
        self._wall("drum").omega = om
        self._wall("face_lo").omega = om  # the face's normal is +y: the same sense as the drum
        self._wall("face_hi").omega = -om  # normal -y
        spin = int(round(c.spin_up_s / self.dt_s))
        self._snap = int(round(c.snapshot_every_s / self.dt_s))
        return spin, spin + c.snapshots * self._snap

    def _on_event(self) -> int | None:
        from dem.errors import DemError
        from dem.measure import dynamic_angle, dynamic_angle_surface

        if self.phase == 0:
            self.phase = 1
            return self._steps + self._snap
        c, st = self.cfg, self.sim.state
        fit = dynamic_angle_surface if c.measure == "surface" else dynamic_angle
        try:
            self._samples.append(fit(st.x, st.radius, (0.0, 0.0, 0.0), 0.5 * c.diameter_m, c.length_m,
                                     bed_only=c.bed_only).angle_deg)
        except DemError:  # a snapshot without a readable surface is skipped, as the scene does
            self._samples.append(math.nan)
        if len(self._samples) < c.snapshots:
            return self._steps + self._snap
        good = [a for a in self._samples if math.isfinite(a)]
        self.valid = bool(good)
        self.angle_rad = math.radians(float(np.mean(good))) if good else 0.0
        return None


def _class(dotted: str) -> type:
    module, name = dotted.rsplit(".", 1)
    return getattr(importlib.import_module(module), name)


def surface_profile(positions: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Highest z per x bin between ``edges`` (m); 0 where a bin holds no particle."""
    x = np.asarray(positions, dtype=float).reshape(-1, 3)
    idx = np.searchsorted(edges, x[:, 0], side="right") - 1
    inside = (idx >= 0) & (idx < len(edges) - 1)
    top = np.full(len(edges) - 1, -np.inf)
    np.maximum.at(top, idx[inside], x[inside, 2])
    return np.where(np.isfinite(top), top, 0.0)
