"""Multi-sphere clumps (reference 3.4.2, Fig. 3.7): rigid conglomerates of overlapping spheres.

A ``ClumpTemplate`` holds the member spheres in the body's principal frame and the mass
properties of their union (overlaps counted once, by voxel integration). ``ClumpSet`` is an
Interaction: its members are ordinary particles flagged BODY_MEMBER with a shared body_id
(the pair kernel skips pairs inside one body; the sphere integrator skips members); after
each step it sums the members' forces and torques, advances the bodies (leapfrog, quaternion
orientation, exact free-rotation splitting) and sets the members' positions and velocities.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from dem.bodies import RigidBodies, _matrix
from dem.errors import DemError
from dem.interaction import Interaction
from dem.state import BODY_MEMBER

if TYPE_CHECKING:
    from dem.simulation import Simulation


@dataclass(frozen=True)
class ClumpTemplate:
    """Member spheres (body frame, principal axes, centre of mass at the origin) and mass properties."""

    offsets_m: np.ndarray
    radii_m: np.ndarray
    mass_kg: float
    inertia: np.ndarray  # principal moments (kg m^2)

    @classmethod
    def from_spheres(cls, centres_m: np.ndarray, radii_m: np.ndarray, density_kg_m3: float,
                     voxels: int = 64) -> ClumpTemplate:
        """Mass properties of the union of the spheres (voxel integration, ``voxels`` per axis)."""
        c = np.asarray(centres_m, dtype=np.float64).reshape(-1, 3)
        r = np.broadcast_to(np.asarray(radii_m, dtype=np.float64), (len(c),)).copy()
        if len(c) == 0 or np.any(r <= 0) or not density_kg_m3 > 0:
            raise DemError(f"ClumpTemplate: need at least one sphere, radii > 0 (got {r}) and "
                           f"density_kg_m3 > 0 (got {density_kg_m3})")
        lo, hi = (c - r[:, None]).min(0), (c + r[:, None]).max(0)
        h = (hi - lo) / voxels
        axes = [lo[k] + (np.arange(voxels) + 0.5) * h[k] for k in range(3)]
        g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        inside = np.zeros(len(g), bool)
        for ck, rk in zip(c, r, strict=True):
            inside |= np.sum((g - ck) ** 2, 1) <= rk * rk
        p = g[inside]
        dm = density_kg_m3 * float(np.prod(h))
        mass = dm * len(p)
        com = p.mean(0)
        q = p - com
        tensor = dm * (np.eye(3) * np.sum(q * q) - q.T @ q)
        moments, axes_m = np.linalg.eigh(tensor)
        if np.linalg.det(axes_m) < 0:
            axes_m[:, 0] *= -1
        offsets = (c - com) @ axes_m  # member centres in the principal frame
        return cls(offsets, r, mass, moments)

    @classmethod
    def wood_pellet(cls, radius_m: float = 2e-3, spacing_m: float | None = None,
                    density_kg_m3: float = 1200.0) -> ClumpTemplate:
        """Four overlapping spheres in a row (5.2.1); pellets are 4 mm thick, so r = 2 mm."""
        s = radius_m if spacing_m is None else spacing_m
        centres = np.zeros((4, 3))
        centres[:, 0] = (np.arange(4) - 1.5) * s
        return cls.from_spheres(centres, np.full(4, radius_m), density_kg_m3)


class ClumpSet(Interaction):
    """Rigid multi-sphere bodies inside a Simulation."""

    name = "clumps"

    def __init__(self) -> None:
        self.bodies = RigidBodies()
        self.members = np.zeros(0, np.int64)  # particle index of every member
        self.member_body = np.zeros(0, np.int64)
        self.offsets = np.zeros((0, 3))  # body-frame offsets
        self._started = False

    def add(self, sim: Simulation, template: ClumpTemplate, position_m: np.ndarray, mtype: int | str = 0,
            quat: np.ndarray | None = None, velocity: np.ndarray | None = None,
            omega: np.ndarray | None = None) -> int:
        """Add a clump with its centre of mass at ``position_m``, orientation ``quat``; returns its index."""
        reach = float(np.max(np.linalg.norm(template.offsets_m, axis=1) + template.radii_m))
        b = self.bodies.add(np.asarray(position_m, dtype=np.float64), template.mass_kg, template.inertia,
                            quat=quat, velocity=velocity, omega=omega, bound=reach)
        k = len(template.radii_m)
        rot = _matrix(self.bodies.quat[b])
        x = self.bodies.pos[b] + template.offsets_m @ rot.T
        v = self.bodies.vel[b] + np.cross(self.bodies.omega[b], x - self.bodies.pos[b])
        body_id = np.full(k, self._next_body_id(sim), np.int32)
        # member masses sum to the body's, so per-particle gravity sums to the body's weight
        idx = sim.add_particles(x, template.radii_m, mtype, v=v, omega=np.tile(self.bodies.omega[b], (k, 1)),
                                mass=np.full(k, template.mass_kg / k),
                                flags=np.full(k, BODY_MEMBER, np.uint8), body_id=body_id)
        self.members = np.concatenate([self.members, idx])
        self.member_body = np.concatenate([self.member_body, np.full(k, b)])
        self.offsets = np.concatenate([self.offsets, template.offsets_m])
        return b

    @staticmethod
    def _next_body_id(sim: Simulation) -> int:
        ids = sim.state.body_id
        return int(ids.max()) + 1 if len(ids) and ids.max() >= 0 else 0

    def integrate(self, sim: Simulation, dt_s: float) -> None:
        st = self.bodies
        s = sim.state
        f = s.force[self.members]
        arm = s.x[self.members] - st.pos[self.member_body]
        tq = np.cross(arm, f) + s.torque[self.members]
        st.force[:] = 0.0
        st.torque[:] = 0.0
        np.add.at(st.force, self.member_body, f)
        np.add.at(st.torque, self.member_body, tq)
        # leapfrog: the closing half kick of the last step and the opening one of the next
        st.kick(dt_s if self._started else 0.5 * dt_s)
        self._started = True
        st.drift(dt_s)
        self._place_members(sim)

    def _place_members(self, sim: Simulation) -> None:
        st = self.bodies
        rot = st.rotation_matrices()[self.member_body]
        arm = np.einsum("mij,mj->mi", rot, self.offsets)
        s = sim.state
        s.x[self.members] = st.pos[self.member_body] + arm
        s.v[self.members] = st.vel[self.member_body] + np.cross(st.omega[self.member_body], arm)
        s.omega[self.members] = st.omega[self.member_body]

    def kinetic_energy(self) -> float:
        return self.bodies.kinetic_energy()

    def state_dict(self) -> dict[str, Any]:
        return {"bodies": self.bodies.state_dict(), "members": self.members.copy(),
                "member_body": self.member_body.copy(), "offsets": self.offsets.copy(),
                "started": self._started}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.bodies.load_state_dict(state["bodies"])
        self.members = np.asarray(state["members"], dtype=np.int64)
        self.member_body = np.asarray(state["member_body"], dtype=np.int64)
        self.offsets = np.asarray(state["offsets"], dtype=np.float64)
        self._started = bool(state["started"])
