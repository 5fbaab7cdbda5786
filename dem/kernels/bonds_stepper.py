"""A velocity-Verlet loop for bonded spheres alone (no sphere-sphere contact), in one numba call.

Used by the bond tests and as the film part of the PSM stepper: many steps per Python call,
because at RL-speed time steps the Python overhead of one call per step would dominate.
Frozen particles (flag bit 1) feel no force: they move with their prescribed velocity (usually 0).
"""

from __future__ import annotations

import numba as nb

from dem.kernels.bonds import bond_forces


@nb.njit(cache=True, nogil=True)
def bonded_forces(x, v, omega, mass, inertia, flags, ext_force, bonds, rest, coef, hist, broken, p,
                  gx, gy, gz, damping_per_s, dt, force, torque):
    """Zero and recompute force/torque: bonds + gravity + ext_force - damping * m v."""
    n = x.shape[0]
    for a in range(n):
        for k in range(3):
            force[a, k] = ext_force[a, k]
            torque[a, k] = 0.0
    nbr = bond_forces(x, v, omega, bonds, rest, coef, hist, broken, p, dt, force, torque)
    for a in range(n):
        m = mass[a]
        force[a, 0] += m * gx - damping_per_s * m * v[a, 0]
        force[a, 1] += m * gy - damping_per_s * m * v[a, 1]
        force[a, 2] += m * gz - damping_per_s * m * v[a, 2]
        for k in range(3):
            torque[a, k] -= damping_per_s * inertia[a] * omega[a, k]
    return nbr


@nb.njit(cache=True, nogil=True)
def half_kick(v, omega, mass, inertia, flags, force, torque, dt):
    """v += F dt / 2m, omega += T dt / 2I for particles that are not frozen."""
    half_kick_range(0, v.shape[0], v, omega, mass, inertia, flags, force, torque, dt)


@nb.njit(cache=True, nogil=True)
def half_kick_range(lo, hi, v, omega, mass, inertia, flags, force, torque, dt):
    """``half_kick`` for the particles lo <= a < hi."""
    for a in range(lo, hi):
        if flags[a] & 1:
            continue
        f = 0.5 * dt / mass[a]
        g = 0.5 * dt / inertia[a]
        for k in range(3):
            v[a, k] += f * force[a, k]
            omega[a, k] += g * torque[a, k]


@nb.njit(cache=True, nogil=True)
def drift(x, v, flags, dt):
    """x += v dt for all particles: frozen ones move with their prescribed velocity (usually 0)."""
    drift_range(0, x.shape[0], x, v, dt)


@nb.njit(cache=True, nogil=True)
def drift_range(lo, hi, x, v, dt):
    """``drift`` for the particles lo <= a < hi."""
    for a in range(lo, hi):
        for k in range(3):
            x[a, k] += v[a, k] * dt


@nb.njit(cache=True, nogil=True)
def run_bonded(nsteps, x, v, omega, mass, inertia, flags, ext_force, bonds, rest, coef, hist, broken, p,
               gx, gy, gz, damping_per_s, dt, force, torque):
    """Advance ``nsteps`` steps; ``force``/``torque`` must hold the forces of the current state
    (call ``bonded_forces`` once first). Returns the number of bonds broken."""
    nbr = 0
    for _ in range(nsteps):
        half_kick(v, omega, mass, inertia, flags, force, torque, dt)
        drift(x, v, flags, dt)
        nbr += bonded_forces(x, v, omega, mass, inertia, flags, ext_force, bonds, rest, coef, hist, broken, p,
                             gx, gy, gz, damping_per_s, dt, force, torque)
        half_kick(v, omega, mass, inertia, flags, force, torque, dt)
    return nbr
