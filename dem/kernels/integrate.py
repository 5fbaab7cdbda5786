"""Velocity Verlet for translation and rotation (the LIGGGHTS nve/sphere split).

kick_drift: v += F dt / 2m, omega += T dt / 2I, x += v dt (before the forces);
kick: the closing half kick (after the forces). FROZEN and BODY_MEMBER particles are skipped.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from dem.kernels.variants import serial_copy

SKIP = 3  # FROZEN | BODY_MEMBER
W_P, W_V = 2, 8


@njit(parallel=True, cache=True, nogil=True)
def kick_drift(x, v, omega, force, torque, mass, inertia, flags, x0, dt):  # pragma: no cover
    """Half kick and drift; returns the largest squared displacement since the last list build."""
    n = x.shape[0]
    dmax = 0.0
    for c in prange(16):
        dmax = max(dmax, kick_drift_range(c * n // 16, (c + 1) * n // 16, x, v, omega, force, torque, mass,
                                          inertia, flags, x0, dt))
    return dmax


@njit(cache=True, nogil=True)
def kick_drift_range(lo, hi, x, v, omega, force, torque, mass, inertia, flags, x0, dt):  # pragma: no cover
    """kick_drift for particles lo..hi-1 (the same arithmetic per particle)."""
    dmax = 0.0
    for i0 in range(lo, hi):
        i = np.uint32(i0)  # unsigned indices: no negative-index fix-up per access
        if not (flags[i] & SKIP):
            h = 0.5 * dt / mass[i]
            hw = 0.5 * dt / inertia[i]
            for d in range(3):
                v[i, d] += h * force[i, d]
                omega[i, d] += hw * torque[i, d]
                x[i, d] += dt * v[i, d]
        dx = x[i, 0] - x0[i, 0]
        dy = x[i, 1] - x0[i, 1]
        dz = x[i, 2] - x0[i, 2]
        dmax = max(dmax, dx * dx + dy * dy + dz * dz)
    return dmax


@njit(parallel=True, cache=True, nogil=True)
def kick(v, omega, force, torque, mass, inertia, flags, dt):  # pragma: no cover
    for i in prange(v.shape[0]):
        if not (flags[i] & SKIP):
            h = 0.5 * dt / mass[i]
            hw = 0.5 * dt / inertia[i]
            for d in range(3):
                v[i, d] += h * force[i, d]
                omega[i, d] += hw * torque[i, d]


@njit(cache=True, nogil=True)
def move_walls(walls, dt):  # pragma: no cover
    """Translate every built-in wall by its velocity (rotation about its own axis keeps the shape)."""
    for w in range(walls.shape[0]):
        for d in range(3):
            walls[w, W_P + d] += dt * walls[w, W_V + d]


kick_drift_serial = serial_copy(kick_drift)
kick_serial = serial_copy(kick)
