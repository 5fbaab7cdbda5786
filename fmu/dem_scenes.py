"""The DEM scenes a DEM FMU can wrap, behind one small adapter interface.

``DEM_VARIABLES`` is the FMU's interface (the same for every scene, so one FMU serves
them all); ``open_scene(params)`` builds the adapter of the scene named by the parameter
``scene``. An adapter offers:

    dt_s, n_particles                        DEM time step (s), particle count
    set_effector(i, pos_m, vel_m_s, tilt_rad, omega_rad_s)
    advance(h_s, n_substeps)                 n sub-steps of h / n
    outputs() -> {output name: value}
    particle_positions() -> N x 3 (m)
    save_state() -> bytes, load_state(bytes) a complete checkpoint

Scenes are imported lazily, so the model description is built without numba.
"""

from __future__ import annotations

import importlib
import math
from typing import Any

from fmu.fmu_vars import Var

MAX_EFFECTORS = 2
"""The PSM table carries at most two actuator-units (4.1.2)."""

SCENES = {
    "psm": ("dem.scenes.psm", "the PSM twin: bonded film, parcel, effectors (4.2)"),
    "lifting_cylinder": ("dem.scenes.lifting_cylinder", "angle of repose: lifting cylinder (5.1)"),
    "rotating_drum": ("dem.scenes.rotating_drum", "angle of repose: rotating drum (5.1)"),
}

_PARAMS: tuple[Var, ...] = (
    Var("scene", "parameter", "String", None, "scene: " + ", ".join(SCENES)),
    Var("dem_dt", "parameter", "Real", "s", "DEM time step; 0 = the scene's default"),
    Var("n_effectors", "parameter", "Integer", None, "number of effectors (actuator-units), 1 or 2"),
    Var("effector1_x0", "parameter", "Real", "m", "start x of effector 1 (under the film, stroke 0)"),
    Var("effector2_x0", "parameter", "Real", "m", "start x of effector 2"),
    Var("parcel_x0", "parameter", "Real", "m", "initial parcel centre x (4.4.2: 1.3 m)"),
    Var("parcel_mass", "parameter", "Real", "kg", "parcel mass (4.4.2: 0.7 kg)"),
    Var("parcel_length", "parameter", "Real", "m", "parcel edge along x"),
    Var("parcel_width", "parameter", "Real", "m", "parcel edge along y"),
    Var("parcel_height", "parameter", "Real", "m", "parcel edge along z"),
    Var("friction_parcel_film", "parameter", "Real", None, "COF parcel-film (Table 4.2)"),
    Var("friction_parcel_effector", "parameter", "Real", None, "COF parcel-effector (Table 4.2)"),
    Var("friction_parcel_parcel", "parameter", "Real", None, "COF parcel-parcel (Table 4.2)"),
    Var("rolling_parcel_film", "parameter", "Real", None, "CORF parcel-film (Table 4.2)"),
    Var("rolling_parcel_effector", "parameter", "Real", None, "CORF parcel-effector (Table 4.2)"),
    Var("friction_film_effector", "parameter", "Real", None,
        "COF film-effector across the travel direction (the free-wheeling wheels roll along x)"),
    Var("film_particle_diameter", "parameter", "Real", "m", "film sphere diameter (Table 4.3: 5 mm)"),
    Var("film_width", "parameter", "Real", "m", "simulated film section across (y); the film is 2 m wide"),
    Var("film_edge_height", "parameter", "Real", "m", "height of the film's frozen edges above the floor"),
    Var("film_slack", "parameter", "Real", None, "lattice length over span before the edges close in"),
    Var("cache_dir", "parameter", "String", None, "folder of the settled-film cache; empty = scene default"),
    Var("particles_rate_hz", "parameter", "Real", "1/s", "particle frames per simulated s on zenoh; 0 = off"),
    Var("zenoh_endpoint", "parameter", "String", None, "endpoint the particle publisher connects to"),
    Var("run_id", "parameter", "String", None, "run id in the key cosim/<run>/<participant>/particles"),
)


def _effector_vars(i: int) -> tuple[Var, ...]:
    axes = ("x", "y", "z")
    return (
        *(Var(f"effector{i}_{c}", "input", "Real", "m", f"effector {i} centre {c} at the step start")
          for c in axes),
        *(Var(f"effector{i}_v{c}", "input", "Real", "m/s", f"effector {i} velocity {c}") for c in axes),
        Var(f"effector{i}_tilt", "input", "Real", "rad", f"effector {i} tilt about x"),
        Var(f"effector{i}_omega", "input", "Real", "rad/s", f"effector {i} tilt rate"),
    )


