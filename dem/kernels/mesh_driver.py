"""The compiled step loop with triangle meshes in constant prescribed motion (no Python per step).

The same sequence and arithmetic as ``Simulation._python_step`` with the meshes' ``update`` and
``add_forces``: half kick + drift -> walls move -> each mesh pose advances (origin += v dt,
q <- exp(omega dt / 2) q, normalised) -> rebuild if needed -> pair and wall forces -> mesh forces
(double-buffered history) -> closing half kick. The results equal the Python loop bitwise.

``meshes`` is a tuple (one numba specialisation per number of meshes) of one tuple per mesh
(see ``TriangleMesh._pack``): body-frame vertices, faces, edges, normals,
its triangle grid, pose (origin 3, R 9), motion (v 3, omega 3), quaternion (4), history buffers,
chunk sums (N and N m on the mesh) and overflow flags, and ``scal`` = [grid cell (m), material
type, rolling, history parity, particles with an overflow so far].
"""

from __future__ import annotations

import math

from numba import njit

from dem.kernels.driver import C_REQUEST, rebuild, rebuild_serial
from dem.kernels.forces import (
    finish_forces,
    finish_forces_serial,
    half_kicks,
    pair_forces,
    pair_forces_serial,
    wall_shift,
)
from dem.kernels.integrate import kick, kick_drift, kick_drift_serial, kick_serial, move_walls
from dem.kernels.mesh_contact import CHUNK, mesh_forces, mesh_forces_serial
from dem.kernels.variants import serial_copy


@njit(cache=True, nogil=True)
def mesh_pose_step(pose, q, motion, dt):  # pragma: no cover - compiled
    """Advance a mesh pose by dt at constant velocities (the arithmetic of TriangleMesh.update)."""
    for d in range(3):
        pose[d] = pose[d] + motion[d] * dt
    wx, wy, wz = motion[3] * dt, motion[4] * dt, motion[5] * dt
    angle = math.sqrt(wx * wx + wy * wy + wz * wz)
    if angle > 0.0:
        s = math.sin(0.5 * angle) / angle
        a0, a1, a2, a3 = math.cos(0.5 * angle), s * wx, s * wy, s * wz
        b0, b1, b2, b3 = q[0], q[1], q[2], q[3]
        q0 = a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3
        q1 = a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2
        q2 = a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1
        q3 = a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0
        norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
        q[0], q[1], q[2], q[3] = q0 / norm, q1 / norm, q2 / norm, q3 / norm
    w, x, y, z = q[0], q[1], q[2], q[3]  # quat_to_matrix, row-major into pose[3:12]
    pose[3] = 1 - 2 * (y * y + z * z)
    pose[4] = 2 * (x * y - w * z)
    pose[5] = 2 * (x * z + w * y)
    pose[6] = 2 * (x * y + w * z)
    pose[7] = 1 - 2 * (x * x + z * z)
    pose[8] = 2 * (y * z - w * x)
    pose[9] = 2 * (x * z - w * y)
    pose[10] = 2 * (y * z + w * x)
    pose[11] = 1 - 2 * (x * x + y * y)


@njit(cache=True, nogil=True)
def advance_meshes(nsteps, x, v, omega, force, torque, radius, mass, inertia, mtype, flags, body_id,
                   nbr2, cnt2, ht2, hr2, tm2, x0, ctl, walls, wref, wmask, hwt, hwr, bounds, pp, gravity,
                   dt, skin, rolling, cohesion, fbuf, tbuf, meshes):  # pragma: no cover - compiled
    """Run up to nsteps steps; returns (steps completed, status): status 1 means a neighbour row
    overflowed in step ``steps completed`` after its drift and pose update (the caller grows K
    and finishes that step in Python)."""
    n = x.shape[0]
    half2 = 0.25 * skin * skin
    nch = (n + CHUNK - 1) // CHUNK
    hm, hw = half_kicks(mass, inertia, dt)
    for s in range(nsteps):
        d2 = kick_drift(x, v, omega, force, torque, mass, inertia, flags, x0[:n], dt)
        move_walls(walls, dt)
        for m in meshes:
            mesh_pose_step(m[9], m[11], m[10], dt)
        moved = d2 > half2 or wall_shift(walls, wref) > 0.5 * skin
        if (moved or ctl[C_REQUEST]) and rebuild(x, radius, flags, body_id, nbr2, cnt2, ht2, hr2, tm2, x0,
                                                 ctl, skin, walls, wref, wmask, hwt, hwr,
                                                 bounds) > nbr2.shape[2]:
            return s, 1
        p = ctl[0]
        pair_forces(x, v, omega, radius, mass, mtype, flags, nbr2[p, :n], cnt2[p, :n], ht2[p, :n], hr2[p, :n],
                    tm2[p, :n], bounds, pp, dt, rolling, cohesion, walls, wmask[:n], hwt[:n], hwr[:n],
                    force, torque, fbuf, tbuf)
        finish_forces(x, v, omega, force, torque, mass, hm, hw, flags, fbuf, tbuf, bounds, gravity, dt,
                      False, False, x0[:n])
        for m in meshes:
            scal = m[17]
            a = int(scal[3])
            b = 1 - a
            mesh_forces(n, x, v, omega, radius, mass, mtype, force, torque, m[0], m[1], m[2], m[3], m[4],
                        m[5], scal[0], m[6], m[7], m[8], m[9], m[10], int(scal[1]), pp, dt, scal[2] != 0.0,
                        m[12][a], m[13][a], m[14][a], m[12][b], m[13][b], m[14][b], m[15], m[16][:n])
            scal[3] = b
            over = 0.0
            for ch in range(nch):
                over += m[15][ch, 6]
            scal[4] += over
        kick(v, omega, force, torque, mass, inertia, flags, dt)
    return nsteps, 0


advance_meshes_serial = serial_copy(advance_meshes, {
    "kick_drift": kick_drift_serial, "rebuild": rebuild_serial, "pair_forces": pair_forces_serial,
    "finish_forces": finish_forces_serial, "kick": kick_serial, "mesh_forces": mesh_forces_serial})
