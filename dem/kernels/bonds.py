"""Parallel-bond forces (reference 3.4.2, eqs 3.49-3.58), numba kernels on arrays only.

A bond joins the centres of two spheres i < j through a cylinder of radius r_b and rest
length l_b. Per step, with the bond normal n = (x_j - x_i)/|x_j - x_i| and the relative
velocities of j against i at the bond's middle:

* normal force   F_n = K_n A (|x_ij| - l_b) n          (eq 3.53 summed exactly: the sum of
  K_n A v_n dt over the steps is K_n A times the length change, without drift)
* tangential     F_t += K_t A v_t dt                    (eq 3.54, kept on the tangent plane)
* twist          M_n += K_t I_p w_n dt                  (eq 3.55)
* bending        M_t += K_n I w_t dt                    (eq 3.56)
* damping        2 beta sqrt(M_e A K) v  and  2 beta sqrt(J_s I K) w   (eqs 3.49-3.52)

with K_n = Y / l_b (eq 3.57) and K_t = G / l_b (the shear modulus of Table 4.3 is given
directly, so eq 3.58's K_n / (2 (1 - nu)) is not needed). A = pi r_b^2, I = pi r_b^4 / 4,
I_p = 2 I. The force on i is +F, on j -F; the tangential force acts at the bond's middle,
so total linear and angular momentum are conserved exactly.

Bond history layout (nb, 9): F_t (3), M_t (3), M_n along n (1), spare (2).
Parameter layout (NBP,): see BP_* below.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

BP_RB, BP_KN_A, BP_KT_A, BP_KN_I, BP_KT_IP, BP_BETA, BP_SIGMA, BP_TAU, BP_BREAK = range(9)
NBP = 9
NHIST = 9
NCOEF = 8


def bond_params(radius_m: float, youngs_pa: float, shear_pa: float, beta: float,
                sigma_max_pa: float, tau_max_pa: float, breakable: bool) -> np.ndarray:
    """Pack the per-bond-set constants; stiffnesses are per unit rest length (divide by l_b)."""
    area = math.pi * radius_m**2
    inertia = math.pi * radius_m**4 / 4.0
    p = np.zeros(NBP)
    p[BP_RB] = radius_m
    p[BP_KN_A] = youngs_pa * area
    p[BP_KT_A] = shear_pa * area
    p[BP_KN_I] = youngs_pa * inertia
    p[BP_KT_IP] = shear_pa * 2.0 * inertia
    p[BP_BETA] = beta
    p[BP_SIGMA] = sigma_max_pa
    p[BP_TAU] = tau_max_pa
    p[BP_BREAK] = 1.0 if breakable else 0.0
    return p


@nb.njit(inline="always", cache=True, fastmath=True)
def _onto_plane(hx: float, hy: float, hz: float, nx: float, ny: float, nz: float):
    """Rotate a tangential history vector onto the new tangent plane, keeping its length."""
    dot = hx * nx + hy * ny + hz * nz
    old2 = hx * hx + hy * hy + hz * hz
    tx, ty, tz = hx - dot * nx, hy - dot * ny, hz - dot * nz
    new2 = tx * tx + ty * ty + tz * tz
    if new2 > 0.0 and old2 > 0.0:
        s = math.sqrt(old2 / new2)
        return tx * s, ty * s, tz * s
    return tx, ty, tz


@nb.njit(cache=True, nogil=True)
def bond_coefficients(mass, inertia, bonds, rest, p):
    """Per-bond constants (nb, NCOEF): K_n A, K_t A, K_n I, K_t I_p (divided by l_b) and the four
    damping coefficients 2 beta sqrt(M_e A K_n), ... of eqs 3.49-3.52."""
    coef = np.empty((bonds.shape[0], NCOEF))
    beta = p[BP_BETA]
    for b in range(bonds.shape[0]):
        i = bonds[b, 0]
        j = bonds[b, 1]
        lb = rest[b]
        me = mass[i] * mass[j] / (mass[i] + mass[j])
        js = inertia[i] * inertia[j] / (inertia[i] + inertia[j])
        coef[b, 0] = p[BP_KN_A] / lb
        coef[b, 1] = p[BP_KT_A] / lb
        coef[b, 2] = p[BP_KN_I] / lb
        coef[b, 3] = p[BP_KT_IP] / lb
        coef[b, 4] = 2.0 * beta * math.sqrt(me * coef[b, 0])
        coef[b, 5] = 2.0 * beta * math.sqrt(me * coef[b, 1])
        coef[b, 6] = 2.0 * beta * math.sqrt(js * coef[b, 3])
        coef[b, 7] = 2.0 * beta * math.sqrt(js * coef[b, 2])
    return coef


@nb.njit(cache=True, nogil=True)
def bond_forces(x, v, omega, bonds, rest, coef, hist, broken, p, dt, force, torque):
    """Add the forces and torques of every intact bond into ``force``/``torque`` (N, N m).

    x, v, omega, force, torque: (N, 3); bonds: (nb, 2) int32; rest: (nb,) rest length l_b
    (m); coef: (nb, NCOEF) from ``bond_coefficients``; hist: (nb, NHIST); broken: (nb,) uint8
    (set here on breakage). Returns the number of bonds broken in this call.
    """
    nb_ = bonds.shape[0]
    return bond_forces_owned(x, v, omega, bonds, rest, coef, hist.reshape((1, nb_, NHIST)), broken, p,
                             None, None, 0, x.shape[0], dt, force, torque)


@nb.njit(cache=True, nogil=True, error_model="numpy", fastmath=True)  # 1.4x; results within 1e-14
def bond_forces_owned(x, v, omega, bonds, rest, coef, hist2, broken, p, blist, use2, lo, hi, dt, force,
                      torque):
    """``bond_forces`` over the bonds ``blist`` (ascending), adding only to the particles in
    [lo, hi): a thread owning those particles computes every bond that touches them, and a bond
    between two threads' particles is computed by both. hist2 (2, nb, NHIST): bond b's history
    is ``hist2[0, b]`` or, where ``use2[k]``, the copy ``hist2[1, b]`` (the thread that does not
    own the bond's first particle keeps its own copy, equal to the owner's, so neither reads what
    the other writes). Returns the number of bonds broken, counted where the history is layer 0.
    ``blist`` and ``use2`` None: every bond, history layer 0, added to every particle (numba
    compiles that case without the look-ups and ownership tests: ~10 % faster).
    """
    n_broken = 0
    rb = p[BP_RB]
    area = math.pi * rb * rb
    i_bend = math.pi * rb**4 / 4.0
    ulo, uhi = np.uintp(lo), np.uintp(hi)
    nloop = bonds.shape[0]
    if blist is not None:
        nloop = blist.shape[0]
    for k in range(nloop):
        b = k
        u = 0
        if blist is not None:
            b = blist[k]
            u = use2[k]
        if broken[b]:
            continue
        i = np.uintp(bonds[b, 0])  # unsigned: no negative-index wraparound code (~8 %)
        j = np.uintp(bonds[b, 1])
        lb = rest[b]
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        dz = x[j, 2] - x[i, 2]
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        nx, ny, nz = dx / d, dy / d, dz / d
        half = 0.5 * d
        # velocity of j's bond end minus i's, at the middle: v + w x r (r = -h n for j, +h n for i)
        sx = omega[j, 1] * nz - omega[j, 2] * ny + omega[i, 1] * nz - omega[i, 2] * ny
        sy = omega[j, 2] * nx - omega[j, 0] * nz + omega[i, 2] * nx - omega[i, 0] * nz
        sz = omega[j, 0] * ny - omega[j, 1] * nx + omega[i, 0] * ny - omega[i, 1] * nx
        vx = v[j, 0] - v[i, 0] - half * sx
        vy = v[j, 1] - v[i, 1] - half * sy
        vz = v[j, 2] - v[i, 2] - half * sz
        vn = vx * nx + vy * ny + vz * nz
        vtx, vty, vtz = vx - vn * nx, vy - vn * ny, vz - vn * nz
        wx = omega[j, 0] - omega[i, 0]
        wy = omega[j, 1] - omega[i, 1]
        wz = omega[j, 2] - omega[i, 2]
        wn = wx * nx + wy * ny + wz * nz
        wtx, wty, wtz = wx - wn * nx, wy - wn * ny, wz - wn * nz

        kn_a = coef[b, 0]
        kt_a = coef[b, 1]
        kn_i = coef[b, 2]
        kt_ip = coef[b, 3]
        # incremental tangential force and bending moment, rotated with the bond (eqs 3.54, 3.56)
        ftx, fty, ftz = _onto_plane(hist2[u, b, 0], hist2[u, b, 1], hist2[u, b, 2], nx, ny, nz)
        ftx += kt_a * vtx * dt
        fty += kt_a * vty * dt
        ftz += kt_a * vtz * dt
        mtx, mty, mtz = _onto_plane(hist2[u, b, 3], hist2[u, b, 4], hist2[u, b, 5], nx, ny, nz)
        mtx += kn_i * wtx * dt
        mty += kn_i * wty * dt
        mtz += kn_i * wtz * dt
        mn = hist2[u, b, 6] + kt_ip * wn * dt  # eq 3.55
        fn = kn_a * (d - lb)  # eq 3.53 summed; > 0 in tension

        if p[BP_BREAK] > 0.0:
            ft = math.sqrt(ftx * ftx + fty * fty + ftz * ftz)
            mt = math.sqrt(mtx * mtx + mty * mty + mtz * mtz)
            sigma = fn / area + mt * rb / i_bend
            tau = ft / area + abs(mn) * rb / (2.0 * i_bend)
            if sigma > p[BP_SIGMA] or tau > p[BP_TAU]:
                broken[b] = 1  # both threads of a shared bond write the same
                n_broken += 1 - u
                for m in range(NHIST):
                    hist2[u, b, m] = 0.0
                continue
        hist2[u, b, 0], hist2[u, b, 1], hist2[u, b, 2] = ftx, fty, ftz
        hist2[u, b, 3], hist2[u, b, 4], hist2[u, b, 5] = mtx, mty, mtz
        hist2[u, b, 6] = mn

        # local damping (eqs 3.49-3.52) with the pair's effective mass and moment of inertia
        cn, ct, cwn, cwt = coef[b, 4], coef[b, 5], coef[b, 6], coef[b, 7]
        fx = fn * nx + ftx + cn * vn * nx + ct * vtx
        fy = fn * ny + fty + cn * vn * ny + ct * vty
        fz = fn * nz + ftz + cn * vn * nz + ct * vtz
        # tangential part of the force acts at the middle: torque (h n) x F_t on both spheres
        gx, gy, gz = ftx + ct * vtx, fty + ct * vty, ftz + ct * vtz
        tx = half * (ny * gz - nz * gy)
        ty = half * (nz * gx - nx * gz)
        tz = half * (nx * gy - ny * gx)
        mx = mtx + cwt * wtx + (mn + cwn * wn) * nx
        my = mty + cwt * wty + (mn + cwn * wn) * ny
        mz = mtz + cwt * wtz + (mn + cwn * wn) * nz
        if blist is None or ulo <= i < uhi:
            force[i, 0] += fx
            force[i, 1] += fy
            force[i, 2] += fz
            torque[i, 0] += tx + mx
            torque[i, 1] += ty + my
            torque[i, 2] += tz + mz
        if blist is None or ulo <= j < uhi:
            force[j, 0] -= fx
            force[j, 1] -= fy
            force[j, 2] -= fz
            torque[j, 0] += tx - mx
            torque[j, 1] += ty - my
            torque[j, 2] += tz - mz
    return n_broken


@nb.njit(cache=True, nogil=True)
def bond_pairs_within(x, radius, cutoff_factor, max_bonds, cell_m):
    """Bond candidates: pairs with |x_ij| <= cutoff_factor (r_i + r_j), nearest first, at most
    ``max_bonds`` per particle. Linked cells of size ``cell_m``. Returns (nb, 2) int32 with i < j."""
    n = x.shape[0]
    lo = np.empty(3)
    for k in range(3):
        lo[k] = x[:, k].min()
    dims = np.empty(3, np.int64)
    for k in range(3):
        dims[k] = int((x[:, k].max() - lo[k]) / cell_m) + 1
    cid = np.empty(n, np.int64)
    for a in range(n):
        c0 = int((x[a, 0] - lo[0]) / cell_m)
        c1 = int((x[a, 1] - lo[1]) / cell_m)
        c2 = int((x[a, 2] - lo[2]) / cell_m)
        cid[a] = (c0 * dims[1] + c1) * dims[2] + c2
    order = np.argsort(cid)
    ncell = dims[0] * dims[1] * dims[2]
    start = np.full(ncell + 1, n, np.int64)
    for s in range(n - 1, -1, -1):
        start[cid[order[s]]] = s
    for c in range(ncell - 1, -1, -1):
        if start[c] > start[c + 1]:
            start[c] = start[c + 1]
    # candidate list (i, j, distance) with j > i
    cand_i = []
    cand_j = []
    cand_d = []
    for a in range(n):
        c0 = int((x[a, 0] - lo[0]) / cell_m)
        c1 = int((x[a, 1] - lo[1]) / cell_m)
        c2 = int((x[a, 2] - lo[2]) / cell_m)
        for e0 in range(max(c0 - 1, 0), min(c0 + 2, dims[0])):
            for e1 in range(max(c1 - 1, 0), min(c1 + 2, dims[1])):
                for e2 in range(max(c2 - 1, 0), min(c2 + 2, dims[2])):
                    c = (e0 * dims[1] + e1) * dims[2] + e2
                    for s in range(start[c], start[c + 1]):
                        b = order[s]
                        if b <= a:
                            continue
                        dd = math.sqrt((x[b, 0] - x[a, 0]) ** 2 + (x[b, 1] - x[a, 1]) ** 2
                                       + (x[b, 2] - x[a, 2]) ** 2)
                        if dd <= cutoff_factor * (radius[a] + radius[b]):
                            cand_i.append(a)
                            cand_j.append(b)
                            cand_d.append(dd)
    m = len(cand_d)
    dist = np.empty(m)
    for k in range(m):
        dist[k] = cand_d[k]
    rank = np.argsort(dist, kind="mergesort")
    count = np.zeros(n, np.int64)
    out = np.empty((m, 2), np.int32)
    nb_out = 0
    for k in rank:
        a = cand_i[k]
        b = cand_j[k]
        if count[a] < max_bonds and count[b] < max_bonds:
            out[nb_out, 0] = a
            out[nb_out, 1] = b
            nb_out += 1
            count[a] += 1
            count[b] += 1
    return out[:nb_out].copy()