_OUTPUTS: tuple[Var, ...] = (
    *(Var(f"parcel_{c}", "output", "Real", "m", f"parcel centre {c}") for c in ("x", "y", "z")),
    *(Var(f"parcel_v{c}", "output", "Real", "m/s", f"parcel velocity {c}") for c in ("x", "y", "z")),
    *(Var(f"parcel_q{c}", "output", "Real", None, f"parcel orientation quaternion {c}")
      for c in ("w", "x", "y", "z")),
    *(Var(f"parcel_w{c}", "output", "Real", "rad/s", f"parcel angular velocity {c}")
      for c in ("x", "y", "z")),
    *(Var(f"effector{i}_f{c}", "output", "Real", "N", f"contact force of the film on effector {i}, {c}")
      for i in (1, 2) for c in ("x", "y", "z")),
    Var("angle_of_repose", "output", "Real", "rad", "angle of repose (calibration scenes; 0 for psm)"),
    Var("n_particles", "output", "Integer", None, "number of DEM particles"),
    Var("dem_substeps", "output", "Integer", None, "DEM sub-steps in the last communication step"),
)

DEM_VARIABLES: tuple[Var, ...] = (*_PARAMS, *_effector_vars(1), *_effector_vars(2), *_OUTPUTS)


def default_values() -> dict[str, Any]:
    """Start value of every variable: Table 4.2 frictions, the PSM scene's defaults (PsmParams;
    a test keeps them equal), so an FMU left at its defaults shares the scene's film cache."""
    values: dict[str, Any] = {
        "scene": "psm", "dem_dt": 0.0, "n_effectors": 1, "effector1_x0": 0.15, "effector2_x0": 3.0,
        "parcel_x0": 1.3, "parcel_mass": 0.7, "parcel_length": 0.4, "parcel_width": 0.2, "parcel_height": 0.1,
        "friction_parcel_film": 0.6, "friction_parcel_effector": 0.02, "friction_parcel_parcel": 0.02,
        "rolling_parcel_film": 0.9, "rolling_parcel_effector": 0.05, "friction_film_effector": 0.5,
        "film_particle_diameter": 0.05, "film_width": 0.8, "film_edge_height": 1.70, "film_slack": 0.02,
        "cache_dir": "",
        "particles_rate_hz": 0.0, "zenoh_endpoint": "", "run_id": "default",
    }
    for var in DEM_VARIABLES:
        if var.causality != "parameter":
            values[var.name] = 0 if var.type == "Integer" else 0.0
    values["parcel_qw"] = 1.0
    return values


def open_scene(params: dict[str, Any]) -> Any:
    """The adapter of the scene named by ``params['scene']``; ValueError naming the parameter."""
    name = str(params.get("scene", ""))
    if name not in SCENES:
        raise ValueError(f"parameter 'scene' = '{name}': unknown scene; choose one of {', '.join(SCENES)}")
    n_eff = int(params.get("n_effectors", 1))
    if not 1 <= n_eff <= MAX_EFFECTORS:
        raise ValueError(f"parameter 'n_effectors' = {n_eff}: must be 1 or {MAX_EFFECTORS}")
    module_name, what = SCENES[name]
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ValueError(f"parameter 'scene' = '{name}' ({what}): {module_name} is not in this "
                         f"installation yet ({exc}); use scene 'psm' or update dem-cosim") from exc
    if name == "psm":
        return PsmAdapter(module, params)
    raise ValueError(f"parameter 'scene' = '{name}': {module_name} exists but the DEM FMU has no adapter "
                     "for it yet; use scene 'psm'")


def _check_dt(params: dict[str, Any]) -> float | None:
    dt = float(params.get("dem_dt", 0.0))
    if dt < 0 or not math.isfinite(dt):
        raise ValueError(f"parameter 'dem_dt' = {dt}: must be a time step in s (> 0), or 0 for the default")
    return dt or None


