"""Rigid bodies: quaternion kinematics, a symplectic 6-DOF integrator, and contact geometry of
rounded boxes (parcels) and convex triangle meshes (the end-effector) with spheres.

Orientation q = (w, x, y, z) maps body to space coordinates. Angular momentum is kept in the
space frame; the free rotation uses the splitting of Dullweber, Leimkuhler and McLachlan
(1997): five exact rotations about the principal axes (x h/2, y h/2, z h, y h/2, x h/2),
which conserves the angular momentum exactly and the energy to O(h^2) without drift.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(inline="always", cache=True)
def q_rot(q0, q1, q2, q3, x, y, z):
    """Rotate (x, y, z) from body to space by the unit quaternion q."""
    tx = 2.0 * (q2 * z - q3 * y)
    ty = 2.0 * (q3 * x - q1 * z)
    tz = 2.0 * (q1 * y - q2 * x)
    return (x + q0 * tx + (q2 * tz - q3 * ty),
            y + q0 * ty + (q3 * tx - q1 * tz),
            z + q0 * tz + (q1 * ty - q2 * tx))


@nb.njit(inline="always", cache=True)
def q_rot_inv(q0, q1, q2, q3, x, y, z):
    """Rotate (x, y, z) from space to body."""
    return q_rot(q0, -q1, -q2, -q3, x, y, z)


@nb.njit(cache=True, nogil=True)
def _axis_rotation(q, pib, inertia, k, h):
    """Exact free rotation about principal axis k for time h (body momentum pib, in place)."""
    theta = h * pib[k] / inertia[k]
    c = math.cos(theta)
    s = math.sin(theta)
    a = (k + 1) % 3
    b = (k + 2) % 3
    # body momentum seen from the rotated frame turns by -theta
    pa = c * pib[a] + s * pib[b]
    pb = -s * pib[a] + c * pib[b]
    pib[a] = pa
    pib[b] = pb
    ch = math.cos(0.5 * theta)
    sh = math.sin(0.5 * theta)
    e = np.zeros(3)
    e[k] = sh
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    # q <- q * (ch, e)
    q[0] = q0 * ch - q1 * e[0] - q2 * e[1] - q3 * e[2]
    q[1] = q0 * e[0] + q1 * ch + q2 * e[2] - q3 * e[1]
    q[2] = q0 * e[1] - q1 * e[2] + q2 * ch + q3 * e[0]
    q[3] = q0 * e[2] + q1 * e[1] - q2 * e[0] + q3 * ch


@nb.njit(cache=True, nogil=True)
def free_rotation(q, ang_mom, inertia, h):
    """Advance orientation q (4,) for time h under constant space angular momentum (3,)."""
    pib = np.empty(3)
    pib[0], pib[1], pib[2] = q_rot_inv(q[0], q[1], q[2], q[3], ang_mom[0], ang_mom[1], ang_mom[2])
    _axis_rotation(q, pib, inertia, 0, 0.5 * h)
    _axis_rotation(q, pib, inertia, 1, 0.5 * h)
    _axis_rotation(q, pib, inertia, 2, h)
    _axis_rotation(q, pib, inertia, 1, 0.5 * h)
    _axis_rotation(q, pib, inertia, 0, 0.5 * h)
    norm = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    for k in range(4):
        q[k] /= norm


@nb.njit(cache=True, nogil=True)
def body_omega(quat, ang_mom, inertia, omega):
    """Space-frame angular velocity omega = R I^-1 R^T L of every body (into ``omega``)."""
    for b in range(quat.shape[0]):
        q0, q1, q2, q3 = quat[b, 0], quat[b, 1], quat[b, 2], quat[b, 3]
        lx, ly, lz = q_rot_inv(q0, q1, q2, q3, ang_mom[b, 0], ang_mom[b, 1], ang_mom[b, 2])
        omega[b, 0], omega[b, 1], omega[b, 2] = q_rot(q0, q1, q2, q3, lx / inertia[b, 0],
                                                      ly / inertia[b, 1], lz / inertia[b, 2])


@nb.njit(cache=True, nogil=True)
def bodies_kick(vel, ang_mom, mass, force, torque, fixed, h):
    """v += F h / m, L += T h for bodies that are not fixed."""
    for b in range(vel.shape[0]):
        if fixed[b]:
            continue
        for k in range(3):
            vel[b, k] += h * force[b, k] / mass[b]
            ang_mom[b, k] += h * torque[b, k]


@nb.njit(cache=True, nogil=True)
def bodies_drift(pos, quat, vel, ang_mom, inertia, omega, fixed, h):
    """x += v h and the free rotation over h; then refresh omega."""
    for b in range(pos.shape[0]):
        if fixed[b]:
            continue
        for k in range(3):
            pos[b, k] += h * vel[b, k]
        free_rotation(quat[b], ang_mom[b], inertia[b], h)
    body_omega(quat, ang_mom, inertia, omega)


@nb.njit(inline="always", cache=True)
def sphere_rounded_box(px, py, pz, rs, bx, by, bz, q0, q1, q2, q3, hx, hy, hz, rr):
    """Contact of a sphere (centre p, radius rs) with a rounded box (centre b, orientation q,
    core half-extents h, rounding radius rr: the box's outer half-extents are h + rr).

    Returns (delta, nx, ny, nz, rcurv): overlap (m, <= 0: apart), unit normal from the box to
    the sphere (space frame) and the box's surface curvature radius at the contact (inf on a
    face, rr on an edge or a corner). Exact: a rounded box is the core box dilated by rr.
    """
    lx, ly, lz = q_rot_inv(q0, q1, q2, q3, px - bx, py - by, pz - bz)
    cx = min(max(lx, -hx), hx)
    cy = min(max(ly, -hy), hy)
    cz = min(max(lz, -hz), hz)
    nclamp = (cx != lx) + (cy != ly) + (cz != lz)
    dx, dy, dz = lx - cx, ly - cy, lz - cz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if nclamp == 0 or dist < 1e-12:
        # centre inside the core: push out through the nearest face
        gx, gy, gz = hx - abs(lx), hy - abs(ly), hz - abs(lz)
        if gx <= gy and gx <= gz:
            dist, dx, dy, dz = -gx, math.copysign(1.0, lx), 0.0, 0.0
        elif gy <= gz:
            dist, dx, dy, dz = -gy, 0.0, math.copysign(1.0, ly), 0.0
        else:
            dist, dx, dy, dz = -gz, 0.0, 0.0, math.copysign(1.0, lz)
        nx, ny, nz = q_rot(q0, q1, q2, q3, dx, dy, dz)
        return rs + rr - dist, nx, ny, nz, math.inf
    nx, ny, nz = q_rot(q0, q1, q2, q3, dx / dist, dy / dist, dz / dist)
    return rs + rr - dist, nx, ny, nz, (math.inf if nclamp == 1 else rr)


@nb.njit(inline="always", cache=True)
def _closest_on_triangle(px, py, pz, ax, ay, az, bx, by, bz, cx, cy, cz):
    """Closest point to p on triangle abc (Ericson, Real-Time Collision Detection 5.1.5)."""
    abx, aby, abz = bx - ax, by - ay, bz - az
    acx, acy, acz = cx - ax, cy - ay, cz - az
    apx, apy, apz = px - ax, py - ay, pz - az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        return ax, ay, az
    bpx, bpy, bpz = px - bx, py - by, pz - bz
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        return bx, by, bz
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        t = d1 / (d1 - d3)
        return ax + t * abx, ay + t * aby, az + t * abz
    cpx, cpy, cpz = px - cx, py - cy, pz - cz
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        return cx, cy, cz
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        t = d2 / (d2 - d6)
        return ax + t * acx, ay + t * acy, az + t * acz
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return bx + t * (cx - bx), by + t * (cy - by), bz + t * (cz - bz)
    denom = 1.0 / (va + vb + vc)
    v = vb * denom
    w = vc * denom
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w


@nb.njit(cache=True, nogil=True)
def sphere_convex_mesh(px, py, pz, rs, tri, fnormal):
    """Contact of a sphere with a closed convex triangle mesh (space-frame vertices tri (T, 3, 3),
    outward unit face normals (T, 3)). One contact per sphere, so no double counting of faces,
    edges and vertices: the closest surface point of a convex body is unique.

    Returns (delta, nx, ny, nz): overlap (m) and the unit normal from the mesh to the sphere.
    """
    best_plane = -math.inf
    kbest = 0
    for t in range(tri.shape[0]):
        dpl = ((px - tri[t, 0, 0]) * fnormal[t, 0] + (py - tri[t, 0, 1]) * fnormal[t, 1]
               + (pz - tri[t, 0, 2]) * fnormal[t, 2])
        if dpl > best_plane:
            best_plane = dpl
            kbest = t
    if best_plane >= rs:
        return rs - best_plane, 0.0, 0.0, 1.0  # apart: the distance to a convex body is >= any face plane's
    if best_plane <= 0.0:
        # centre inside: the nearest face plane gives the way out
        return rs - best_plane, fnormal[kbest, 0], fnormal[kbest, 1], fnormal[kbest, 2]
    dmin = math.inf
    qx = qy = qz = 0.0
    for t in range(tri.shape[0]):
        dpl = ((px - tri[t, 0, 0]) * fnormal[t, 0] + (py - tri[t, 0, 1]) * fnormal[t, 1]
               + (pz - tri[t, 0, 2]) * fnormal[t, 2])
        if dpl <= 0.0:
            continue  # the closest point of a convex body lies on a face that sees the centre
        cx, cy, cz = _closest_on_triangle(px, py, pz, tri[t, 0, 0], tri[t, 0, 1], tri[t, 0, 2],
                                          tri[t, 1, 0], tri[t, 1, 1], tri[t, 1, 2],
                                          tri[t, 2, 0], tri[t, 2, 1], tri[t, 2, 2])
        d2 = (px - cx) ** 2 + (py - cy) ** 2 + (pz - cz) ** 2
        if d2 < dmin:
            dmin = d2
            qx, qy, qz = cx, cy, cz
    d = math.sqrt(dmin)
    return rs - d, (px - qx) / d, (py - qy) / d, (pz - qz) / d
