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
    Var("dem_dt", "parameter", "Real", "s", "DEM time step; 0 = the scene's default (Table 4.2: 5e-5 s)"),
    Var("n_effectors", "parameter", "Integer", None, "number of effectors (actuator-units), 1 or 2"),
    Var("parcel_x0", "parameter", "Real", "m", "initial parcel centre x (4.4.2: 1.3 m)"),
    Var("parcel_y0", "parameter", "Real", "m", "initial parcel centre y"),
    Var("parcel_mass", "parameter", "Real", "kg", "parcel mass (4.4.2: 0.7 kg)"),
    Var("parcel_length", "parameter", "Real", "m", "parcel edge along x (4.4.2: 0.2 m)"),
    Var("parcel_width", "parameter", "Real", "m", "parcel edge along y (4.4.2: 0.4 m)"),
    Var("parcel_height", "parameter", "Real", "m", "parcel edge along z (4.4.2: 0.1 m)"),
    Var("youngs_modulus", "parameter", "Real", "Pa", "Young's modulus (Table 4.2)"),
    Var("poisson_ratio", "parameter", "Real", None, "Poisson's ratio (Table 4.2)"),
    Var("restitution", "parameter", "Real", None, "coefficient of restitution (Table 4.2)"),
    Var("friction_parcel_film", "parameter", "Real", None, "COF parcel-film (Table 4.2)"),
    Var("friction_parcel_effector", "parameter", "Real", None, "COF parcel-effector (Table 4.2)"),
    Var("friction_parcel_parcel", "parameter", "Real", None, "COF parcel-parcel (Table 4.2)"),
    Var("rolling_parcel_film", "parameter", "Real", None, "CORF parcel-film (Table 4.2)"),
    Var("film_particle_diameter", "parameter", "Real", "m", "film sphere diameter; 0 = scene default"),
    Var("film_width", "parameter", "Real", "m", "simulated film width (y); 0 = scene default"),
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
    Var("angle_of_repose", "output", "Real", "rad", "angle of repose (calibration scenes; 0 for psm)"),
    Var("n_particles", "output", "Integer", None, "number of DEM particles"),
    Var("dem_substeps", "output", "Integer", None, "DEM sub-steps in the last communication step"),
)

DEM_VARIABLES: tuple[Var, ...] = (*_PARAMS, *_effector_vars(1), *_effector_vars(2), *_OUTPUTS)


def default_values() -> dict[str, Any]:
    """Start value of every variable (Table 4.2 materials, 4.4.2 parcel)."""
    values: dict[str, Any] = {
        "scene": "psm", "dem_dt": 0.0, "n_effectors": 1,
        "parcel_x0": 1.3, "parcel_y0": 0.0, "parcel_mass": 0.7,
        "parcel_length": 0.2, "parcel_width": 0.4, "parcel_height": 0.1,
        "youngs_modulus": 5e6, "poisson_ratio": 0.3, "restitution": 0.055,
        "friction_parcel_film": 0.6, "friction_parcel_effector": 0.02, "friction_parcel_parcel": 0.02,
        "rolling_parcel_film": 0.9,
        "film_particle_diameter": 0.0, "film_width": 0.0, "cache_dir": "",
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
    """``dem.scenes.psm`` behind the adapter interface."""

    def __init__(self, module: Any, params: dict[str, Any]):
        raise ValueError("scene 'psm': dem.scenes.psm has not landed with its scene API yet")
