"""Angles of repose measured from particle positions (reference 5.4.1, Figs. 5.12 and 5.13).

Static: the heap left by the lifting cylinder is cut into height layers; in each layer the
outermost particle on each of four sides (+x, -x, +y, -y from the heap's axis) gives one point
(radial distance, height); a straight line through each side's points gives its slope angle and
the static angle is the mean of the four sides.

Dynamic: in the rotating drum the free surface is read at both end faces: the particles in a
slab next to each face, binned along the horizontal, the highest per bin; a line through the
middle part of that profile gives the surface angle; the result is the mean of both faces.

Stray particles (thrown off the heap, rolling away on the floor) would be "outermost" in their
layer, so isolated particles (too few neighbours) are dropped first and the line fits reject
points far off the line (iterated, median absolute deviation).
Units: m and degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dem.errors import DemError


@dataclass(frozen=True)
class AngleResult:
    """An angle (deg) and the per-side angles it is the mean of, with the points fitted per side."""

    angle_deg: float
    sides_deg: tuple[float, ...]
    points_per_side: tuple[int, ...]


def _check_positions(x: np.ndarray, what: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != 3:
        raise DemError(f"{what}: positions have shape {x.shape}; expected (N, 3) in m")
    if len(x) < 10:
        raise DemError(f"{what}: only {len(x)} particles; a heap needs at least 10")
    if not np.all(np.isfinite(x)):
        raise DemError(f"{what}: {int(np.sum(~np.isfinite(x)))} non-finite coordinates")
    return x


def _heap(x: np.ndarray, radius: np.ndarray | float, min_neighbours: int, what: str,
          least: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The particles of the heap or bed (those touching ``min_neighbours`` others) and their
    radii; fewer than ``least`` is an error naming ``what``."""
    x = _check_positions(x, what)
    r = np.broadcast_to(np.asarray(radius, dtype=float), (len(x),))
    ok = connected(x, r, min_neighbours)
    if ok.sum() < least:
        raise DemError(f"{what}: only {int(ok.sum())} of {len(x)} particles touch others; no heap")
    return x[ok], r[ok]


def connected(x: np.ndarray, radius: np.ndarray | float, min_neighbours: int = 2,
              gap_factor: float = 1.25) -> np.ndarray:
    """Mask of particles with at least ``min_neighbours`` others whose centres lie within
    ``gap_factor * (r_i + r_j)``: isolated strays are False."""
    from dem.kernels.neighbours import points_query  # compiled; the measurement runs after a DEM run

    x = np.ascontiguousarray(x, dtype=float)
    r = np.ascontiguousarray(np.broadcast_to(np.asarray(radius, dtype=float), (len(x),)))
    # cut-off centre distance g r_i + g r_j, written as query radius + r_j for a mean-sized r_i
    query = gap_factor * float(np.mean(r)) + (gap_factor - 1.0) * float(np.mean(r))
    ptr, _ = points_query(x, r, x, query, 2.0 * (query + float(np.max(r))))
    count = np.diff(ptr) - 1  # minus itself
    return count >= min_neighbours


def robust_line(u: np.ndarray, v: np.ndarray, iterations: int = 3,
                k_mad: float = 3.0) -> tuple[float, float, int]:
    """Least-squares v = a u + b, refitted after dropping points more than k_mad MADs off the line.

    Returns (slope a, intercept b, points kept)."""
    keep = np.ones(len(u), dtype=bool)
    a = b = math.nan
    for _ in range(iterations + 1):
        if keep.sum() < 2:
            break
        a, b = np.polyfit(u[keep], v[keep], 1)
        res = v - (a * u + b)
        med = float(np.median(res[keep]))
        mad = float(np.median(np.abs(res[keep] - med)))
        new = np.abs(res - med) <= max(k_mad * 1.4826 * mad, 1e-9 * (1.0 + float(np.max(np.abs(v)))))
        if np.array_equal(new, keep) or new.sum() < 2:
            break
        keep = new
    return float(a), float(b), int(keep.sum())


