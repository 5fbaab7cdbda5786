"""Time step from the Rayleigh time (reference 3.4.1: the Rayleigh and Hertz criteria)."""

from __future__ import annotations

import math
import warnings

import numpy as np

from dem.errors import DemError, DemWarning

SAFE_FRACTION = 0.2  # LIGGGHTS/EDEM practice: dt below 20 % of the Rayleigh time


def rayleigh_time(radius_m: float, density_kg_m3: float, youngs_modulus_pa: float,
                  poisson_ratio: float) -> float:
    """t_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766), G = E / (2 (1 + nu)), in s."""
    if not (radius_m > 0 and density_kg_m3 > 0 and youngs_modulus_pa > 0):
        raise DemError(f"rayleigh_time: radius_m={radius_m}, density_kg_m3={density_kg_m3} and "
                       f"youngs_modulus_pa={youngs_modulus_pa} must all be > 0")
    shear = youngs_modulus_pa / (2.0 * (1.0 + poisson_ratio))
    return math.pi * radius_m * math.sqrt(density_kg_m3 / shear) / (0.1631 * poisson_ratio + 0.8766)


def hertz_time(radius_m: float, density_kg_m3: float, youngs_modulus_pa: float, poisson_ratio: float,
               speed_m_s: float) -> float:
    """Hertz contact duration of two equal spheres at relative speed ``speed_m_s`` (s)."""
    mass = density_kg_m3 * 4.0 / 3.0 * math.pi * radius_m**3
    m_eff, r_eff = 0.5 * mass, 0.5 * radius_m
    e_eff = youngs_modulus_pa / (2.0 * (1.0 - poisson_ratio**2))
    return 2.868 * (m_eff**2 / (r_eff * e_eff**2 * speed_m_s)) ** 0.2


def check_timestep(dt_s: float, radius_m: np.ndarray, mtype: np.ndarray, materials,
                   fraction: float = SAFE_FRACTION) -> float:
    """Warn (DemWarning) when dt exceeds ``fraction`` of the smallest Rayleigh time; returns that time."""
    if len(radius_m) == 0:
        return math.inf
    t_min = math.inf
    for k in np.unique(mtype):
        t = materials.types[int(k)]
        r = float(np.min(radius_m[mtype == k]))
        t_min = min(t_min, rayleigh_time(r, t.density_kg_m3, t.youngs_modulus_pa, t.poisson_ratio))
    if dt_s > fraction * t_min:
        warnings.warn(f"time step dt={dt_s:.3g} s is {dt_s / t_min:.0%} of the Rayleigh time {t_min:.3g} s "
                      f"(safe: below {fraction:.0%}); use dt <= {fraction * t_min:.3g} s or softer/larger "
                      "particles", DemWarning, stacklevel=3)
    return t_min


def recommended_dt(radius_m: np.ndarray, mtype: np.ndarray, materials,
                   fraction: float = SAFE_FRACTION) -> float:
    """``fraction`` of the smallest Rayleigh time over the particle types present (s)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DemWarning)
        t_min = check_timestep(math.inf, np.asarray(radius_m), np.asarray(mtype), materials, fraction)
    return fraction * t_min
