"""Slow, obviously correct twins of the DEM kernels (STYLE.md rule 10): an O(n^2) contact
search and the contact law in plain Python, stepping exactly like the compiled loop."""

from __future__ import annotations

import math

import numpy as np

SQRT_5_6 = math.sqrt(5.0 / 6.0)


def naive_pairs_within(x: np.ndarray, radius: np.ndarray, extra: float) -> set[tuple[int, int]]:
    """All pairs i < j with |x_i - x_j| < r_i + r_j + extra, by checking every pair."""
    out = set()
    for i in range(len(x)):
        for j in range(i + 1, len(x)):
            if np.linalg.norm(x[i] - x[j]) < radius[i] + radius[j] + extra:
                out.add((i, j))
    return out


def naive_contact_law(n, delta, vrel, wrel, reff, meff, estar, gstar, beta, mu, mu_r, ced, area, s, r, dt,
                      rolling):
    """The contact law of dem.kernels.contact_law written with numpy vectors."""
    n, vrel, wrel, s, r = (np.asarray(a, float) for a in (n, vrel, wrel, s, r))
    vn = vrel @ n
    vt = vrel - vn * n
    kn = 4.0 / 3.0 * estar * math.sqrt(reff * delta)
    kt = 8.0 * gstar * math.sqrt(reff * delta)
    sn, st = 2.0 * estar * math.sqrt(reff * delta), kt
    gamma_n = -2.0 * SQRT_5_6 * beta * math.sqrt(sn * meff)
    gamma_t = -2.0 * SQRT_5_6 * beta * math.sqrt(st * meff)
    fn = kn * delta - gamma_n * vn
    s = s + vt * dt
    s = s - (s @ n) * n
    ft = -kt * s
    if np.linalg.norm(ft) > mu * abs(fn):
        ft = ft * (mu * abs(fn) / np.linalg.norm(ft))
        s = -ft / kt
    else:
        ft = ft - gamma_t * vt
    mr = np.zeros(3)
    if rolling:
        wt = wrel - (wrel @ n) * n
        r = r + kt * reff**2 * wt * dt
        r = r - (r @ n) * n
        rmax = mu_r * reff * abs(fn)
        if np.linalg.norm(r) > rmax:
            r = r * (rmax / np.linalg.norm(r))
        mr = -r
    return fn - ced * area, ft, mr, s, r


def naive_forces(x, v, omega, radius, mass, mtype, pp, planes, hist, whist, dt, gravity, rolling, cohesion):
    """Forces and torques of all touching pairs (O(n^2)) and planes (rows of point, normal, mtype).

    hist: {(i, j): (s, r)} for i < j; whist: {(i, w): (s, r)}; both updated in place.
    """
    n = len(x)
    f = mass[:, None] * np.asarray(gravity)[None, :]
    t = np.zeros((n, 3))
    for i in range(n):
        for j in range(i + 1, n):
            d = x[i] - x[j]
            dist = np.linalg.norm(d)
            rsum = radius[i] + radius[j]
            if dist >= rsum:
                hist.pop((i, j), None)
                continue
            nrm = d / dist
            vrel = v[i] - v[j] - np.cross(radius[i] * omega[i] + radius[j] * omega[j], nrm)
            p = pp[mtype[i], mtype[j]]
            a2 = radius[i] ** 2 - (dist**2 - radius[j] ** 2 + radius[i] ** 2) ** 2 / (4 * dist**2)
            area = math.pi * max(a2, 0.0) if cohesion else 0.0
            s, r = hist.get((i, j), (np.zeros(3), np.zeros(3)))
            fn, ft, mr, s, r = naive_contact_law(nrm, rsum - dist, vrel, omega[i] - omega[j],
                                                 radius[i] * radius[j] / rsum,
                                                 mass[i] * mass[j] / (mass[i] + mass[j]),
                                                 *p[:6], area, s, r, dt, rolling)
            hist[(i, j)] = (s, r)
            fi = fn * nrm + ft
            f[i] += fi
            f[j] -= fi
            t[i] += np.cross(-radius[i] * nrm, ft) + mr
            t[j] += np.cross(-radius[j] * nrm, ft) - mr
    for w, (point, normal, wtype) in enumerate(planes):
        for i in range(n):
            dist = (x[i] - point) @ normal
            delta = radius[i] - dist
            if not (delta > 0 and dist > -radius[i]):
                whist.pop((i, w), None)
                continue
            vrel = v[i] - radius[i] * np.cross(omega[i], normal)
            area = math.pi * (2 * radius[i] * delta - delta**2) if cohesion else 0.0
            s, r = whist.get((i, w), (np.zeros(3), np.zeros(3)))
            fn, ft, mr, s, r = naive_contact_law(normal, delta, vrel, omega[i], radius[i], mass[i],
                                                 *pp[mtype[i], wtype][:6], area, s, r, dt, rolling)
            whist[(i, w)] = (s, r)
            f[i] += fn * normal + ft
            t[i] += np.cross(-radius[i] * normal, ft) + mr
    return f, t