def static_angle(x: np.ndarray, radius: np.ndarray | float, floor_z: float | None = None,
                 center_xy: tuple[float, float] | None = None, layer_m: float | None = None,
                 trim: float = 0.15, min_neighbours: int = 2, directions: int = 4) -> AngleResult:
    """Static angle of repose (deg) of a heap on a horizontal floor, z up (Fig. 5.12).

    ``floor_z`` defaults to the lowest particle; ``center_xy`` to the x-y of the highest part of
    the heap; ``layer_m`` to two mean diameters. The lowest and highest ``trim`` fraction of the
    heap height are not fitted (the toe spreads, the top is rounded). ``directions``: the
    reference's four sides (+x, -x, +y, -y), or more sides evenly spaced around the heap (the
    outermost particle along each direction, as if photographed from that many angles): the mean
    over more sides has less scatter on a small, lopsided heap.
    """
    if directions < 1:
        raise DemError(f"static_angle: directions={directions}; need at least 1 side")
    x, r = _heap(x, radius, min_neighbours, "static_angle", least=10)
    z0 = float(np.min(x[:, 2] - r)) if floor_z is None else float(floor_z)
    h = x[:, 2] - z0
    top = float(np.max(h))
    if center_xy is None:
        upper = h > 0.8 * top
        center_xy = (float(np.mean(x[upper, 0])), float(np.mean(x[upper, 1])))
    lo, hi = trim * top, (1.0 - trim) * top
    layer = min(4.0 * float(np.mean(r)), (hi - lo) / 8.0) if layer_m is None else float(layer_m)
    edges = np.arange(lo, hi + 1e-12, layer)
    if len(edges) < 4:
        raise DemError(f"static_angle: heap height {top * 1e3:.1f} mm gives {len(edges) - 1} layers of "
                       f"{layer * 1e3:.1f} mm; pass a smaller layer_m")
    d = x[:, :2] - np.asarray(center_xy)
    if directions == 4:
        units = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    else:
        phi = 2.0 * math.pi * np.arange(directions) / directions
        units = np.stack([np.cos(phi), np.sin(phi)], axis=1)
    angles, counts = [], []
    for unit in units:
        along = d @ unit
        pts_u, pts_v = [], []
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            inl = (h >= a) & (h < b)
            if not np.any(inl):
                continue
            k = np.argmax(along[inl])
            pts_u.append(float(h[inl][k]))
            pts_v.append(float(along[inl][k] + r[inl][k]))  # the heap's surface, not the centre
        if len(pts_u) < 3:
            continue
        slope, _, n = robust_line(np.array(pts_u), np.array(pts_v))  # radius as a function of height
        angles.append(math.degrees(math.atan2(1.0, -slope)) if slope < 0 else 90.0)
        counts.append(n)
    if not angles:
        raise DemError("static_angle: no side had three layers with particles")
    return AngleResult(float(np.mean(angles)), tuple(angles), tuple(counts))


MIN_OUTLINE_DIAMETERS = 3.0
"""A heap lower than this many mean particle diameters has no slope for the outline to read."""


def static_angle_outline(x: np.ndarray, radius: np.ndarray | float, floor_z: float = 0.0,
                         directions: int = 16, trim: float = 0.15, step: float = 0.25,
                         min_neighbours: int = 2) -> AngleResult:
    """Static angle (deg) from the heap's outline as a camera sees it (Fig. 5.12), z up.

    Seen along a horizontal direction, the heap's silhouette at height z reaches out to
    max_i (a_i + sqrt(r_i^2 - (z - z_i)^2)) over the spheres cut by that height (a_i: the centre's
    distance along the direction). That outline is sampled every ``step`` mean radii between
    ``trim`` and ``1 - trim`` of the heap's height and fitted by one robust line per side; the angle
    is the mean over ``directions`` sides evenly spaced around the heap (the reference: four).
    Unlike :func:`static_angle` (one particle centre per height layer) the outline does not jump
    with the height of the few particles in a layer, nor read the floor layer's random spread: on
    a heap a few particles high that gave single heaps reading 40-44 deg among 25-30.
    """
    if directions < 1:
        raise DemError(f"static_angle_outline: directions={directions}; need at least 1 side")
    x, r = _heap(x, radius, min_neighbours, "static_angle_outline", least=10)
    z = x[:, 2] - float(floor_z)
    top = float(np.max(z + r))
    dm = 2.0 * float(np.mean(r))
    if top < MIN_OUTLINE_DIAMETERS * dm:  # a bed one or two particles high: its outline is the spheres'
        raise DemError(f"static_angle_outline: heap {top * 1e3:.1f} mm high, under {MIN_OUTLINE_DIAMETERS} "
                       f"particle diameters ({dm * 1e3:.1f} mm): too flat for a slope")
    levels = np.arange(trim * top, (1.0 - trim) * top + 1e-12, step * 0.5 * dm)
    dz = levels[None, :] - z[:, None]
    cut = np.abs(dz) < r[:, None]
    half_chord = np.sqrt(np.clip(r[:, None] ** 2 - dz ** 2, 0.0, None))
    phi = 2.0 * math.pi * np.arange(directions) / directions
    angles, counts = [], []
    for unit in np.stack([np.cos(phi), np.sin(phi)], axis=1):
        reach = np.where(cut, (x[:, :2] @ unit)[:, None] + half_chord, -np.inf).max(axis=0)
        seen = np.isfinite(reach)
        if seen.sum() < 3:
            continue
        slope, _, n = robust_line(levels[seen], reach[seen])  # reach as a function of height
        angles.append(math.degrees(math.atan2(1.0, -slope)) if slope < 0 else 90.0)
        counts.append(n)
    if not angles:
        raise DemError("static_angle_outline: no side had three outline heights")
    return AngleResult(float(np.mean(angles)), tuple(angles), tuple(counts))