class PsmAdapter:
    """``dem.scenes.psm.PsmScene`` behind the adapter interface.

    The FMU's parameters map onto ``PsmParams`` (so they key the scene's settled-film
    cache); the pair frictions of Table 4.2 are applied on top of the loaded scene, since
    the scene takes its materials from ``dem.materials.TABLE_4_2``.
    """

    def __init__(self, module: Any, params: dict[str, Any]):
        import numpy as np

        self._np = np
        self.module = module
        p = self._psm_params(module, params)
        build_env = {"DEM_COSIM_CACHE": str(params["cache_dir"])} if params.get("cache_dir") else {}
        try:
            with _environment(build_env):
                self.scene = module.PsmScene.build(p)
        except Exception as exc:  # DemError and numba's errors alike: name the scene and the params
            raise ValueError(f"scene 'psm' could not be built from the FMU parameters: "
                             f"{type(exc).__name__}: {exc}") from exc
        self._apply_frictions(params)
        self.dt_s = float(p.dt_s)
        self.n_effectors = len(p.effector_x_m)

    @staticmethod
    def _psm_params(module: Any, params: dict[str, Any]) -> Any:
        from dataclasses import replace

        n_eff = int(params["n_effectors"])
        over: dict[str, Any] = {
            "effector_x_m": tuple(float(params[f"effector{i}_x0"]) for i in range(1, n_eff + 1)),
            "parcel_x_m": float(params["parcel_x0"]),
            "parcel_mass_kg": float(params["parcel_mass"]),
            "parcel_size_m": (float(params["parcel_length"]), float(params["parcel_width"]),
                              float(params["parcel_height"])),
            "film_effector_cof": float(params["friction_film_effector"]),
        }
        dt = _check_dt(params)
        if dt is not None:
            over["dt_s"] = dt
        for fmu_name, psm_name in (("film_particle_diameter", "particle_diameter_m"),
                                   ("film_width", "film_width_m"), ("film_edge_height", "film_edge_height_m"),
                                   ("film_slack", "slack_fraction")):
            over[psm_name] = float(params[fmu_name])
        p = replace(module.PsmParams(), **over)
        try:
            p.check()
        except Exception as exc:
            raise ValueError(f"scene 'psm': {exc} (set by the FMU parameters parcel_*, effector*_x0, "
                             "film_*, dem_dt)") from exc
        return p

    def _apply_frictions(self, params: dict[str, Any]) -> None:
        from dem.materials import TABLE_4_2

        pp = ("parcel", "parcel")
        wanted = {
            ("parcel", "film"): (params["friction_parcel_film"], params["rolling_parcel_film"]),
            ("parcel", "effector"): (params["friction_parcel_effector"], params["rolling_parcel_effector"]),
            pp: (params["friction_parcel_parcel"], TABLE_4_2["corf"][pp]),
        }
        table = {k: (TABLE_4_2["cof"][k], TABLE_4_2["corf"][k]) for k in wanted}
        if all(table[k] == (float(a), float(b)) for k, (a, b) in wanted.items()):
            return  # the scene's own table: keep its state bit for bit
        materials = self.module.psm_materials(self.scene.params)
        for (a, b), (cof, corf) in wanted.items():
            materials.set_pair(a, b, cof=float(cof), corf=float(corf))
        self.scene.materials = materials
        self.scene.table = self._np.ascontiguousarray(materials.pair_table())
        self.scene.prime()

    @property
    def n_particles(self) -> int:
        return int(self.scene.n_film + len(self.scene.parcels))

    def set_effector(self, i: int, pos: tuple[float, ...], vel: tuple[float, ...], tilt: float,
                     omega: float) -> None:
        if i <= self.n_effectors:
            self.scene.set_effector_pose(i - 1, pos, vel, float(tilt), float(omega))

    def advance(self, h_s: float, n_substeps: int) -> int:
        """Advance by h_s; returns the DEM steps taken (the scene carries any remainder)."""
        before = round(self.scene.time / self.dt_s)
        self.scene.advance(h_s)
        return round(self.scene.time / self.dt_s) - before

    def outputs(self) -> dict[str, float]:
        pos, quat = self.scene.parcel_pose()
        vel, omega = self.scene.parcel_velocity()
        out = {f"parcel_{c}": float(v) for c, v in zip("xyz", pos, strict=True)}
        out.update({f"parcel_v{c}": float(v) for c, v in zip("xyz", vel, strict=True)})
        out.update({f"parcel_q{c}": float(v) for c, v in zip("wxyz", quat, strict=True)})
        out.update({f"parcel_w{c}": float(v) for c, v in zip("xyz", omega, strict=True)})
        for i in range(1, MAX_EFFECTORS + 1):
            force = self.scene.effector_force(i - 1) if i <= self.n_effectors else (0.0, 0.0, 0.0)
            out.update({f"effector{i}_f{c}": float(v) for c, v in zip("xyz", force, strict=True)})
        out["angle_of_repose"] = 0.0
        return out

    def particle_positions(self) -> Any:
        """Film spheres, then parcel centres (m)."""
        return self._np.vstack([self.scene.x, self.scene.parcels.pos])

    def save_state(self) -> bytes:
        return self.scene.save_state()

    def load_state(self, blob: bytes) -> None:
        self.scene.load_state(blob)


class _environment:
    """Set environment variables for a block (the scene reads its cache folder from one)."""

    def __init__(self, values: dict[str, str]):
        self.values = values
        self.saved: dict[str, str | None] = {}

    def __enter__(self) -> None:
        import os

        for k, v in self.values.items():
            self.saved[k] = os.environ.get(k)
            os.environ[k] = v

    def __exit__(self, *exc: object) -> None:
        import os

        for k, v in self.saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