def naive_step(state: dict, pp, planes, hist, whist, dt, gravity, rolling, cohesion) -> dict:
    """One velocity-Verlet step (half kick, drift, forces, half kick) on copies of the arrays."""
    s = {k: np.array(a, copy=True) for k, a in state.items()}
    inertia = 0.4 * s["mass"] * s["radius"] ** 2
    s["v"] += 0.5 * dt * s["force"] / s["mass"][:, None]
    s["omega"] += 0.5 * dt * s["torque"] / inertia[:, None]
    s["x"] += dt * s["v"]
    s["force"], s["torque"] = naive_forces(s["x"], s["v"], s["omega"], s["radius"], s["mass"], s["mtype"], pp,
                                           planes, hist, whist, dt, gravity, rolling, cohesion)
    s["v"] += 0.5 * dt * s["force"] / s["mass"][:, None]
    s["omega"] += 0.5 * dt * s["torque"] / inertia[:, None]
    return s


# --- triangle meshes (dem/kernels/mesh_geom.py, dem/kernels/mesh_contact.py): slow twins ---------
def _cross(a, b):
    """a x b of two 3-vectors, written out (np.cross is slow on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def closest_point_triangle_naive(p, a, b, c):
    """Closest point of triangle abc to p and its region (0 face, 1-3 corner a-c, 4-6 edge ab, bc, ca).

    Projection onto the plane if it falls inside (barycentric coordinates), else the nearest of
    the three clamped segment projections: a different method from Ericson's region test.
    """
    p, a, b, c = (np.asarray(u, dtype=float) for u in (p, a, b, c))
    n = _cross(b - a, c - a)
    q = p - np.dot(p - a, n) / np.dot(n, n) * n
    # barycentric coordinates of q from sub-triangle areas
    area = np.dot(_cross(b - a, c - a), n)
    wa = np.dot(_cross(c - b, q - b), n) / area
    wb = np.dot(_cross(a - c, q - c), n) / area
    wc = 1.0 - wa - wb
    if min(wa, wb, wc) > 0.0:
        return q, 0
    best = None
    for s0, s1, k0, k1, edge in ((a, b, 1, 2, 4), (b, c, 2, 3, 5), (c, a, 3, 1, 6)):
        t = min(max(np.dot(p - s0, s1 - s0) / np.dot(s1 - s0, s1 - s0), 0.0), 1.0)
        point = s0 + t * (s1 - s0)
        region = k0 if t == 0.0 else (k1 if t == 1.0 else edge)
        d = float(np.linalg.norm(p - point))
        if best is None or d < best[0]:
            best = (d, point, region)
    return best[1], best[2]


def _closest_there_for_all(p, kind, what, vertices, faces):
    """Every triangle holding edge/corner ``what`` finds its closest point to p on it."""
    for ia, ib, ic in np.asarray(faces):
        corners = (int(ia), int(ib), int(ic))
        holds = what <= set(corners) if kind == "e" else what in corners
        if not holds:
            continue
        _, region = closest_point_triangle_naive(p, vertices[ia], vertices[ib], vertices[ic])
        if kind == "e":
            k = region - 4
            if region < 4 or frozenset((corners[k], corners[(k + 1) % 3])) != what:
                return False
        elif not (1 <= region <= 3 and corners[region - 1] == what):
            return False
    return True


def mesh_contacts_naive(x, radius, vertices, faces):
    """Per particle, the set of touched mesh features after de-duplication, by brute force.

    A feature is ("f", triangle), ("e", frozenset of 2 vertices) or ("v", vertex). Rule: a
    face is a contact; an edge or corner only if every triangle of the mesh holding it has its
    closest point on that edge or at that corner (checked over all triangles, touched or not);
    a feature touched through several triangles counts once.
    """
    out = []
    for p, r in zip(np.asarray(x), np.asarray(radius), strict=True):
        touched = set()
        for t, (ia, ib, ic) in enumerate(np.asarray(faces)):
            q, region = closest_point_triangle_naive(p, vertices[ia], vertices[ib], vertices[ic])
            if np.linalg.norm(p - q) >= r:
                continue
            corners = (int(ia), int(ib), int(ic))
            if region == 0:
                touched.add(("f", t))
            elif region <= 3:
                touched.add(("v", corners[region - 1]))
            else:
                k = region - 4
                touched.add(("e", frozenset((corners[k], corners[(k + 1) % 3]))))
        kept = set()
        for kind, what in touched:
            if kind != "f" and not _closest_there_for_all(p, kind, what, vertices, faces):
                continue
            kept.add((kind, what))
        out.append(kept)
    return out


# --- psm: bonds, rounded boxes, convex meshes (slow twins of dem/kernels/bonds.py, rigid.py) ---

def naive_bond_forces(x, v, omega, mass, inertia, pairs, rest, hist, rb, youngs, shear, beta, dt):
    """Parallel bonds (eqs 3.49-3.58) with numpy vectors, one bond at a time; returns
    (force, torque, new_hist) without touching the inputs."""
    x, v, omega = (np.asarray(a, float) for a in (x, v, omega))
    force, torque, hist = np.zeros_like(x), np.zeros_like(x), np.array(hist, float)
    area, ib = np.pi * rb**2, np.pi * rb**4 / 4
    for b, (i, j) in enumerate(pairs):
        lb = rest[b]
        kn, kt = youngs / lb, shear / lb
        d = x[j] - x[i]
        dist = np.linalg.norm(d)
        n = d / dist
        h = dist / 2
        vrel = (v[j] + np.cross(omega[j], -h * n)) - (v[i] + np.cross(omega[i], h * n))
        vn = vrel @ n * n
        vt = vrel - vn
        w = omega[j] - omega[i]
        wn = w @ n * n
        wt = w - wn

        def onto(vec, n=n):
            t = vec - (vec @ n) * n
            nt = np.linalg.norm(t)
            return t * (np.linalg.norm(vec) / nt) if nt > 0 else t

        ft = onto(hist[b, 0:3]) + kt * area * vt * dt
        mt = onto(hist[b, 3:6]) + kn * ib * wt * dt
        mn = hist[b, 6] + kt * 2 * ib * (w @ n) * dt
        me = mass[i] * mass[j] / (mass[i] + mass[j])
        js = inertia[i] * inertia[j] / (inertia[i] + inertia[j])
        damp_f = 2 * beta * np.sqrt(me * kn * area) * vn + 2 * beta * np.sqrt(me * kt * area) * vt
        damp_m = 2 * beta * np.sqrt(js * kt * 2 * ib) * wn + 2 * beta * np.sqrt(js * kn * ib) * wt
        f = kn * area * (dist - lb) * n + ft + damp_f
        ftan = f - (f @ n) * n
        tq = np.cross(h * n, ftan)
        m = mt + mn * n + damp_m
        force[i] += f
        force[j] -= f
        torque[i] += tq + m
        torque[j] += tq - m
        hist[b, 0:3], hist[b, 3:6], hist[b, 6] = ft, mt, mn
    return force, torque, hist


def _quat_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def rounded_box_contact_naive(p, rs, centre, quat, half, rr):
    """(overlap, normal) of a sphere and a rounded box from the box's signed distance function
    (the normal by central differences of it)."""
    rot = _quat_matrix(np.asarray(quat, float))

    def sdf(point):
        local = rot.T @ (np.asarray(point, float) - centre)
        q = np.abs(local) - half
        return np.linalg.norm(np.maximum(q, 0)) + min(q.max(), 0.0) - rr

    h = 1e-7
    grad = np.array([(sdf(p + h * e) - sdf(p - h * e)) / (2 * h) for e in np.eye(3)])
    return (rs - sdf(p), *(grad / np.linalg.norm(grad)))


def closest_point_convex_mesh_naive(p, rs, tri):
    """(overlap, normal) of a sphere and a closed convex mesh: the closest point over every
    triangle (projection inside, else the nearest point of the three edges); a centre inside
    leaves through the nearest face plane."""
    p = np.asarray(p, float)
    best, q_best = np.inf, None
    inside = True
    depth, out_normal = np.inf, None
    for a, b, c in tri:
        nrm = np.cross(b - a, c - a)
        nrm /= np.linalg.norm(nrm)
        if (p - a) @ nrm > 0:
            inside = False
        if -((p - a) @ nrm) < depth:
            depth, out_normal = -((p - a) @ nrm), nrm
        proj = p - ((p - a) @ nrm) * nrm
        m = np.array([b - a, c - a]).T
        uv = np.linalg.lstsq(m, proj - a, rcond=None)[0]
        cands = [proj] if uv.min() >= 0 and uv.sum() <= 1 else []
        for s0, s1 in ((a, b), (b, c), (c, a)):
            t = np.clip((p - s0) @ (s1 - s0) / ((s1 - s0) @ (s1 - s0)), 0, 1)
            cands.append(s0 + t * (s1 - s0))
        for q in cands:
            d = np.linalg.norm(p - q)
            if d < best:
                best, q_best = d, q
    if inside:  # the way out is through the nearest face plane
        return (rs + depth, *out_normal)
    return (rs - best, *((p - q_best) / best))


# --- triangle meshes: the contact forces of fresh contacts (dem/kernels/mesh_contact.py) ---------
def naive_mesh_forces(x, v, omega, radius, mass, mtype, vertices, faces, origin, v_mesh, w_mesh, wall_type,
                      pp, dt, rolling):
    """Force and torque on each particle from a mesh moving at v_mesh, w_mesh (about origin), with
    zero history; and the total force and torque (about origin) on the mesh. The touched features
    come from mesh_contacts_naive; the law from naive_contact_law."""
    feats = mesh_contacts_naive(x, radius, vertices, faces)
    force, torque = np.zeros((len(x), 3)), np.zeros((len(x), 3))
    f_mesh, t_mesh = np.zeros(3), np.zeros(3)
    for i, kept in enumerate(feats):
        for kind, what in kept:
            if kind == "f":
                q, _ = closest_point_triangle_naive(x[i], *vertices[faces[what]])
            elif kind == "e":
                a, b = (vertices[k] for k in sorted(what))
                t = np.clip((x[i] - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
                q = a + t * (b - a)
            else:
                q = vertices[what]
            d = np.linalg.norm(x[i] - q)
            n = (x[i] - q) / d
            ri = radius[i]
            c = x[i] - ri * n
            vrel = v[i] + _cross(omega[i], -ri * n) - (v_mesh + _cross(w_mesh, c - origin))
            p = pp[mtype[i], wall_type]
            delta = ri - d
            area = math.pi * (2 * ri * delta - delta**2)
            fn, ft, mr, _, _ = naive_contact_law(n, delta, vrel, omega[i] - w_mesh, ri, mass[i], *p[:6], area,
                                                 np.zeros(3), np.zeros(3), dt, rolling)
            f = fn * n + ft
            force[i] += f
            torque[i] += _cross(-ri * n, ft) + mr
            f_mesh -= f
            t_mesh += _cross(c - origin, -f) - mr
    return force, torque, f_mesh, t_mesh
