"""Compiled multi-sphere clumps: the body update of ``dem.bodies_clumps.ClumpSet`` without Python.

One step of the clumps, after the particles' force pass and closing half kick (where
``ClumpSet.integrate`` runs in ``Simulation._python_step``): each body sums its members' forces
and torques (body b owns the member rows ``first[b]:first[b+1]``, so a loop over bodies is
race-free), takes a kick of dt (dt/2 on its very first step: leapfrog), drifts (x += v dt, the
exact free-rotation splitting of dem.kernels.rigid), and places its members (x, v, omega). The
arithmetic is that of ClumpSet's NumPy path (RigidBodies.kick/drift, np.cross, the rotation
matrix of bodies._matrix), so the two agree to round-off.

``pack`` (``ClumpSet.pack()``): (pos (B,3) m, quat (B,4) body->space (w,x,y,z), vel (B,3) m/s,
ang_mom (B,3) kg m^2/s space frame, omega (B,3) rad/s, mass (B,) kg, inertia (B,3) kg m^2
principal, fixed (B,) uint8, first (B+1,) int64, members (M,) int64 particle indices, offsets
(M,3) m body frame, started (1,) int64).

dem/kernels/driver.py's step loops (serial, two regions per step, the thread team) take a pack
and run this update between the closing half kick and the next step's drift (the members' new
positions enter the displacement test of the neighbour list); an empty pack skips it.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from dem.kernels.rigid import q_rot, q_rot_inv
from dem.kernels.variants import serial_copy

PACK_FIELDS = ("pos", "quat", "vel", "ang_mom", "omega", "mass", "inertia", "fixed", "first", "members",
               "offsets", "started")


def empty_pack() -> tuple:
    """A pack with no bodies (the update is a no-op)."""
    z3 = np.zeros((0, 3))
    return (z3, np.zeros((0, 4)), z3.copy(), z3.copy(), z3.copy(), np.zeros(0), z3.copy(),
            np.zeros(0, np.uint8), np.zeros(1, np.int64), np.zeros(0, np.int64), z3.copy(),
            np.zeros(1, np.int64))


@njit(inline="always", cache=True)
def _axis_turn(q0, q1, q2, q3, p0, p1, p2, i0, i1, i2, k, h):  # pragma: no cover - compiled
    """rigid._axis_rotation on scalars (no temporary array): exact rotation about principal axis k
    for time h; returns the new quaternion and body-frame momentum."""
    pk = p0 if k == 0 else (p1 if k == 1 else p2)
    ik = i0 if k == 0 else (i1 if k == 1 else i2)
    theta = h * pk / ik
    c = math.cos(theta)
    s = math.sin(theta)
    # body momentum seen from the rotated frame turns by -theta (axes a = k+1, b = k+2 mod 3)
    if k == 0:
        p1, p2 = c * p1 + s * p2, -s * p1 + c * p2
    elif k == 1:
        p2, p0 = c * p2 + s * p0, -s * p2 + c * p0
    else:
        p0, p1 = c * p0 + s * p1, -s * p0 + c * p1
    ch = math.cos(0.5 * theta)
    sh = math.sin(0.5 * theta)
    e0 = sh if k == 0 else 0.0
    e1 = sh if k == 1 else 0.0
    e2 = sh if k == 2 else 0.0
    r0 = q0 * ch - q1 * e0 - q2 * e1 - q3 * e2
    r1 = q0 * e0 + q1 * ch + q2 * e2 - q3 * e1
    r2 = q0 * e1 - q1 * e2 + q2 * ch + q3 * e0
    r3 = q0 * e2 + q1 * e1 - q2 * e0 + q3 * ch
    return r0, r1, r2, r3, p0, p1, p2


@njit(inline="always", cache=True)
def _free_rotation(quat, ang_mom, inertia, b, h):  # pragma: no cover - compiled
    """rigid.free_rotation of body b in place: the five-rotation splitting over h."""
    q0, q1, q2, q3 = quat[b, 0], quat[b, 1], quat[b, 2], quat[b, 3]
    p0, p1, p2 = q_rot_inv(q0, q1, q2, q3, ang_mom[b, 0], ang_mom[b, 1], ang_mom[b, 2])
    i0, i1, i2 = inertia[b, 0], inertia[b, 1], inertia[b, 2]
    q0, q1, q2, q3, p0, p1, p2 = _axis_turn(q0, q1, q2, q3, p0, p1, p2, i0, i1, i2, 0, 0.5 * h)
    q0, q1, q2, q3, p0, p1, p2 = _axis_turn(q0, q1, q2, q3, p0, p1, p2, i0, i1, i2, 1, 0.5 * h)
    q0, q1, q2, q3, p0, p1, p2 = _axis_turn(q0, q1, q2, q3, p0, p1, p2, i0, i1, i2, 2, h)
    q0, q1, q2, q3, p0, p1, p2 = _axis_turn(q0, q1, q2, q3, p0, p1, p2, i0, i1, i2, 1, 0.5 * h)
    q0, q1, q2, q3, p0, p1, p2 = _axis_turn(q0, q1, q2, q3, p0, p1, p2, i0, i1, i2, 0, 0.5 * h)
    norm = math.sqrt(q0**2 + q1**2 + q2**2 + q3**2)
    quat[b, 0], quat[b, 1], quat[b, 2], quat[b, 3] = q0 / norm, q1 / norm, q2 / norm, q3 / norm


@njit(inline="always", cache=True)
def _one_body(b, pos, quat, vel, ang_mom, bomega, mass, inertia, fixed, first, members, offsets,
              x, v, omega, force, torque, pmass, gravity, hk, dt):  # pragma: no cover - compiled
    """Sum, kick (hk), drift (dt) and place body b (the NumPy path's arithmetic). The members'
    weights (pmass g, in force) act at the centre of mass: no torque from them (equal member
    masses of an asymmetric clump are not centred on it)."""
    fx = fy = fz = tx = ty = tz = 0.0
    bx, by, bz = pos[b, 0], pos[b, 1], pos[b, 2]
    for k in range(first[b], first[b + 1]):
        i = members[k]
        ax, ay, az = x[i, 0] - bx, x[i, 1] - by, x[i, 2] - bz
        gx, gy, gz = force[i, 0], force[i, 1], force[i, 2]
        fx += gx
        fy += gy
        fz += gz
        cx, cy, cz = gx - pmass[i] * gravity[0], gy - pmass[i] * gravity[1], gz - pmass[i] * gravity[2]
        tx += (ay * cz - az * cy) + torque[i, 0]
        ty += (az * cx - ax * cz) + torque[i, 1]
        tz += (ax * cy - ay * cx) + torque[i, 2]
    if not fixed[b]:
        m = mass[b]
        vel[b, 0] += hk * fx / m
        vel[b, 1] += hk * fy / m
        vel[b, 2] += hk * fz / m
        ang_mom[b, 0] += hk * tx
        ang_mom[b, 1] += hk * ty
        ang_mom[b, 2] += hk * tz
        for d in range(3):
            pos[b, d] += dt * vel[b, d]
        _free_rotation(quat, ang_mom, inertia, b, dt)
    q0, q1, q2, q3 = quat[b, 0], quat[b, 1], quat[b, 2], quat[b, 3]
    lx, ly, lz = q_rot_inv(q0, q1, q2, q3, ang_mom[b, 0], ang_mom[b, 1], ang_mom[b, 2])
    wx, wy, wz = q_rot(q0, q1, q2, q3, lx / inertia[b, 0], ly / inertia[b, 1], lz / inertia[b, 2])
    bomega[b, 0], bomega[b, 1], bomega[b, 2] = wx, wy, wz
    # the rotation matrix of bodies._matrix, applied row by row (as einsum does)
    r00, r01, r02 = 1 - 2 * (q2 * q2 + q3 * q3), 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)
    r10, r11, r12 = 2 * (q1 * q2 + q0 * q3), 1 - 2 * (q1 * q1 + q3 * q3), 2 * (q2 * q3 - q0 * q1)
    r20, r21, r22 = 2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), 1 - 2 * (q1 * q1 + q2 * q2)
    bx, by, bz = pos[b, 0], pos[b, 1], pos[b, 2]
    for k in range(first[b], first[b + 1]):
        i = members[k]
        ox, oy, oz = offsets[k, 0], offsets[k, 1], offsets[k, 2]
        ax = r00 * ox + r01 * oy + r02 * oz
        ay = r10 * ox + r11 * oy + r12 * oz
        az = r20 * ox + r21 * oy + r22 * oz
        x[i, 0], x[i, 1], x[i, 2] = bx + ax, by + ay, bz + az
        v[i, 0] = vel[b, 0] + (wy * az - wz * ay)
        v[i, 1] = vel[b, 1] + (wz * ax - wx * az)
        v[i, 2] = vel[b, 2] + (wx * ay - wy * ax)
        omega[i, 0], omega[i, 1], omega[i, 2] = wx, wy, wz


@njit(parallel=True, cache=True, nogil=True)
def clumps_step(pack, x, v, omega, force, torque, pmass, gravity, dt):  # pragma: no cover - compiled
    """One step of every clump in ``pack`` (see the module doc); members' force/torque are final
    (gravity included: pmass (N,) kg, gravity (3,) m/s^2)."""
    pos, quat, vel, ang_mom, bomega, mass, inertia, fixed, first, members, offsets, started = pack
    hk = dt if started[0] else 0.5 * dt  # leapfrog: the closing half kick and the next opening one
    for b in prange(pos.shape[0]):
        _one_body(b, pos, quat, vel, ang_mom, bomega, mass, inertia, fixed, first, members, offsets,
                  x, v, omega, force, torque, pmass, gravity, hk, dt)
    if pos.shape[0] > 0:
        started[0] = 1


@njit(cache=True, nogil=True)
def bodies_range(lo, hi, pack, x, v, omega, force, torque, pmass, gravity, hk, dt):  # pragma: no cover
    """The update of bodies lo..hi-1 of ``pack`` with kick hk (the thread team's share of
    clumps_step; the caller sets pack's ``started`` flag)."""
    pos, quat, vel, ang_mom, bomega, mass, inertia, fixed, first, members, offsets, started = pack
    for b in range(lo, hi):
        _one_body(b, pos, quat, vel, ang_mom, bomega, mass, inertia, fixed, first, members, offsets,
                  x, v, omega, force, torque, pmass, gravity, hk, dt)


clumps_step_serial = serial_copy(clumps_step)
