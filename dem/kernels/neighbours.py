"""Linked cells and a half Verlet list in fixed-width rows, with contact history carried over.

Rows: ``nbr[i, :cnt[i]]`` holds the partners j > i within r_i + r_j + skin, those touching at
the build first (the pair pass tests each slot for contact: with the touching slots in front
that branch mispredicts about once per row instead of at random, 12 % off the pair pass). The
history of the pair (i, j) lives in the same slot of ``ht``/``hr``; at a rebuild it is found by
searching the old row of i (K is small), so nothing is lost while the pair keeps touching.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from dem.kernels.variants import serial_copy

FROZEN = 1


@njit(cache=True, nogil=True)
def bin_particles(x, cell_size, max_cells):  # pragma: no cover - compiled
    """Counting sort of particles into cells of the bounding box; returns the grid and order."""
    n = x.shape[0]
    start = np.empty(max_cells + 1, dtype=np.int64)
    order = np.empty(n, dtype=np.int64)
    cell_of = np.empty(n, dtype=np.int64)
    lo, cell_size, dims, total = bin_into(x, cell_size, start, order, cell_of)
    return lo, cell_size, dims, start[:total + 1], order, cell_of


@njit(cache=True, nogil=True)
def bin_into(x, cell_size, start, order, cell_of):  # pragma: no cover - compiled
    """bin_particles into given arrays (start: at least max_cells + 1 long, max_cells = len - 1);
    returns (lo, cell size, dims, number of cells)."""
    n = x.shape[0]
    max_cells = start.shape[0] - 1
    lo = np.empty(3)
    hi = np.empty(3)
    for d in range(3):
        lo[d] = x[0, d] if n else 0.0
        hi[d] = lo[d]
    for i in range(n):
        for d in range(3):
            lo[d] = min(lo[d], x[i, d])
            hi[d] = max(hi[d], x[i, d])
    dims = np.ones(3, dtype=np.int64)
    while True:
        total = 1
        for d in range(3):
            dims[d] = int((hi[d] - lo[d]) / cell_size) + 1
            total *= dims[d]
        if total <= max_cells:
            break
        cell_size *= 1.26  # a far-flung particle: coarser cells rather than a huge grid
    start[:total + 1] = 0
    inv = 1.0 / cell_size
    for i in range(n):
        cx = min(int((x[i, 0] - lo[0]) * inv), dims[0] - 1)
        cy = min(int((x[i, 1] - lo[1]) * inv), dims[1] - 1)
        cz = min(int((x[i, 2] - lo[2]) * inv), dims[2] - 1)
        c = cx + dims[0] * (cy + dims[1] * cz)
        cell_of[i] = c
        start[c + 1] += 1
    for c in range(total):
        start[c + 1] += start[c]
    cursor = start[:total].copy()
    for i in range(n):
        c = cell_of[i]
        order[cursor[c]] = i
        cursor[c] += 1
    return lo, cell_size, dims, total


ROW_BLOCKS = 64  # build_rows: rows per prange iteration = n / ROW_BLOCKS (one call each)


@njit(parallel=True, cache=True, nogil=True)
def build_rows(x, radius, flags, body_id, skin, dims, start, order, cell_of,
               nbr_old, cnt_old, ht_old, hr_old, tm_old, nbr, cnt, ht, hr, tm):  # pragma: no cover - compiled
    """Fill the new rows (race-free: row i is written by i only); returns the largest row length.

    A row longer than K = nbr.shape[1] is truncated; the caller grows K and rebuilds. tm: the
    bits of the slots that may hold a non-zero history (forces.pair_forces), carried over.
    Rows in ROW_BLOCKS ranges of build_range (the thread team calls it on its chunks' ranges).
    """
    n = x.shape[0]
    longest = 0
    for c in prange(ROW_BLOCKS):
        longest = max(longest, build_range(c * n // ROW_BLOCKS, (c + 1) * n // ROW_BLOCKS, x, radius, flags,
                                           body_id, skin, dims, start, order, cell_of, nbr_old, cnt_old,
                                           ht_old,
                                           hr_old, tm_old, nbr, cnt, ht, hr, tm))
    return longest


@njit(cache=True, nogil=True)
def build_range(lo, hi, x, radius, flags, body_id, skin, dims, start, order, cell_of,
                nbr_old, cnt_old, ht_old, hr_old, tm_old, nbr, cnt, ht, hr,
                tm):  # pragma: no cover - compiled
    """build_rows for rows lo..hi-1; returns their largest row length."""
    kmax = nbr.shape[1]
    longest = 0
    for i0 in range(lo, hi):
        i = np.uint32(i0)  # unsigned indices: no negative-index fix-up per access
        c = cell_of[i]
        cx = c % dims[0]
        cy = (c // dims[0]) % dims[1]
        cz = c // (dims[0] * dims[1])
        xi, yi, zi, ri = x[i, 0], x[i, 1], x[i, 2], radius[i]
        fi = flags[i] & FROZEN
        bi = body_id[i]
        m = 0
        tmask = 0  # slots whose pair touches now: moved to the front of the row below
        held = 0  # slots whose history may be non-zero (the old slot's bit)
        was = tm_old[i]
        for oz in range(max(cz - 1, 0), min(cz + 2, dims[2])):
            for oy in range(max(cy - 1, 0), min(cy + 2, dims[1])):
                for ox in range(max(cx - 1, 0), min(cx + 2, dims[0])):
                    cc = np.uint32(ox + dims[0] * (oy + dims[1] * oz))
                    p0, p1 = np.uint32(start[cc]), np.uint32(start[cc + 1])
                    # a cell lists its particles by increasing index (bin_into): skip those <= i
                    # without a test each (a branch that mispredicted at random)
                    if p1 == p0 or order[p1 - 1] <= i:
                        continue
                    while order[p0] <= i:
                        p0 += 1
                    for p in range(p0, p1):
                        j = np.uint32(order[np.uint32(p)])
                        if (fi and (flags[j] & FROZEN)) or (bi >= 0 and body_id[j] == bi):
                            continue
                        dx = xi - x[j, 0]
                        dy = yi - x[j, 1]
                        dz = zi - x[j, 2]
                        rs = ri + radius[j]
                        cut = rs + skin
                        r2 = dx * dx + dy * dy + dz * dz
                        if r2 >= cut * cut:
                            continue
                        if m < kmax:
                            if r2 < rs * rs and m < 63:
                                tmask |= 1 << m
                            nbr[i, m] = j
                            found = -1
                            for kk in range(cnt_old[i]):
                                if nbr_old[i, np.uint32(kk)] == j:
                                    found = kk
                                    break
                            for d in range(3):
                                ht[i, m, d] = ht_old[i, found, d] if found >= 0 else 0.0
                                hr[i, m, d] = hr_old[i, found, d] if found >= 0 else 0.0
                            if found >= 0 and m < 63 and (found >= 63 or (was >> found) & 1):
                                held |= 1 << m
                        m += 1
        cnt[i] = min(m, kmax)
        longest = max(longest, m)
        # touching pairs first: the pair pass's touch test then mispredicts about once per row
        front = 0
        for q in range(cnt[i]):
            if (tmask >> q) & 1:
                if q != front:
                    jq = nbr[i, q]
                    nbr[i, q] = nbr[i, front]
                    nbr[i, front] = jq
                    bq, bf = (held >> q) & 1, (held >> front) & 1
                    held = held & ~((1 << q) | (1 << front)) | (bq << front) | (bf << q)
                    for d in range(3):
                        a = ht[i, q, d]
                        ht[i, q, d] = ht[i, front, d]
                        ht[i, front, d] = a
                        a = hr[i, q, d]
                        hr[i, q, d] = hr[i, front, d]
                        hr[i, front, d] = a
                front += 1
        tm[i] = held
    return longest


@njit(cache=True, nogil=True)
def points_query(x, radius, points, query_radius, cell_size):  # pragma: no cover - compiled
    """Particles whose sphere comes within ``query_radius`` of each point, as CSR (ptr, idx)."""
    n = x.shape[0]
    npts = points.shape[0]
    ptr = np.zeros(npts + 1, dtype=np.int64)
    if n == 0:
        return ptr, np.empty(0, dtype=np.int64)
    rmax = 0.0
    for i in range(n):
        rmax = max(rmax, radius[i])
    lo, cell, dims, start, order, _ = bin_particles(x, cell_size, 8 * n + 1000)
    reach = int(math.ceil((query_radius + rmax) / cell))
    out = np.empty(16 * npts + 16, dtype=np.int64)
    m = 0
    for q in range(npts):
        px, py, pz = points[q, 0], points[q, 1], points[q, 2]
        cx = int(math.floor((px - lo[0]) / cell))
        cy = int(math.floor((py - lo[1]) / cell))
        cz = int(math.floor((pz - lo[2]) / cell))
        for oz in range(max(cz - reach, 0), min(cz + reach + 1, dims[2])):
            for oy in range(max(cy - reach, 0), min(cy + reach + 1, dims[1])):
                for ox in range(max(cx - reach, 0), min(cx + reach + 1, dims[0])):
                    cc = ox + dims[0] * (oy + dims[1] * oz)
                    for p in range(start[cc], start[cc + 1]):
                        j = order[p]
                        dx = px - x[j, 0]
                        dy = py - x[j, 1]
                        dz = pz - x[j, 2]
                        cut = query_radius + radius[j]
                        if dx * dx + dy * dy + dz * dz < cut * cut:
                            if m == out.shape[0]:
                                bigger = np.empty(2 * m, dtype=np.int64)
                                bigger[:m] = out
                                out = bigger
                            out[m] = j
                            m += 1
        ptr[q + 1] = m
    return ptr, out[:m].copy()


TOUCH_WEIGHT = 20  # a touching pair costs ~41 ns in the pair pass, a listed one ~2, a row ~4 (5k bed)


@njit(cache=True, nogil=True)
def chunk_bounds(x0, radius, nbr, cnt, bounds):  # pragma: no cover - compiled
    """Cut particles 0..n-1 into len(bounds) - 1 chunks of about equal pair-pass work; bounds[0] = 0,
    bounds[-1] = n. A row weighs 2 (the particle's own pass) + its listed pairs + TOUCH_WEIGHT per
    pair that touched at the build positions x0 (the contact law dominates: the bottom of a bed,
    pressed by the weight above, has more contacts per listed pair than its top). Only list-time
    data enter, so a restored checkpoint cuts the same chunks as the run that saved it."""
    n = cnt.shape[0]
    nch = bounds.shape[0] - 1
    w = np.empty(n, dtype=np.int64)
    total = 0
    for i in range(n):
        touch = 0
        for k in range(cnt[i]):
            j = nbr[i, k]
            dx = x0[i, 0] - x0[j, 0]
            dy = x0[i, 1] - x0[j, 1]
            dz = x0[i, 2] - x0[j, 2]
            rs = radius[i] + radius[j]
            if dx * dx + dy * dy + dz * dz < rs * rs:
                touch += 1
        w[i] = cnt[i] + 2 + TOUCH_WEIGHT * touch
        total += w[i]
    bounds[0] = 0
    acc = 0
    c = 1
    for i in range(n):
        while c < nch and acc * nch >= c * total:
            bounds[c] = i
            c += 1
        acc += w[i]
    while c <= nch:
        bounds[c] = n
        c += 1


build_rows_serial = serial_copy(build_rows)
