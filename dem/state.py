"""Particle state as a structure of arrays (float64), growable, readable without copies.

The properties (``x``, ``v``, ...) are views of the first ``n`` rows of the capacity-sized
buffers: writing into them writes the state. A view goes stale when the capacity grows
(``add`` may reallocate), so take views again after adding particles.
"""

from __future__ import annotations

import numpy as np

FROZEN = np.uint8(1)  # fixed in place, still in contact
BODY_MEMBER = np.uint8(2)  # integrated by its rigid body, not by the sphere integrator

_VEC = ("x", "v", "omega", "force", "torque")
_SCALAR = {"radius": np.float64, "mass": np.float64, "inertia": np.float64, "mtype": np.int32,
           "flags": np.uint8, "body_id": np.int32}


class ParticleState:
    """Positions x (m), velocities v (m/s), spins omega (rad/s), force (N), torque (N m),
    radius (m), mass (kg), inertia (kg m^2, sphere: 2/5 m r^2), mtype, flags, body_id (-1 none)."""

    def __init__(self, capacity: int = 1024):
        self.n = 0
        self._buf: dict[str, np.ndarray] = {}
        self._alloc(max(int(capacity), 16))

    def _alloc(self, capacity: int) -> None:
        old = self._buf
        new: dict[str, np.ndarray] = {}
        for name in _VEC:
            new[name] = np.zeros((capacity, 3))
        for name, dtype in _SCALAR.items():
            new[name] = np.zeros(capacity, dtype=dtype)
        new["body_id"][:] = -1
        for name, arr in old.items():
            new[name][: self.n] = arr[: self.n]
        self._buf = new
        self.capacity = capacity

    def reserve(self, capacity: int) -> None:
        """Grow the buffers to hold at least ``capacity`` particles (amortised doubling)."""
        if capacity > self.capacity:
            self._alloc(max(capacity, 2 * self.capacity))

    def add(self, x: np.ndarray, radius: np.ndarray, mass: np.ndarray, mtype: np.ndarray,
            v: np.ndarray | None = None, omega: np.ndarray | None = None,
            flags: np.ndarray | None = None, body_id: np.ndarray | None = None) -> np.ndarray:
        """Append particles; returns their indices. Inertia is that of a solid sphere."""
        k = len(radius)
        self.reserve(self.n + k)
        sl = slice(self.n, self.n + k)
        b = self._buf
        b["x"][sl] = x
        b["v"][sl] = 0.0 if v is None else v
        b["omega"][sl] = 0.0 if omega is None else omega
        b["force"][sl] = 0.0
        b["torque"][sl] = 0.0
        b["radius"][sl] = radius
        b["mass"][sl] = mass
        b["inertia"][sl] = 0.4 * np.asarray(mass) * np.asarray(radius) ** 2
        b["mtype"][sl] = mtype
        b["flags"][sl] = 0 if flags is None else flags
        b["body_id"][sl] = -1 if body_id is None else body_id
        self.n += k
        return np.arange(sl.start, sl.stop)

    def view(self, name: str) -> np.ndarray:
        return self._buf[name][: self.n]

    x = property(lambda self: self.view("x"))
    v = property(lambda self: self.view("v"))
    omega = property(lambda self: self.view("omega"))
    force = property(lambda self: self.view("force"))
    torque = property(lambda self: self.view("torque"))
    radius = property(lambda self: self.view("radius"))
    mass = property(lambda self: self.view("mass"))
    inertia = property(lambda self: self.view("inertia"))
    mtype = property(lambda self: self.view("mtype"))
    flags = property(lambda self: self.view("flags"))
    body_id = property(lambda self: self.view("body_id"))

    def __len__(self) -> int:
        return self.n

    def kinetic_energy(self) -> tuple[float, float]:
        """(translational, rotational) kinetic energy in J of the non-frozen particles."""
        free = (self.flags & FROZEN) == 0
        m, v, w, inertia = self.mass[free], self.v[free], self.omega[free], self.inertia[free]
        return 0.5 * float(np.sum(m * np.sum(v * v, 1))), 0.5 * float(np.sum(inertia * np.sum(w * w, 1)))

    def arrays(self) -> dict[str, np.ndarray]:
        """Copies of every array (for checkpoints)."""
        return {name: self.view(name).copy() for name in self._buf}

    def load_arrays(self, arrays: dict[str, np.ndarray]) -> None:
        n = len(arrays["radius"])
        self.n = 0
        self._buf = {}
        self._alloc(max(n, 16))
        self.n = n
        for name in self._buf:
            self._buf[name][:n] = arrays[name]