def _bed_top(w: np.ndarray, gap_m: float | None) -> int:
    """Index of the surface particle of one column: the highest (``gap_m`` None), or the top of
    the contiguous bed resting on the bottom (the first vertical gap between centres wider than
    ``gap_m`` ends it: particles stuck to a drum's upper wall are not the bed's surface)."""
    if gap_m is None:
        return int(np.argmax(w))
    order = np.argsort(w)
    jumps = np.nonzero(np.diff(w[order]) > gap_m)[0]
    return int(order[jumps[0]] if len(jumps) else order[-1])


def _face_angle(xz: np.ndarray, r: np.ndarray, center_xz: tuple[float, float], drum_radius_m: float,
                bin_m: float, middle: float, gap_m: float | None = None) -> tuple[float, int]:
    """Surface angle (deg, positive rising towards +x) of the particles (x, z) seen at one face."""
    u = xz[:, 0] - center_xz[0]
    w = xz[:, 1] - center_xz[1]
    # the surface spans the chord of the bed: use the middle of the filled width
    lo, hi = float(np.min(u)), float(np.max(u))
    span = hi - lo
    c = 0.5 * (lo + hi)
    bin_m = min(bin_m, middle * span / 6.0)  # at least six bins across a narrow bed
    edges = np.arange(c - 0.5 * middle * span, c + 0.5 * middle * span + 1e-12, bin_m)
    pu, pv = [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        inb = (u >= a) & (u < b)
        if np.any(inb):
            k = _bed_top(w[inb], gap_m)
            pu.append(float(u[inb][k]))
            pv.append(float(w[inb][k] + r[inb][k]))
    if len(pu) < 3:
        return math.nan, len(pu)
    slope, _, n = robust_line(np.array(pu), np.array(pv))
    return math.degrees(math.atan(slope)), n


def dynamic_angle(x: np.ndarray, radius: np.ndarray | float, center: tuple[float, float, float],
                  drum_radius_m: float, length_m: float, face_slab_m: float | None = None,
                  bin_m: float | None = None, middle: float = 0.6, min_neighbours: int = 2,
                  bed_only: bool = False) -> AngleResult:
    """Dynamic angle of repose (deg) in a drum whose axis is y, gravity -z (Fig. 5.13).

    At each end face the particles within ``face_slab_m`` (default three mean diameters) of the
    face are projected on x-z; the highest per bin of ``bin_m`` (default two diameters) in the
    ``middle`` fraction of the bed's width are fitted by a line. The angle is the magnitude of the
    slope angle, averaged over both faces. ``bed_only``: per bin the top of the contiguous bed
    from the bottom up, not the highest particle (a cohesive material coats the drum's upper
    wall; those particles are the highest in their bins but not the bed's surface).
    """
    x, r = _heap(x, radius, min_neighbours, "dynamic_angle")
    dm = 2.0 * float(np.mean(r))
    slab = 3.0 * dm if face_slab_m is None else float(face_slab_m)
    bw = 2.0 * dm if bin_m is None else float(bin_m)
    yc = float(center[1])
    gap = 1.5 * dm if bed_only else None
    angles, counts = [], []
    for face in (yc - 0.5 * length_m, yc + 0.5 * length_m):
        near = np.abs(x[:, 1] - face) <= slab
        if near.sum() < 10:
            continue
        a, n = _face_angle(x[near][:, [0, 2]], r[near], (center[0], center[2]), drum_radius_m, bw, middle,
                           gap)
        if math.isfinite(a):
            angles.append(abs(a))
            counts.append(n)
    if not angles:
        raise DemError("dynamic_angle: no surface found at either end face (fewer than 10 particles "
                       "within face_slab_m, or fewer than 3 surface bins); is the drum filled and are "
                       "center/length_m those of the drum?")
    return AngleResult(float(np.mean(angles)), tuple(angles), tuple(counts))


def _cell_tops(xy: np.ndarray, top: np.ndarray, cell_m: float) -> np.ndarray:
    """Index of the highest point per square cell of ``cell_m`` in the plane (one per cell)."""
    cells = np.floor(xy / cell_m).astype(np.int64)
    key = (cells[:, 0] - cells[:, 0].min()) * (int(cells[:, 1].max() - cells[:, 1].min()) + 1) + \
        (cells[:, 1] - cells[:, 1].min())
    order = np.lexsort((-top, key))  # by cell, highest first
    first = np.ones(len(order), dtype=bool)
    first[1:] = key[order][1:] != key[order][:-1]
    return order[first]


def orthogonal_slope_angle(u: np.ndarray, v: np.ndarray, iterations: int = 3, k_mad: float = 3.0) -> float:
    """Angle (deg, 0-90) of the line through points (u, v) by orthogonal regression (the principal
    axis), refitted after dropping points more than k_mad MADs off it: unlike v(u) or u(v) least
    squares it is not biased towards flat or steep by the scatter in either coordinate, and a
    vertical wall reads 90 deg."""
    pts = np.stack([u, v], axis=1)
    keep = np.ones(len(pts), dtype=bool)
    axis = np.array([1.0, 0.0])
    for _ in range(iterations + 1):
        q = pts[keep] - pts[keep].mean(axis=0)
        _, _, vt = np.linalg.svd(q, full_matrices=False)
        axis = vt[0]
        normal = np.array([-axis[1], axis[0]])
        dist = (pts - pts[keep].mean(axis=0)) @ normal
        mad = float(np.median(np.abs(dist[keep] - np.median(dist[keep]))))
        new = np.abs(dist - np.median(dist[keep])) <= max(k_mad * 1.4826 * mad, 1e-12)
        if np.array_equal(new, keep) or new.sum() < 3:
            break
        keep = new
    return math.degrees(math.atan2(abs(axis[1]), abs(axis[0])))


def static_angle_surface(x: np.ndarray, radius: np.ndarray | float, floor_z: float = 0.0,
                         center_xy: tuple[float, float] = (0.0, 0.0), cell_m: float | None = None,
                         trim: float = 0.15, min_neighbours: int = 2) -> AngleResult:
    """Static angle (deg) from the whole heap surface: a cone fitted to the height map.

    The variant of Fig. 5.12 used by the live calibration: instead of one outermost particle per
    layer on four sides (about 20 points on a heap a few particles high), the highest particle top
    per x-y cell of ``cell_m`` (default one mean diameter) all around the heap gives (radius,
    height) points; one robust line through those between ``trim`` and ``1 - trim`` of the heap's
    height (and above the single layer on the floor), fitted by orthogonal regression (a column
    left standing by a cohesive material reads about 90 deg), gives the slope. ``sides_deg``: the
    four quadrants (+x, -x, +y, -y) fitted separately, for diagnostics.
    """
    x, r = _heap(x, radius, min_neighbours, "static_angle_surface", least=10)
    d = 2.0 * float(np.mean(r))
    cell = d if cell_m is None else float(cell_m)
    top = x[:, 2] + r - float(floor_z)
    k = _cell_tops(x[:, :2], top, cell)
    rho_xy = x[k, :2] - np.asarray(center_xy)
    rho, h = np.hypot(rho_xy[:, 0], rho_xy[:, 1]), top[k]
    hmax = float(np.max(h))
    sel = (h >= max(trim * hmax, 1.5 * d)) & (h <= (1.0 - trim) * hmax)
    if sel.sum() < 6:
        raise DemError(f"static_angle_surface: heap {hmax * 1e3:.1f} mm high gives {int(sel.sum())} surface "
                       f"cells on its slope (need 6); the heap is too flat or too small for cells of "
                       f"{cell * 1e3:.1f} mm")
    angle = orthogonal_slope_angle(rho[sel], h[sel])
    sides, counts = [], []
    ang = np.arctan2(rho_xy[:, 1], rho_xy[:, 0])
    for c in (0.0, math.pi, 0.5 * math.pi, -0.5 * math.pi):
        q = sel & (np.abs(np.angle(np.exp(1j * (ang - c)))) <= 0.25 * math.pi)
        if q.sum() >= 3:
            sides.append(orthogonal_slope_angle(rho[q], h[q]))
            counts.append(int(q.sum()))
    return AngleResult(angle, tuple(sides) or (angle,), tuple(counts) or (int(sel.sum()),))


def dynamic_angle_surface(x: np.ndarray, radius: np.ndarray | float, center: tuple[float, float, float],
                          drum_radius_m: float, length_m: float, cell_m: float | None = None,
                          middle: float = 0.6, min_neighbours: int = 2,
                          bed_only: bool = False) -> AngleResult:
    """Dynamic angle (deg) from the whole free surface of a drum bed (axis y, gravity -z).

    The variant of Fig. 5.13 used by the live calibration on a short drum: the highest particle
    top per x-y cell (default one mean diameter) over the whole length, in the ``middle`` fraction
    of the bed's width, fitted by one robust line z(x). ``sides_deg``: the two halves of the drum
    (towards each end face) fitted separately. ``bed_only``: as in ``dynamic_angle``.
    """
    x, r = _heap(x, radius, min_neighbours, "dynamic_angle_surface")
    d = 2.0 * float(np.mean(r))
    cell = d if cell_m is None else float(cell_m)
    inside = np.abs(x[:, 1] - center[1]) <= 0.5 * length_m
    x, r = x[inside], r[inside]
    if len(x) < 10:
        raise DemError("dynamic_angle_surface: fewer than 10 particles in the drum; is it filled and are "
                       "center/length_m those of the drum?")
    top = x[:, 2] + r
    if bed_only:  # cells' tops of the contiguous bed: drop what lies above a gap in its column
        cells = np.floor(x[:, :2] / cell).astype(np.int64)
        _, col = np.unique(cells, axis=0, return_inverse=True)
        keep = np.zeros(len(x), dtype=bool)
        for c in range(int(col.max()) + 1):
            idx = np.nonzero(col.ravel() == c)[0]
            z = x[idx, 2]
            order = np.argsort(z)
            jumps = np.nonzero(np.diff(z[order]) > 1.5 * d)[0]
            keep[idx[order[: jumps[0] + 1]] if len(jumps) else idx] = True
        top = np.where(keep, top, -np.inf)
    k = _cell_tops(x[:, [0, 1]], top, cell)
    k = k[np.isfinite(top[k])]
    u, w, y = x[k, 0] - center[0], x[k, 2] + r[k] - center[2], x[k, 1] - center[1]
    lo, hi = float(np.min(x[:, 0] - center[0])), float(np.max(x[:, 0] - center[0]))
    c, span = 0.5 * (lo + hi), hi - lo
    sel = np.abs(u - c) <= 0.5 * middle * span
    if sel.sum() < 6:
        raise DemError(f"dynamic_angle_surface: {int(sel.sum())} surface cells across the bed (need 6)")
    slope, _, n = robust_line(u[sel], w[sel])
    sides, counts = [], []
    for half in (y < 0, y >= 0):
        q = sel & half
        if q.sum() >= 3:
            s, _, m = robust_line(u[q], w[q])
            sides.append(abs(math.degrees(math.atan(s))))
            counts.append(m)
    return AngleResult(abs(math.degrees(math.atan(slope))), tuple(sides), tuple(counts))
