"""The contract between the simulation and a wall geometry (plane, cylinder, triangle mesh).

A geometry owns its shape, its prescribed motion and its contact history with the
particles; each step the simulation asks it to add its contact forces into the particle
force and torque arrays. Kernels that do the work live in ``dem/kernels/``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

    from dem.simulation import Simulation


class Geometry(ABC):
    """A wall the particles touch; its material type selects the particle-wall pair properties."""

    name: str
    material_type: int

    def update(self, time_s: float, dt_s: float) -> None:
        """Advance the prescribed motion from ``time_s`` to ``time_s + dt_s`` (default: fixed)."""

    @abstractmethod
    def add_forces(self, sim: Simulation) -> None:
        """Add this wall's contact forces and torques to ``sim.state`` (also updates its history)."""

    def wall_row(self) -> np.ndarray | None:
        """Built-in analytic walls (plane, cylinder) return their row of the compiled wall table.

        The simulation then computes their forces inside its compiled step (faster, no Python per
        step) and moves them itself; it calls ``update`` and ``add_forces`` only of geometries that
        return None here (the default: triangle meshes and any other Python-side geometry).
        """
        return None

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bitwise after a restore (pose, velocity, history)."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned."""
