"""Multi-sphere clumps (reference 3.4.2, Fig. 3.7): rigid conglomerates of overlapping spheres.

A ``ClumpTemplate`` holds the member spheres in the body's principal frame and the mass
properties of their union (overlaps counted once, by voxel integration). ``ClumpSet`` is an
Interaction: its members are ordinary particles flagged BODY_MEMBER with a shared body_id
(the pair kernel skips pairs inside one body; the sphere integrator skips members); after
each step it sums the members' forces and torques, advances the bodies (leapfrog, quaternion
orientation, exact free-rotation splitting) and sets the members' positions and velocities.

With ``compiled=True`` (the default) that update is dem/kernels/clumps.py: a Simulation whose only
Python-side part is one such ClumpSet runs ``step(n)`` as one compiled call. ``compiled=False``
keeps the NumPy update below (the slow, obviously correct twin the tests compare against).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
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

    def __init__(self, compiled: bool = True) -> None:
        self.compiled = compiled
        """Update the bodies in compiled code (inside Simulation.step's compiled loop when possible)."""
        self.bodies = RigidBodies()
        self.members = np.zeros(0, np.int64)  # particle index of every member
        self.member_body = np.zeros(0, np.int64)
        self.offsets = np.zeros((0, 3))  # body-frame offsets
        self.first = np.zeros(1, np.int64)  # members of body b: rows first[b]:first[b + 1]
        self._started = np.zeros(1, np.int64)  # 1 after the first update (its kick is dt/2)

    def __len__(self) -> int:
        return len(self.bodies)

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
        self.first = np.append(self.first, len(self.members))
        return b

    @staticmethod
    def _next_body_id(sim: Simulation) -> int:
        ids = sim.state.body_id
        return int(ids.max()) + 1 if len(ids) and ids.max() >= 0 else 0

    def pack(self) -> tuple:
        """The arrays of dem.kernels.clumps (views: the kernels update this set in place)."""
        b = self.bodies
        return (b.pos, b.quat, b.vel, b.ang_mom, b.omega, b.mass, b.inertia, b.fixed, self.first,
                self.members, self.offsets, self._started)

    def integrate(self, sim: Simulation, dt_s: float) -> None:
        if self.compiled:
            from dem.kernels.clumps import clumps_step_serial

            s = sim.state
            clumps_step_serial(self.pack(), s.x, s.v, s.omega, s.force, s.torque, s.mass, sim.gravity, dt_s)
            return
        self._integrate_numpy(sim, dt_s)

    def _integrate_numpy(self, sim: Simulation, dt_s: float) -> None:
        st = self.bodies
        s = sim.state
        f = s.force[self.members]
        arm = s.x[self.members] - st.pos[self.member_body]
        # the members' weights act at the centre of mass (no torque), as in kernels/clumps.py
        contact = f - s.mass[self.members, None] * sim.gravity
        tq = np.cross(arm, contact) + s.torque[self.members]
        st.force[:] = 0.0
        st.torque[:] = 0.0
        np.add.at(st.force, self.member_body, f)
        np.add.at(st.torque, self.member_body, tq)
        # leapfrog: the closing half kick of the last step and the opening one of the next
        st.kick(dt_s if self._started[0] else 0.5 * dt_s)
        self._started[0] = 1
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
                "started": bool(self._started[0])}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.bodies.load_state_dict(state["bodies"])
        self.members = np.asarray(state["members"], dtype=np.int64)
        self.member_body = np.asarray(state["member_body"], dtype=np.int64)
        self.offsets = np.asarray(state["offsets"], dtype=np.float64)
        counts = np.bincount(self.member_body, minlength=len(self.bodies))
        self.first = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self._started = np.array([int(bool(state["started"]))], np.int64)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products a * b of (..., 4) quaternions (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def random_orientations(n: int, rng: np.random.Generator, max_tilt_rad: float = math.pi / 4) -> np.ndarray:
    """(n, 4) orientations of a rod along the body x axis: random azimuth about z, a tilt out of the
    horizontal uniform in +-max_tilt_rad, random roll about its own axis."""
    half = 0.5 * np.stack([rng.uniform(0, 2 * math.pi, n), rng.uniform(-max_tilt_rad, max_tilt_rad, n),
                           rng.uniform(0, 2 * math.pi, n)], -1)
    z0 = np.zeros(n)
    qz = np.stack([np.cos(half[:, 0]), z0, z0, np.sin(half[:, 0])], -1)
    qy = np.stack([np.cos(half[:, 1]), z0, np.sin(half[:, 1]), z0], -1)
    qx = np.stack([np.cos(half[:, 2]), np.sin(half[:, 2]), z0, z0], -1)
    return _quat_mul(qz, _quat_mul(qy, qx))


def random_clumps(template: ClumpTemplate, n: int, lo, hi, seed: int = 0,
                  inside: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
                  max_tilt_rad: float = math.pi / 4, tries: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Up to n clumps that do not overlap, centres in the box lo..hi (m), placed one after another
    (random sequential insertion; a clump gives up after ``tries`` rejected draws, and the filling
    stops once 20 clumps in a row gave up). ``inside(member_centres (k, 3), radii (k,))`` -> bool (k,)
    rejects members outside a container. Returns centres (m, 3) m and orientations (m, 4)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if not (n >= 0 and np.all(hi >= lo)):
        raise DemError(f"random_clumps: need n >= 0 (got {n}) and hi >= lo (got {lo}..{hi}) m")
    rng = np.random.default_rng(seed)
    r = template.radii_m
    reach = float(np.max(np.linalg.norm(template.offsets_m, axis=1) + r))
    centres: list[np.ndarray] = []
    quats: list[np.ndarray] = []
    placed = np.zeros((0, len(r), 3))  # member centres of the placed clumps
    failures = 0
    while len(centres) < n and failures < 20:
        cand = rng.uniform(lo, hi, (tries, 3))
        qs = random_orientations(tries, rng, max_tilt_rad)
        for c, q in zip(cand, qs, strict=True):
            xm = c + template.offsets_m @ _matrix(q).T
            if inside is not None and not np.all(inside(xm, r)):
                continue
            if len(centres):
                near = np.sum((np.asarray(centres) - c) ** 2, 1) < (2 * reach) ** 2
                if np.any(near):
                    d = np.linalg.norm(placed[near][:, :, None, :] - xm[None, None, :, :], axis=-1)
                    if np.any(d < r[None, :, None] + r[None, None, :]):
                        continue
            centres.append(c)
            quats.append(q)
            placed = np.concatenate([placed, xm[None]])
            failures = 0
            break
        else:
            failures += 1
    return np.asarray(centres).reshape(-1, 3), np.asarray(quats).reshape(-1, 4)


def add_clumps(sim: Simulation, template: ClumpTemplate, centres_m: np.ndarray, quats: np.ndarray,
               mtype: int | str = 0, compiled: bool = True) -> ClumpSet:
    """A new ClumpSet of clumps at rest at ``centres_m`` (m) with orientations ``quats``, attached to sim."""
    cs = ClumpSet(compiled=compiled)
    for c, q in zip(np.asarray(centres_m, float), np.asarray(quats, float), strict=True):
        cs.add(sim, template, c, mtype, quat=q)
    sim.add_interaction(cs)
    return cs


def clump_set(sim: Simulation) -> ClumpSet | None:
    """The simulation's ClumpSet, if it has one."""
    return next((it for it in sim.interactions if isinstance(it, ClumpSet)), None)


def checkpoint_interactions(path) -> list[Interaction]:
    """Fresh interactions for ``Simulation.load(path, interactions=...)`` of a checkpoint that holds
    only ClumpSets (or none); other interactions must be built by their scene."""
    import json

    with np.load(path, allow_pickle=False) as z:
        names = json.loads(str(z["meta"]))["interactions"]
    if any(name != ClumpSet.__name__ for name in names):
        raise DemError(f"{path}: holds interactions {names}; only ClumpSets are rebuilt here")
    return [ClumpSet() for _ in names]


def clumps_below(sim: Simulation, cs: ClumpSet, top_m: float) -> np.ndarray:
    """Bool (B,): the clumps whose every member's top (z + r) is at most top_m (m)."""
    s = sim.state
    tops = (s.x[cs.members, 2] + s.radius[cs.members])
    return np.array([tops[cs.first[b]:cs.first[b + 1]].max() <= top_m for b in range(len(cs))], bool)


@functools.lru_cache(maxsize=16)
def pellet_template(radius_m: float, density_kg_m3: float) -> ClumpTemplate:
    """The wood pellet of Table 5.1 / 5.2.1: four spheres of radius_m in a row, spaced radius_m
    (a rod 5 radius_m long), of the given particle density (kg/m^3)."""
    return ClumpTemplate.wood_pellet(radius_m=radius_m, density_kg_m3=density_kg_m3)


def fill_with_pellets(sim: Simulation, radius_m: float, density_kg_m3: float, lo, hi, seed: int,
                      inside: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
                      n: int = 10**6) -> ClumpSet:
    """Up to n wood pellets (``pellet_template``) at random, not overlapping, in lo..hi (m) and
    ``inside`` a container, as material type 'particle'; see random_clumps."""
    t = pellet_template(float(radius_m), float(density_kg_m3))
    centres, quats = random_clumps(t, n, lo, hi, seed, inside)
    return add_clumps(sim, t, centres, quats, "particle")


def keep_whole_clumps(src: Simulation, dst: Simulation, keep: np.ndarray) -> ClumpSet:
    """Copy into dst, at rest, the clumps of src whose members are all kept (keep: bool per
    particle). All clumps of src must share one template (as the calibration beds do)."""
    cs = clump_set(src)
    if cs is None or len(cs) == 0:
        raise DemError("keep_whole_clumps: the source simulation has no clumps")
    whole = np.array([bool(np.all(keep[cs.members[cs.first[b]:cs.first[b + 1]]])) for b in range(len(cs))])
    k = int(cs.first[1])
    t = ClumpTemplate(cs.offsets[:k], src.state.radius[cs.members[:k]].copy(), float(cs.bodies.mass[0]),
                      cs.bodies.inertia[0].copy())
    mtype = int(src.state.mtype[cs.members[0]])
    return add_clumps(dst, t, cs.bodies.pos[whole], cs.bodies.quat[whole], mtype)


def bed_matches(sim: Simulation, shape: str) -> bool:
    """Whether a (cached) bed is made of what a material of Table 5.1's ``shape`` needs: clumps for
    'multi-sphere', plain spheres otherwise."""
    cs = clump_set(sim)
    has = cs is not None and len(cs) > 0
    return has == (shape == "multi-sphere")
