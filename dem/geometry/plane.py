"""Analytic walls: infinite planes, and the shared base of planes and cylinders.

A wall's pose and motion live in one row of the simulation's compiled wall table (columns in
``dem.kernels.forces``); the Python object holds a view of that row, so setting ``velocity``
or ``omega`` between steps changes the motion the next step sees.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from dem.errors import DemError
from dem.geometry.base import Geometry
from dem.kernels import forces as K

if TYPE_CHECKING:
    from dem.simulation import Simulation


def _unit(vec, what: str) -> np.ndarray:
    a = np.asarray(vec, dtype=float).reshape(3)
    norm = float(np.linalg.norm(a))
    if not np.isfinite(norm) or norm == 0.0:
        raise DemError(f"{what}={list(a)} must be a finite non-zero vector")
    return a / norm


class AnalyticWall(Geometry):
    """Common part of Plane and Cylinder: a row of the wall table, translation and spin."""

    def __init__(self, name: str, material_type: int, kind: int):
        self.name = name
        self.material_type = int(material_type)
        self.row = np.zeros(K.W_WIDTH)
        self.row[K.W_KIND] = kind
        self.row[K.W_MTYPE] = material_type
        self.row[K.W_ACTIVE] = 1.0
        self.row[K.W_LO], self.row[K.W_HI] = -np.inf, np.inf
        self.index = -1  # column in the simulation's wall history, set by Simulation.add_geometry

    def wall_row(self) -> np.ndarray:
        return self.row

    @property
    def point(self) -> np.ndarray:
        """A point of the wall (plane) or of its axis (cylinder), m (a view: writable)."""
        return self.row[K.W_P:K.W_P + 3]

    @property
    def velocity(self) -> np.ndarray:
        """Translational velocity, m/s."""
        return self.row[K.W_V:K.W_V + 3]

    @velocity.setter
    def velocity(self, value) -> None:
        self.row[K.W_V:K.W_V + 3] = np.asarray(value, dtype=float).reshape(3)

    @property
    def omega(self) -> float:
        """Spin about the wall's axis (cylinder axis, plane normal) through ``point``, rad/s."""
        return float(self.row[K.W_OMEGA])

    @omega.setter
    def omega(self, value: float) -> None:
        self.row[K.W_OMEGA] = float(value)

    @property
    def active(self) -> bool:
        return bool(self.row[K.W_ACTIVE])

    @active.setter
    def active(self, value: bool) -> None:
        self.row[K.W_ACTIVE] = 1.0 if value else 0.0

    def update(self, time_s: float, dt_s: float) -> None:
        """Translate by velocity * dt (the simulation does this in its compiled step)."""
        self.row[K.W_P:K.W_P + 3] += dt_s * self.row[K.W_V:K.W_V + 3]

    def add_forces(self, sim: Simulation) -> None:
        """This wall's forces alone (the simulation normally computes all walls in one pass)."""
        if self.index < 0:
            raise DemError(f"wall '{self.name}' is not attached: call sim.add_geometry(wall) first")
        st, w = sim.state, self.index
        n = st.n
        K.add_wall_forces(st.x, st.v, st.omega, st.force, st.torque, st.radius, st.mass, st.mtype,
                          st.flags, self.row.reshape(1, -1), sim._hwt[:n, w:w + 1], sim._hwr[:n, w:w + 1],
                          sim.pair_table, sim.dt, sim.rolling_on, sim.cohesion_on)

    def state_dict(self) -> dict[str, Any]:
        return {"row": self.row.copy(), "name": self.name}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.row[:] = state["row"]


class Plane(AnalyticWall):
    """An infinite plane; particles live on the side the normal points to."""

    def __init__(self, point, normal, material_type: int, velocity=(0.0, 0.0, 0.0), omega_rad_s: float = 0.0,
                 name: str = "plane"):
        super().__init__(name, material_type, K.KIND_PLANE)
        self.row[K.W_P:K.W_P + 3] = np.asarray(point, dtype=float).reshape(3)
        self.row[K.W_N:K.W_N + 3] = _unit(normal, f"plane '{name}': normal")
        self.velocity = velocity
        self.omega = omega_rad_s

    @property
    def normal(self) -> np.ndarray:
        return self.row[K.W_N:K.W_N + 3]

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (m) of points from the plane, positive on the particles' side."""
        return (np.asarray(points) - self.point) @ self.normal
