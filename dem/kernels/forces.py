"""Pair and wall forces (half list, per-chunk buffers) and the pass that sums them with gravity.

Race-free without atomics: the particles are cut into chunks of equal pair counts
(neighbours.chunk_bounds); chunk c writes the rows of its own particles in force/torque and
those of partners beyond its range (j > i) into its buffer c, and adds the built-in walls
(planes, cylinders) of its particles. A second parallel pass over particles adds the buffers
of the earlier chunks and gravity, and may apply the closing half kick and the next drift.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from dem.kernels.contact_law import contact_law_pre
from dem.kernels.variants import serial_copy

P_ESTAR, P_GSTAR, P_BETA, P_MU, P_MUR, P_CED, P_SQRT_2E, P_SQRT_8G = 0, 1, 2, 3, 4, 5, 7, 8

# wall table columns (one row per built-in wall)
W_KIND, W_MTYPE, W_P, W_N, W_V, W_R, W_OMEGA, W_LO, W_HI, W_ACTIVE = 0, 1, 2, 5, 8, 11, 12, 13, 14, 15
W_WIDTH = 16
KIND_PLANE, KIND_CYL_IN, KIND_CYL_OUT = 0, 1, 2
FROZEN, BODY_MEMBER = 1, 2


@njit(parallel=True, cache=True, nogil=True)
def pair_forces(x, v, omega, radius, mass, mtype, flags, nbr, cnt, ht, hr, tm, bounds, pp, dt, rolling,
                cohesion,
                walls, wmask, hwt, hwr, force, torque, fbuf, tbuf):  # pragma: no cover - compiled
    """Contact forces of every listed pair and of the built-in walls near each particle.

    Chunk c (particles bounds[c]..bounds[c+1]-1, balanced by pair count) writes the rows of its
    own particles into force/torque and those of partners beyond its range into fbuf[c]/tbuf[c]
    (rows >= bounds[c+1]); finish_forces adds the buffers of the earlier chunks. Updates the
    pair history (ht, hr) and the wall history (hwt, hwr) of the walls in wmask[i].

    tm[i]: bit k set if slot k of row i may hold a non-zero history (it touched at the last pass;
    slots >= 63 have no bit and are always treated so). A slot that does not touch is zeroed
    only then: rewriting the zeros of every non-touching slot each step streamed the whole
    history (2 x 1.4 MB for the 5k bed) through the cache, ~90 us of a ~550 us step. hr is
    neither read nor written while rolling is off (Simulation keeps it zero then).
    """
    for c in prange(fbuf.shape[0]):
        pair_chunk(c, x, v, omega, radius, mass, mtype, flags, nbr, cnt, ht, hr, tm, bounds, pp, dt, rolling,
                   cohesion, walls, wmask, hwt, hwr, force, torque, fbuf, tbuf)


# error_model="numpy": no zero test before each division (a distance is never 0 for a listed pair)
@njit(cache=True, nogil=True, fastmath=True, error_model="numpy")
def pair_chunk(c, x, v, omega, radius, mass, mtype, flags, nbr, cnt, ht, hr, tm, bounds, pp, dt, rolling,
               cohesion, walls, wmask, hwt, hwr, force, torque, fbuf, tbuf):  # pragma: no cover - compiled
    """The pair and wall forces of chunk c (see pair_forces); one call per chunk and step.

    Written out in one body: an inlined helper taking arrays costs reference counting per call.
    """
    n = x.shape[0]
    nw = walls.shape[0]
    lo = bounds[c]
    hi = bounds[c + 1]
    fb = fbuf[c]
    tb = tbuf[c]
    for i in range(lo, hi):
        for d in range(3):
            force[i, d] = 0.0
            torque[i, d] = 0.0
    for i in range(hi, n):
        for d in range(3):
            fb[i, d] = 0.0
            tb[i, d] = 0.0
    for i0 in range(lo, hi):
        i = np.uint32(i0)  # unsigned indices: no negative-index fix-up per access
        xi, yi, zi = x[i, 0], x[i, 1], x[i, 2]
        vix, viy, viz = v[i, 0], v[i, 1], v[i, 2]
        wix, wiy, wiz = omega[i, 0], omega[i, 1], omega[i, 2]
        ri = radius[i]
        mi = mass[i]
        ti = np.uint32(mtype[i])
        fx = fy = fz = 0.0
        tx = ty = tz = 0.0
        was = tm[i]
        now = 0
        nk = cnt[i]
        # software pipelining: slot k + 1's partner and distance are loaded while slot k's
        # contact is computed, so that the head of the next contact's dependency chain enters
        # the out-of-order window while this contact's tail still waits on its square roots
        # (one copy of the loads, in the loop: the first pass only loads, so every slot's d^2
        # is the same instructions and rounds as before). The next slot's sqrt and 1/d are
        # taken ahead too: 5k bed 0.955-0.97x HEAD's step, the loads alone 0.97-0.99x; 50k
        # 1.00x and 1.03x (PERFORMANCE.md, session 6)
        jn = np.uint32(0)
        dxn = dyn = dzn = rjn = d2n = distn = invn = 0.0
        for k1 in range(nk + 1):
            j, dx, dy, dz, rj, d2, dist, inv = jn, dxn, dyn, dzn, rjn, d2n, distn, invn
            if k1 < nk:
                jn = np.uint32(nbr[i, np.uint32(k1)])
                dxn = xi - x[jn, 0]
                dyn = yi - x[jn, 1]
                dzn = zi - x[jn, 2]
                rjn = radius[jn]
                d2n = dxn * dxn + dyn * dyn + dzn * dzn
                distn = math.sqrt(d2n)
                invn = 1.0 / distn
            if k1 == 0:
                continue
            k0 = k1 - 1
            k = np.uint32(k0)
            rsum = ri + rj
            if d2 >= rsum * rsum:
                if k0 >= 63 or (was >> k0) & 1:  # the contact broke: its history goes
                    for e in range(3):
                        ht[i, k, e] = 0.0
                    if rolling:
                        for e in range(3):
                            hr[i, k, e] = 0.0
                continue
            if k0 < 63:
                now |= 1 << k0
            nx, ny, nz = dx * inv, dy * inv, dz * inv
            # velocity of i relative to j at the contact point: v_i - v_j - (r_i w_i + r_j w_j) x n
            wjx, wjy, wjz = omega[j, 0], omega[j, 1], omega[j, 2]
            cx = ri * wix + rj * wjx
            cy = ri * wiy + rj * wjy
            cz = ri * wiz + rj * wjz
            vrx = vix - v[j, 0] - (cy * nz - cz * ny)
            vry = viy - v[j, 1] - (cz * nx - cx * nz)
            vrz = viz - v[j, 2] - (cx * ny - cy * nx)
            mj = mass[j]
            tj = np.uint32(mtype[j])
            area = 0.0
            if cohesion:
                # overlap-circle radius^2 = (4 d^2 r_i^2 - (d^2 - r_j^2 + r_i^2)^2) / (4 d^2)
                t0 = d2 - rj * rj + ri * ri
                area = math.pi * max(ri * ri - t0 * t0 / (4.0 * d2), 0.0)
            q0 = q1 = q2 = 0.0
            if rolling:
                q0, q1, q2 = hr[i, k, 0], hr[i, k, 1], hr[i, k, 2]
            fn, ftx, fty, ftz, mrx, mry, mrz, s0, s1, s2, q0, q1, q2 = contact_law_pre(
                nx, ny, nz, rsum - dist, vrx, vry, vrz, wix - wjx, wiy - wjy, wiz - wjz,
                ri * rj / rsum, mi * mj / (mi + mj), pp[ti, tj, P_ESTAR], pp[ti, tj, P_GSTAR],
                pp[ti, tj, P_SQRT_2E], pp[ti, tj, P_SQRT_8G], pp[ti, tj, P_BETA], pp[ti, tj, P_MU],
                pp[ti, tj, P_MUR], pp[ti, tj, P_CED], area, ht[i, k, 0], ht[i, k, 1], ht[i, k, 2],
                q0, q1, q2, dt, rolling)
            ht[i, k, 0], ht[i, k, 1], ht[i, k, 2] = s0, s1, s2
            if rolling:
                hr[i, k, 0], hr[i, k, 1], hr[i, k, 2] = q0, q1, q2
            gx = fn * nx + ftx
            gy = fn * ny + fty
            gz = fn * nz + ftz
            fx += gx
            fy += gy
            fz += gz
            # lever arm torque -r n x F_t on both (the contact point is -r_i n from i, +r_j n from j)
            ax = ny * ftz - nz * fty
            ay = nz * ftx - nx * ftz
            az = nx * fty - ny * ftx
            tx += -ri * ax + mrx
            ty += -ri * ay + mry
            tz += -ri * az + mrz
            ux = -rj * ax - mrx
            uy = -rj * ay - mry
            uz = -rj * az - mrz
            if j < hi:  # the chunk's own rows; no array-valued temporaries (reference counts)
                force[j, 0] -= gx
                force[j, 1] -= gy
                force[j, 2] -= gz
                torque[j, 0] += ux
                torque[j, 1] += uy
                torque[j, 2] += uz
            else:
                fb[j, 0] -= gx
                fb[j, 1] -= gy
                fb[j, 2] -= gz
                tb[j, 0] += ux
                tb[j, 1] += uy
                tb[j, 2] += uz
        tm[i] = now
        mask = wmask[i]
        if (mask != 0 or nw > 63) and not (flags[i] & FROZEN):
            for w in range(nw):
                if w < 63 and not (mask >> w) & 1:
                    continue
                px = xi - walls[w, W_P]
                py = yi - walls[w, W_P + 1]
                pz = zi - walls[w, W_P + 2]
                ax, ay, az = walls[w, W_N], walls[w, W_N + 1], walls[w, W_N + 2]
                touching, delta, nx, ny, nz = wall_gap_s(walls[w, W_KIND], px, py, pz, ax, ay, az,
                                                         walls[w, W_R], walls[w, W_LO], walls[w, W_HI],
                                                         ri)
                if not touching or walls[w, W_ACTIVE] == 0.0:
                    for e in range(3):
                        hwt[i, w, e] = 0.0
                        hwr[i, w, e] = 0.0
                    continue
                tw = np.uint32(walls[w, W_MTYPE])
                q0 = q1 = q2 = 0.0
                if rolling:
                    q0, q1, q2 = hwr[i, w, 0], hwr[i, w, 1], hwr[i, w, 2]
                gx, gy, gz, ux, uy, uz, s0, s1, s2, q0, q1, q2 = wall_law(
                    px, py, pz, ax, ay, az, nx, ny, nz, delta, vix, viy, viz, wix, wiy, wiz, ri, mi,
                    walls[w, W_V], walls[w, W_V + 1], walls[w, W_V + 2], walls[w, W_OMEGA],
                    pp[ti, tw, P_ESTAR], pp[ti, tw, P_GSTAR], pp[ti, tw, P_SQRT_2E],
                    pp[ti, tw, P_SQRT_8G], pp[ti, tw, P_BETA], pp[ti, tw, P_MU], pp[ti, tw, P_MUR],
                    pp[ti, tw, P_CED], hwt[i, w, 0], hwt[i, w, 1], hwt[i, w, 2], q0, q1, q2, dt,
                    rolling, cohesion)
                hwt[i, w, 0], hwt[i, w, 1], hwt[i, w, 2] = s0, s1, s2
                hwr[i, w, 0], hwr[i, w, 1], hwr[i, w, 2] = q0, q1, q2
                fx += gx
                fy += gy
                fz += gz
                tx += ux
                ty += uy
                tz += uz
        force[i, 0] += fx
        force[i, 1] += fy
        force[i, 2] += fz
        torque[i, 0] += tx
        torque[i, 1] += ty
        torque[i, 2] += tz


@njit(inline="always", cache=True)
def wall_gap_s(kind, px, py, pz, ax, ay, az, rad, lo, hi, ri):  # pragma: no cover - compiled
    """(touching, overlap (m), unit normal to the particle) of a built-in wall, on scalars.

    p: particle centre minus the wall's point (m); a: plane normal or cylinder axis; rad: the
    cylinder's radius (m); lo, hi: its axial range; ri: the particle radius (m).
    """
    along = px * ax + py * ay + pz * az
    if kind == KIND_PLANE:
        delta = ri - along
        return (delta > 0.0 and along > -ri), delta, ax, ay, az
    qx, qy, qz = px - along * ax, py - along * ay, pz - along * az
    rho = math.sqrt(qx * qx + qy * qy + qz * qz)
    inside = kind == KIND_CYL_IN
    delta = ri - (rad - rho if inside else rho - rad)
    if not (delta > 0.0 and delta < 2.0 * ri and rho > 0.0 and lo <= along <= hi):
        return False, delta, 0.0, 0.0, 0.0
    sgn = -1.0 / rho if inside else 1.0 / rho  # inside: the normal points to the axis
    return True, delta, sgn * qx, sgn * qy, sgn * qz


# scalars only, so a plain call is cheap (numba cannot inline it: it inlines contact_law_pre itself)
@njit(cache=True, fastmath=True, error_model="numpy")
def wall_law(px, py, pz, ax, ay, az, nx, ny, nz, delta, vix, viy, viz, wix, wiy, wiz, ri, mi, vwx0, vwy0,
             vwz0, om, estar, gstar, sqrt_2e, sqrt_8g, beta, mu, mu_r, ced, s0, s1, s2, q0, q1, q2, dt,
             rolling, cohesion):  # pragma: no cover - compiled
    """Force (3), torque (3) and histories of one touching wall contact, on scalars.

    The wall moves at vw0 and spins at om about its axis a through its point (p = x_i - point).
    """
    # wall velocity at the contact point c = x - r n: V + Omega a x (c - p)
    cpx, cpy, cpz = px - ri * nx, py - ri * ny, pz - ri * nz
    vwx = vwx0 + om * (ay * cpz - az * cpy)
    vwy = vwy0 + om * (az * cpx - ax * cpz)
    vwz = vwz0 + om * (ax * cpy - ay * cpx)
    vrx = vix - ri * (wiy * nz - wiz * ny) - vwx
    vry = viy - ri * (wiz * nx - wix * nz) - vwy
    vrz = viz - ri * (wix * ny - wiy * nx) - vwz
    area = math.pi * (2.0 * ri * delta - delta * delta) if cohesion else 0.0
    fn, ftx, fty, ftz, mrx, mry, mrz, s0, s1, s2, q0, q1, q2 = contact_law_pre(
        nx, ny, nz, delta, vrx, vry, vrz, wix - om * ax, wiy - om * ay, wiz - om * az,
        ri, mi, estar, gstar, sqrt_2e, sqrt_8g, beta, mu, mu_r, ced, area, s0, s1, s2, q0, q1, q2, dt,
        rolling)
    tx = -ri * (ny * ftz - nz * fty) + mrx
    ty = -ri * (nz * ftx - nx * ftz) + mry
    tz = -ri * (nx * fty - ny * ftx) + mrz
    return fn * nx + ftx, fn * ny + fty, fn * nz + ftz, tx, ty, tz, s0, s1, s2, q0, q1, q2


@njit(inline="always", cache=True)
def wall_gap(i, w, x, ri, walls):  # pragma: no cover - compiled
    """wall_gap_s of particle i (radius ri) and wall w of the table (for the rebuild pass)."""
    return wall_gap_s(walls[w, W_KIND], x[i, 0] - walls[w, W_P], x[i, 1] - walls[w, W_P + 1],
                      x[i, 2] - walls[w, W_P + 2], walls[w, W_N], walls[w, W_N + 1], walls[w, W_N + 2],
                      walls[w, W_R], walls[w, W_LO], walls[w, W_HI], ri)


@njit(inline="always", cache=True)
def wall_contact(i, w, x, v, omega, radius, mass, mtype, walls, pp, ht, hr, dt, rolling, cohesion,
                 ):  # pragma: no cover - compiled
    """Force (3) and torque (3) of built-in wall w on particle i; updates history slot (i, w).

    The same physics as the wall part of pair_forces (one wall called on its own; not hot).
    """
    ri = radius[i]
    px = x[i, 0] - walls[w, W_P]
    py = x[i, 1] - walls[w, W_P + 1]
    pz = x[i, 2] - walls[w, W_P + 2]
    ax, ay, az = walls[w, W_N], walls[w, W_N + 1], walls[w, W_N + 2]
    touching, delta, nx, ny, nz = wall_gap_s(walls[w, W_KIND], px, py, pz, ax, ay, az, walls[w, W_R],
                                             walls[w, W_LO], walls[w, W_HI], ri)
    if not touching or walls[w, W_ACTIVE] == 0.0:
        for e in range(3):
            ht[i, w, e] = 0.0
            hr[i, w, e] = 0.0
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    ti = mtype[i]
    tw = int(walls[w, W_MTYPE])
    q0 = q1 = q2 = 0.0
    if rolling:
        q0, q1, q2 = hr[i, w, 0], hr[i, w, 1], hr[i, w, 2]
    gx, gy, gz, ux, uy, uz, s0, s1, s2, q0, q1, q2 = wall_law(
        px, py, pz, ax, ay, az, nx, ny, nz, delta, v[i, 0], v[i, 1], v[i, 2], omega[i, 0], omega[i, 1],
        omega[i, 2], ri, mass[i], walls[w, W_V], walls[w, W_V + 1], walls[w, W_V + 2], walls[w, W_OMEGA],
        pp[ti, tw, P_ESTAR], pp[ti, tw, P_GSTAR], pp[ti, tw, P_SQRT_2E], pp[ti, tw, P_SQRT_8G],
        pp[ti, tw, P_BETA], pp[ti, tw, P_MU], pp[ti, tw, P_MUR], pp[ti, tw, P_CED],
        ht[i, w, 0], ht[i, w, 1], ht[i, w, 2], q0, q1, q2, dt, rolling, cohesion)
    ht[i, w, 0], ht[i, w, 1], ht[i, w, 2] = s0, s1, s2
    hr[i, w, 0], hr[i, w, 1], hr[i, w, 2] = q0, q1, q2
    return gx, gy, gz, ux, uy, uz


@njit(parallel=True, cache=True, nogil=True)
def finish_forces(x, v, omega, force, torque, mass, hm, hw, flags, fbuf, tbuf, bounds, gravity, dt,
                  kick, drift, x0):  # pragma: no cover - compiled
    """force/torque += the buffers of the earlier chunks + m g; then, if kick, v += F dt / 2m.

    With ``drift`` (and kick) the next step's half kick and drift follow in the same pass (the
    same arithmetic as integrate.kick_drift); returns the largest squared displacement since
    x0 then, else 0. hm, hw: half_kicks(mass, inertia, dt). One call of finish_range per chunk.
    """
    dmax = 0.0
    for c in prange(fbuf.shape[0]):
        dmax = max(dmax, finish_range(bounds[c], bounds[c + 1], x, v, omega, force, torque, mass, hm, hw,
                                      flags, fbuf, tbuf, bounds, gravity, dt, kick, drift, x0))
    return dmax


@njit(cache=True, nogil=True, error_model="numpy")  # a massless frozen particle: inf, never used
def half_kicks(mass, inertia, dt):  # pragma: no cover - compiled
    """(0.5 dt / m, 0.5 dt / I) per particle: the half kicks' factors, computed once per call of
    the step loop (a loop LLVM vectorises); two divisions per particle inside the finish pass
    cost ~20 us of a 5k step. The same expressions as before, so the kicks are bitwise equal."""
    n = mass.shape[0]
    hm = np.empty(n)
    hw = np.empty(n)
    for i in range(n):
        hm[i] = 0.5 * dt / mass[i]
        hw[i] = 0.5 * dt / inertia[i]
    return hm, hw


@njit(cache=True, nogil=True)  # no fastmath: its kicks must match integrate.py bitwise
def finish_range(lo, hi, x, v, omega, force, torque, mass, hm, hw, flags, fbuf, tbuf, bounds, gravity, dt,
                 kick, drift, x0):  # pragma: no cover - compiled
    """finish_forces for particles lo..hi-1 (hm, hw: half_kicks); returns their largest squared
    displacement (drift)."""
    dmax = 0.0
    nch = fbuf.shape[0]
    for i0 in range(lo, hi):
        i = np.uint32(i0)  # unsigned indices: no negative-index fix-up per access
        fx, fy, fz = force[i, 0], force[i, 1], force[i, 2]
        tx, ty, tz = torque[i, 0], torque[i, 1], torque[i, 2]
        for c in range(nch - 1):
            if i >= bounds[c + 1]:  # rows of partners beyond chunk c's own range
                fx += fbuf[c, i, 0]
                fy += fbuf[c, i, 1]
                fz += fbuf[c, i, 2]
                tx += tbuf[c, i, 0]
                ty += tbuf[c, i, 1]
                tz += tbuf[c, i, 2]
        m = mass[i]
        force[i, 0] = fx + m * gravity[0]
        force[i, 1] = fy + m * gravity[1]
        force[i, 2] = fz + m * gravity[2]
        torque[i, 0] = tx
        torque[i, 1] = ty
        torque[i, 2] = tz
        if kick and not (flags[i] & (FROZEN | BODY_MEMBER)):
            h = hm[i]
            hr = hw[i]
            for d in range(3):
                v[i, d] += h * force[i, d]
                omega[i, d] += hr * torque[i, d]
            if drift:
                for d in range(3):
                    v[i, d] += h * force[i, d]
                    omega[i, d] += hr * torque[i, d]
                    x[i, d] += dt * v[i, d]
        if drift:
            dx = x[i, 0] - x0[i, 0]
            dy = x[i, 1] - x0[i, 1]
            dz = x[i, 2] - x0[i, 2]
            dmax = max(dmax, dx * dx + dy * dy + dz * dz)
    return dmax


@njit(parallel=True, cache=True, nogil=True)
def add_wall_forces(x, v, omega, force, torque, radius, mass, mtype, flags, walls, hwt, hwr, pp, dt,
                    rolling, cohesion):  # pragma: no cover - compiled
    """Add the forces of the walls in ``walls`` (e.g. one Geometry called on its own)."""
    for i in prange(x.shape[0]):
        if flags[i] & FROZEN:
            continue
        for w in range(walls.shape[0]):
            gx, gy, gz, ux, uy, uz = wall_contact(i, w, x, v, omega, radius, mass, mtype, walls, pp,
                                                  hwt, hwr, dt, rolling, cohesion)
            force[i, 0] += gx
            force[i, 1] += gy
            force[i, 2] += gz
            torque[i, 0] += ux
            torque[i, 1] += uy
            torque[i, 2] += uz


@njit(parallel=True, cache=True, nogil=True)
def wall_candidates(x, radius, walls, skin, wmask, hwt, hwr):  # pragma: no cover - compiled
    """wmask[i] = bits of the walls within skin of particle i (history of the others zeroed)."""
    n = x.shape[0]
    for c in prange(16):
        wall_candidates_range(c * n // 16, (c + 1) * n // 16, x, radius, walls, skin, wmask, hwt, hwr)


@njit(cache=True, nogil=True)
def wall_candidates_range(lo, hi, x, radius, walls, skin, wmask, hwt, hwr):  # pragma: no cover - compiled
    """wall_candidates for particles lo..hi-1."""
    for i in range(lo, hi):
        mask = 0
        for w in range(min(walls.shape[0], 63)):
            near, _, _, _, _ = wall_gap(i, w, x, radius[i] + skin, walls)  # inactive walls too
            if near:
                mask |= 1 << w
            else:
                for e in range(3):
                    hwt[i, w, e] = 0.0
                    hwr[i, w, e] = 0.0
        wmask[i] = mask


@njit(cache=True, nogil=True)
def wall_shift(walls, wref):  # pragma: no cover - compiled
    """Largest move of a wall's point plus change of its radius since the last build (m)."""
    worst = 0.0
    for w in range(walls.shape[0]):
        dx = walls[w, W_P] - wref[w, 0]
        dy = walls[w, W_P + 1] - wref[w, 1]
        dz = walls[w, W_P + 2] - wref[w, 2]
        worst = max(worst, math.sqrt(dx * dx + dy * dy + dz * dz) + abs(walls[w, W_R] - wref[w, 3]))
    return worst


pair_forces_serial = serial_copy(pair_forces)
wall_candidates_serial = serial_copy(wall_candidates)
finish_forces_serial = serial_copy(finish_forces)
