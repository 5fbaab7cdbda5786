"""Parcels in the general engine: rounded-box rigid bodies in contact with the simulation's
spheres, its planes and each other, as an Interaction (dem/interaction.py).

The PSM twin uses the same contact kernels inside its fused stepper (dem/kernels/psm_stepper.py);
this class brings parcels to any Simulation (a conveyor, a chute, a pile of parcels).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from dem.bodies import RigidBodies, RoundedBox
from dem.errors import DemError
from dem.geometry.plane import Plane
from dem.interaction import Interaction
from dem.kernels.rigid_contact import box_box_forces, box_plane_forces, box_sphere_forces, near_candidates

if TYPE_CHECKING:
    from dem.simulation import Simulation


def surface_samples(core_half_m: np.ndarray, spacing_m: float) -> np.ndarray:
    """Points on the surface of the core box (body frame), at most ``spacing_m`` apart."""
    h = np.asarray(core_half_m, dtype=np.float64)
    pts = []
    for axis in range(3):
        u, v = [k for k in range(3) if k != axis]
        nu = max(1, int(np.ceil(2 * h[u] / spacing_m)))
        nv = max(1, int(np.ceil(2 * h[v] / spacing_m)))
        gu, gv = np.meshgrid(np.linspace(-h[u], h[u], nu + 1), np.linspace(-h[v], h[v], nv + 1),
                             indexing="ij")
        for sign in (-1.0, 1.0):
            p = np.zeros((gu.size, 3))
            p[:, u], p[:, v], p[:, axis] = gu.ravel(), gv.ravel(), sign * h[axis]
            pts.append(p)
    return np.unique(np.round(np.vstack(pts), 12), axis=0)


class ParcelSet(Interaction):
    """Rounded-box parcels attached to a Simulation (gravity: the simulation's)."""

    name = "parcels"

    def __init__(self) -> None:
        self.bodies = RigidBodies()
        self.samples = np.zeros((0, 3))
        self.sample_start = np.zeros(1, np.int64)
        self.sphere_hist = np.zeros((0, 0, 6))
        self.plane_hist = np.zeros((0, 0, 8, 6))
        self.box_hist = np.zeros((0, 6))
        self.box_partner = np.zeros(0, np.int64)
        self._started = False

    def add(self, sim: Simulation, shape: RoundedBox, position_m, mtype: int | str,
            quat: np.ndarray | None = None, velocity=None) -> int:
        """Add a parcel with its centre at ``position_m``; returns its index."""
        mt = sim.materials.index(mtype)
        b = self.bodies.add_rounded_box(shape, np.asarray(position_m, dtype=np.float64), mt, quat)
        if velocity is not None:
            self.bodies.vel[b] = velocity
        pts = surface_samples(shape.core_half_m, shape.rounding_m)
        self.samples = np.ascontiguousarray(np.vstack([self.samples, pts]))
        self.sample_start = np.append(self.sample_start, len(self.samples)).astype(np.int64)
        self.box_hist = np.zeros((len(self.samples), 6))
        self.box_partner = np.full(len(self.samples), -1, np.int64)
        self.sphere_hist = np.zeros((len(self.bodies), 0, 6))
        self.plane_hist = np.zeros((len(self.bodies), 0, 8, 6))
        return b

    def _planes(self, sim: Simulation) -> np.ndarray:
        walls = [g for g in sim.geometries if isinstance(g, Plane)]
        rows = np.zeros((len(walls), 10))
        for k, w in enumerate(walls):
            rows[k, 0:3], rows[k, 3:6], rows[k, 6:9] = w.point, w.normal, w.velocity
            rows[k, 9] = w.material_type
        return rows

    def add_forces(self, sim: Simulation) -> None:
        st, bd = sim.state, self.bodies
        if len(bd) == 0:
            raise DemError("ParcelSet: no parcels; call ParcelSet.add before stepping")
        n = st.n
        if self.sphere_hist.shape[1] != n:  # particles were added: keep the history of the old ones
            grown = np.zeros((len(bd), n, 6))
            k = min(n, self.sphere_hist.shape[1])
            grown[:, :k] = self.sphere_hist[:, :k]
            self.sphere_hist = grown
        planes = self._planes(sim)
        if self.plane_hist.shape[1] != len(planes):
            self.plane_hist = np.zeros((len(bd), len(planes), 8, 6))
        cand = np.zeros((len(bd), n), np.int32)
        ncand = np.zeros(len(bd), np.int64)
        near_candidates(st.x, st.radius, bd.pos, bd.bound, 0.0, cand, ncand, self.sphere_hist)
        bd.force[:] = bd.mass[:, None] * sim.gravity
        bd.torque[:] = 0.0
        table = sim.pair_table
        box_sphere_forces(st.x, st.v, st.omega, st.radius, st.mass, st.mtype, st.flags, bd.pos, bd.quat,
                          bd.vel, bd.omega, bd.mass, bd.core, bd.rounding, bd.bound, bd.mtype, table,
                          self.sphere_hist, cand, ncand, sim.dt, st.force, st.torque, bd.force, bd.torque)
        box_plane_forces(bd.pos, bd.quat, bd.vel, bd.omega, bd.mass, bd.core, bd.rounding, bd.mtype, planes,
                         table, self.plane_hist, sim.dt, bd.force, bd.torque)
        box_box_forces(bd.pos, bd.quat, bd.vel, bd.omega, bd.mass, bd.core, bd.rounding, bd.bound, bd.mtype,
                       self.samples, self.sample_start, table, self.box_hist, self.box_partner, sim.dt,
                       bd.force, bd.torque)

    def integrate(self, sim: Simulation, dt_s: float) -> None:
        # leapfrog: the closing half kick of the last step and the opening one of the next
        self.bodies.kick(dt_s if self._started else 0.5 * dt_s)
        self._started = True
        self.bodies.drift(dt_s)

    def state_dict(self) -> dict[str, Any]:
        return {"bodies": self.bodies.state_dict(), "samples": self.samples.copy(),
                "sample_start": self.sample_start.copy(), "sphere_hist": self.sphere_hist.copy(),
                "plane_hist": self.plane_hist.copy(), "box_hist": self.box_hist.copy(),
                "box_partner": self.box_partner.copy(), "started": self._started}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.bodies.load_state_dict(state["bodies"])
        for k in ("samples", "sample_start", "sphere_hist", "plane_hist", "box_hist", "box_partner"):
            setattr(self, k, np.ascontiguousarray(state[k]))
        self._started = bool(state["started"])
