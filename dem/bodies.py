"""Rigid bodies with 6 degrees of freedom: parcels (rounded boxes) and multi-sphere clumps.

Why a rounded box for parcels and not the reference's superquadric (n1 = n2 = 10): the
rounded box (a core box dilated by a rounding radius) has an exact closed-form closest point
to a sphere (a clamp), flat faces, and continuous normals, so it needs no Newton iteration
and does not rock on the slightly bulged faces of an n = 10 superquadric; like the
superquadric it has no bumps that interlock (4.2.2). Parcels: 200 x 400 x 100 mm, 700 g,
centre of gravity at the origin (4.2.2); the inertia is that of a homogeneous box.

State arrays (B bodies): pos (B, 3) m, quat (B, 4) body->space (w, x, y, z), vel (B, 3) m/s,
ang_mom (B, 3) space-frame angular momentum kg m^2/s, omega (B, 3) rad/s (derived), mass (B,)
kg, inertia (B, 3) principal moments kg m^2, fixed (B,) uint8.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dem.errors import DemError
from dem.kernels.rigid import bodies_drift, bodies_kick, body_omega

_ARRAYS = ("pos", "quat", "vel", "ang_mom", "omega", "mass", "inertia", "fixed", "core", "rounding",
           "bound", "mtype", "force", "torque")


@dataclass(frozen=True)
class RoundedBox:
    """A cuboid contact surface with rounded edges (a parcel)."""

    size_m: tuple[float, float, float] = (0.4, 0.2, 0.1)
    """Outer edge lengths along the body's x, y, z (m); the reference parcel is 200 x 400 x 100 mm,
    laid here with its long side along the transport direction X."""
    mass_kg: float = 0.7
    """Mass (kg); centre of gravity at the geometric centre."""
    rounding_m: float = 0.01
    """Edge rounding radius (m)."""

    def check(self, where: str = "RoundedBox") -> None:
        problems = []
        if not all(s > 0 for s in self.size_m):
            problems.append(f"{where}.size_m={self.size_m} must all be > 0")
        if not self.mass_kg > 0:
            problems.append(f"{where}.mass_kg={self.mass_kg} must be > 0")
        if not 0 < self.rounding_m < 0.5 * min(self.size_m):
            problems.append(f"{where}.rounding_m={self.rounding_m} must be in (0, {0.5 * min(self.size_m)})")
        if problems:
            raise DemError("; ".join(problems))

    @property
    def core_half_m(self) -> np.ndarray:
        return 0.5 * np.asarray(self.size_m, dtype=np.float64) - self.rounding_m

    @property
    def inertia(self) -> np.ndarray:
        a, b, c = self.size_m
        m = self.mass_kg
        return m / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])


class RigidBodies:
    """A growable set of rigid bodies integrated by a symplectic splitting (kick-drift-kick)."""

    def __init__(self) -> None:
        self.pos = np.zeros((0, 3))
        self.quat = np.zeros((0, 4))
        self.vel = np.zeros((0, 3))
        self.ang_mom = np.zeros((0, 3))
        self.omega = np.zeros((0, 3))
        self.mass = np.zeros(0)
        self.inertia = np.zeros((0, 3))
        self.fixed = np.zeros(0, np.uint8)
        self.core = np.zeros((0, 3))  # rounded-box core half-extents (zeros for clumps)
        self.rounding = np.zeros(0)
        self.bound = np.zeros(0)  # bounding radius about the centre (m)
        self.mtype = np.zeros(0, np.int32)
        self.force = np.zeros((0, 3))
        self.torque = np.zeros((0, 3))

    def __len__(self) -> int:
        return len(self.mass)

    def add(self, position: np.ndarray, mass_kg: float, inertia: np.ndarray, mtype: int = 0,
            quat: np.ndarray | None = None, velocity: np.ndarray | None = None,
            omega: np.ndarray | None = None, core: np.ndarray | None = None, rounding: float = 0.0,
            bound: float = 0.0) -> int:
        """Append one body (principal inertia (3,) kg m^2); returns its index."""
        inertia = np.asarray(inertia, dtype=np.float64)
        if not mass_kg > 0 or inertia.shape != (3,) or np.any(inertia <= 0):
            raise DemError(f"RigidBodies.add: mass_kg={mass_kg} must be > 0 and inertia {inertia} three "
                           "positive principal moments (kg m^2)")
        q = np.array([1.0, 0, 0, 0]) if quat is None else np.asarray(quat, dtype=np.float64)
        q = q / np.linalg.norm(q)
        w = np.zeros(3) if omega is None else np.asarray(omega, dtype=np.float64)
        rows = {"pos": position, "quat": q, "vel": np.zeros(3) if velocity is None else velocity,
                "ang_mom": _rotate(q, inertia * _rotate(q, w, inverse=True)), "omega": w, "mass": mass_kg,
                "inertia": inertia, "fixed": 0, "core": np.zeros(3) if core is None else core,
                "rounding": rounding, "bound": bound, "mtype": mtype, "force": np.zeros(3),
                "torque": np.zeros(3)}
        for name, value in rows.items():
            arr = getattr(self, name)
            row = np.asarray(value, arr.dtype)[None]
            setattr(self, name, np.ascontiguousarray(np.concatenate([arr, row])))
        return len(self.mass) - 1

    def add_rounded_box(self, shape: RoundedBox, position: np.ndarray, mtype: int = 0,
                        quat: np.ndarray | None = None) -> int:
        shape.check()
        core = shape.core_half_m
        bound = float(np.linalg.norm(core) + shape.rounding_m)
        return self.add(np.asarray(position, dtype=np.float64), shape.mass_kg, shape.inertia, mtype, quat,
                        core=core, rounding=shape.rounding_m, bound=bound)

    def kick(self, h: float) -> None:
        bodies_kick(self.vel, self.ang_mom, self.mass, self.force, self.torque, self.fixed, h)

    def drift(self, h: float) -> None:
        bodies_drift(self.pos, self.quat, self.vel, self.ang_mom, self.inertia, self.omega, self.fixed, h)

    def refresh_omega(self) -> None:
        body_omega(self.quat, self.ang_mom, self.inertia, self.omega)

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy (J)."""
        trans = 0.5 * float(np.sum(self.mass * np.sum(self.vel**2, 1)))
        rot = 0.0
        for b in range(len(self)):
            lb = _rotate(self.quat[b], self.ang_mom[b], inverse=True)
            rot += 0.5 * float(np.sum(lb * lb / self.inertia[b]))
        return trans + rot

    def rotation_matrices(self) -> np.ndarray:
        """(B, 3, 3) body->space rotation matrices."""
        return np.array([_matrix(q) for q in self.quat]).reshape(-1, 3, 3)

    def state_dict(self) -> dict[str, Any]:
        return {name: getattr(self, name).copy() for name in _ARRAYS}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name in _ARRAYS:
            setattr(self, name, np.ascontiguousarray(state[name], dtype=getattr(self, name).dtype))


def _matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _rotate(q: np.ndarray, v: np.ndarray, inverse: bool = False) -> np.ndarray:
    m = _matrix(np.asarray(q, dtype=np.float64))
    return (m.T if inverse else m) @ np.asarray(v, dtype=np.float64)
