"""The contact law on scalars, shared by the pair, wall and mesh kernels (LIGGGHTS semantics).

Hertz normal force with the LIGGGHTS/EDEM damping rule, Mindlin tangential spring with
history (projected onto the tangent plane, Coulomb-capped; damping only while sticking),
EPSD2 rolling friction (k_r = k_t R*^2, |M_r| <= mu_r R* |F_n|) and SJKR cohesion (F = k_c A).

    S_n = 2 E* sqrt(R* d),  k_n = 4/3 E* sqrt(R* d),  S_t = k_t = 8 G* sqrt(R* d)
    gamma_{n,t} = -2 sqrt(5/6) beta sqrt(S_{n,t} m*),  beta = ln e / sqrt(ln^2 e + pi^2)
    F_n = k_n d - gamma_n v_n  (then minus k_c A)

It is a function of scalars returning a tuple (no arrays: numba keeps it in registers).
"""

from __future__ import annotations

import math

from numba import njit

SQRT_5_6 = math.sqrt(5.0 / 6.0)


@njit(inline="always", cache=True)
def contact_law(nx, ny, nz, delta, vx, vy, vz, wx, wy, wz, reff, meff,
                estar, gstar, beta, mu, mu_r, ced, area,
                sx, sy, sz, rx, ry, rz, dt, rolling):  # pragma: no cover - compiled
    """One contact. Conventions (i: the particle, j: the partner particle or wall):

    n (nx, ny, nz): unit normal pointing from j to i; delta > 0: overlap (m);
    v: velocity of i relative to j at the contact point (m/s); w: omega_i - omega_j (rad/s);
    reff R* (m), meff m* (kg); estar E*, gstar G* (Pa); beta (from the COR); mu, mu_r;
    ced: cohesion energy density (J/m^3), area: overlap-circle area (m^2);
    s: tangential history (m), r: rolling history torque (N m), dt (s), rolling: 0/1.

    Returns (fn, ftx, fty, ftz, mrx, mry, mrz, sx, sy, sz, rx, ry, rz): the normal force on i
    along n (N, cohesion included), the tangential force on i (N), the rolling torque on i
    (N m) and the updated histories. The caller adds the lever-arm torque -r_i n x F_t.
    """
    return contact_law_pre(nx, ny, nz, delta, vx, vy, vz, wx, wy, wz, reff, meff, estar, gstar,
                           math.sqrt(2.0 * estar), math.sqrt(8.0 * gstar), beta, mu, mu_r, ced, area,
                           sx, sy, sz, rx, ry, rz, dt, rolling)


@njit(inline="always", cache=True)
def contact_law_pre(nx, ny, nz, delta, vx, vy, vz, wx, wy, wz, reff, meff, estar, gstar, sqrt_2e,
                    sqrt_8g, beta, mu, mu_r, ced, area, sx, sy, sz, rx, ry, rz, dt,
                    rolling):  # pragma: no cover - compiled
    """contact_law with sqrt(2 E*) and sqrt(8 G*) precomputed (materials columns P_SQRT_*)."""
    vn = vx * nx + vy * ny + vz * nz
    vtx = vx - vn * nx
    vty = vy - vn * ny
    vtz = vz - vn * nz
    sq = math.sqrt(reff * delta)  # (R* d)^(1/2)
    q = math.sqrt(sq * meff)  # (R* d)^(1/4) m*^(1/2), shared by both dampers
    c = -2.0 * SQRT_5_6 * beta * q
    kn = 4.0 / 3.0 * estar * sq
    kt = 8.0 * gstar * sq
    gn = c * sqrt_2e
    gt = c * sqrt_8g
    fn = kn * delta - gn * vn
    # tangential spring: integrate, keep on the tangent plane, cap by Coulomb
    sx += vtx * dt
    sy += vty * dt
    sz += vtz * dt
    sn = sx * nx + sy * ny + sz * nz
    sx -= sn * nx
    sy -= sn * ny
    sz -= sn * nz
    ftx = -kt * sx
    fty = -kt * sy
    ftz = -kt * sz
    fsq = ftx * ftx + fty * fty + ftz * ftz
    fcap = mu * abs(fn)  # LIGGGHTS: |F_n|, damping included
    if fsq > fcap * fcap:
        ratio = fcap / math.sqrt(fsq)
        ftx *= ratio
        fty *= ratio
        ftz *= ratio
        sx = -ftx / kt
        sy = -fty / kt
        sz = -ftz / kt
    else:
        ftx -= gt * vtx
        fty -= gt * vty
        ftz -= gt * vtz
    mrx = 0.0
    mry = 0.0
    mrz = 0.0
    if rolling:
        wn = wx * nx + wy * ny + wz * nz
        kr = kt * reff * reff
        rx += kr * (wx - wn * nx) * dt
        ry += kr * (wy - wn * ny) * dt
        rz += kr * (wz - wn * nz) * dt
        rn = rx * nx + ry * ny + rz * nz
        rx -= rn * nx
        ry -= rn * ny
        rz -= rn * nz
        rsq = rx * rx + ry * ry + rz * rz
        rmax = mu_r * reff * abs(fn)
        if rsq > rmax * rmax:
            ratio = rmax / math.sqrt(rsq)
            rx *= ratio
            ry *= ratio
            rz *= ratio
        mrx = -rx
        mry = -ry
        mrz = -rz
    fn -= ced * area
    return fn, ftx, fty, ftz, mrx, mry, mrz, sx, sy, sz, rx, ry, rz
