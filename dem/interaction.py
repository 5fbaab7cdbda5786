"""Extension point for physics beyond sphere-sphere and sphere-wall contact.

Bonds (the PSM film), rigid bodies (clumps, superquadric or rounded-box parcels) and the
like plug into a Simulation as Interactions: each step, after pair and wall forces and
before integration, ``add_forces`` adds into the particle (or body) force arrays; a body
integrator takes over the integration of the particles it owns (flag BODY_MEMBER) in
``integrate``. Their state goes into checkpoints through ``state_dict``.
"""

from __future__ import annotations

from abc import ABC
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dem.simulation import Simulation


class Interaction(ABC):
    """Extra forces and/or extra integrated degrees of freedom attached to a Simulation."""

    name: str

    def add_forces(self, sim: Simulation) -> None:
        """Add forces/torques after the pair and wall forces of the current step."""

    def integrate(self, sim: Simulation, dt_s: float) -> None:
        """Integrate the degrees of freedom this interaction owns (after the particles')."""

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bitwise after a restore."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what ``state_dict`` returned."""
