"""Analytic cylinders about an axis, contacted from inside (a drum) or outside, optionally rotating."""

from __future__ import annotations

import math

import numpy as np

from dem.errors import DemError
from dem.geometry.plane import AnalyticWall, _unit
from dem.kernels import forces as K


class Cylinder(AnalyticWall):
    """A cylinder of ``radius_m`` about the axis through ``point`` along ``axis``.

    inside=True: particles are inside (a drum); False: outside (a pin, a shaft). ``omega_rad_s``
    spins it about its axis (enters friction and damping). ``axial_range_m`` = (lo, hi) bounds it
    along the axis, measured from ``point`` (default: infinite).
    """

    def __init__(self, point, axis, radius_m: float, material_type: int, inside: bool = True,
                 omega_rad_s: float = 0.0, axial_range_m: tuple[float, float] = (-math.inf, math.inf),
                 velocity=(0.0, 0.0, 0.0), name: str = "cylinder"):
        super().__init__(name, material_type, K.KIND_CYL_IN if inside else K.KIND_CYL_OUT)
        if not radius_m > 0:
            raise DemError(f"cylinder '{name}': radius_m={radius_m} must be > 0")
        lo, hi = axial_range_m
        if not lo < hi:
            raise DemError(f"cylinder '{name}': axial_range_m={axial_range_m} needs lo < hi")
        self.row[K.W_P:K.W_P + 3] = np.asarray(point, dtype=float).reshape(3)
        self.row[K.W_N:K.W_N + 3] = _unit(axis, f"cylinder '{name}': axis")
        self.row[K.W_R] = radius_m
        self.row[K.W_LO], self.row[K.W_HI] = lo, hi
        self.velocity = velocity
        self.omega = omega_rad_s

    @classmethod
    def drum(cls, material_type: int, diameter_m: float = 0.210, rpm: float = 10.0, center=(0.0, 0.0, 0.0),
             axis=(0.0, 1.0, 0.0), length_m: float = 0.275, name: str = "drum") -> Cylinder:
        """The rotating drum of reference 5.4.1: 210 mm diameter, 275 mm long, 10 rpm (axis centred)."""
        return cls(center, axis, 0.5 * diameter_m, material_type, inside=True,
                   omega_rad_s=rpm * 2.0 * math.pi / 60.0, axial_range_m=(-0.5 * length_m, 0.5 * length_m),
                   name=name)

    @property
    def axis(self) -> np.ndarray:
        return self.row[K.W_N:K.W_N + 3]

    @property
    def radius(self) -> float:
        return float(self.row[K.W_R])

    @property
    def inside(self) -> bool:
        return int(self.row[K.W_KIND]) == K.KIND_CYL_IN
