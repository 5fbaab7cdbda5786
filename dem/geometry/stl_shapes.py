"""Triangle meshes of simple shapes, and STL reading and writing (numpy-stl).

Scenes generate their walls here (a box or container, the end-effector ellipsoid, a drum,
a funnel) and may write them as STL so that a scenario can name the file, as it would a CAD
export. Every builder returns ``(vertices, faces)``: float64 (V, 3) in metres and int64
(F, 3) vertex indices, counter-clockwise seen from outside (normals point out of a solid,
into the space of a container's contents for the open shapes where noted).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dem.errors import DemError

Mesh = tuple[np.ndarray, np.ndarray]


def _grid_quad(origin: np.ndarray, du: np.ndarray, dv: np.ndarray, nu: int, nv: int) -> Mesh:
    """A planar quad origin + s du + t dv (s, t in [0, 1]) split into nu x nv cells of 2 triangles."""
    s = np.linspace(0.0, 1.0, nu + 1)
    t = np.linspace(0.0, 1.0, nv + 1)
    ss, tt = np.meshgrid(s, t, indexing="ij")
    verts = origin + ss.reshape(-1, 1) * du + tt.reshape(-1, 1) * dv
    idx = np.arange((nu + 1) * (nv + 1)).reshape(nu + 1, nv + 1)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return verts, faces


def merge(*meshes: Mesh, tol: float = 0.0) -> Mesh:
    """Concatenate meshes and weld vertices that coincide (within ``tol`` metres)."""
    verts, faces, base = [], [], 0
    for v, f in meshes:
        verts.append(np.asarray(v, dtype=np.float64))
        faces.append(np.asarray(f, dtype=np.int64) + base)
        base += len(v)
    return weld(np.concatenate(verts), np.concatenate(faces), tol=tol)


def weld(vertices: np.ndarray, faces: np.ndarray, tol: float = 0.0) -> Mesh:
    """Merge duplicate vertices (exactly equal, or equal after rounding to ``tol`` metres).

    STL stores a triangle soup; edges and vertices shared by triangles must be shared
    indices so that contacts with them are not counted twice. Faces that become degenerate
    (two equal corners) are dropped.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    key = np.round(vertices / tol) if tol > 0 else vertices
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    new_faces = inverse.reshape(-1)[np.asarray(faces, dtype=np.int64)]
    ok = (
        (new_faces[:, 0] != new_faces[:, 1])
        & (new_faces[:, 1] != new_faces[:, 2])
        & (new_faces[:, 2] != new_faces[:, 0])
    )
    new_faces = new_faces[ok]
    # Drop vertices no face uses (a fan centre of a cap left out, say).
    used = np.zeros(len(first), dtype=bool)
    used[new_faces.ravel()] = True
    renumber = np.cumsum(used) - 1
    return vertices[first][used], renumber[new_faces]


def box(lo: tuple[float, float, float], hi: tuple[float, float, float], *, open_top: bool = False,
        divisions: int = 1) -> Mesh:
    """An axis-aligned box [lo, hi] (m); ``open_top`` leaves out the +z face (a container).

    ``divisions`` splits each face into divisions x divisions squares (more, smaller triangles).
    """
    lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if np.any(hi_a <= lo_a):
        raise DemError(f"box: hi {tuple(hi_a)} must exceed lo {tuple(lo_a)} in every axis")
    n = int(divisions)
    ex, ey, ez = (np.eye(3) * (hi_a - lo_a))
    x0, y0, z0 = lo_a
    quads = [
        (lo_a, ey, ex),  # bottom, normal -z
        (lo_a, ex, ez),  # y = lo, normal -y
        (lo_a, ez, ey),  # x = lo, normal -x
        (np.array([hi_a[0], y0, z0]), ey, ez),  # x = hi, normal +x
        (np.array([x0, hi_a[1], z0]), ez, ex),  # y = hi, normal +y
    ]
    if not open_top:
        quads.append((np.array([x0, y0, hi_a[2]]), ex, ey))  # top, normal +z
    return merge(*(_grid_quad(o, du, dv, n, n) for o, du, dv in quads), tol=1e-12)


def rectangle(center: tuple[float, float, float], size: tuple[float, float], *, nx: int = 1,
              ny: int = 1) -> Mesh:
    """A horizontal rectangle (normal +z) of size (sx, sy) m centred at ``center``, nx x ny cells."""
    c = np.asarray(center, dtype=np.float64)
    sx, sy = size
    origin = c - np.array([sx / 2, sy / 2, 0.0])
    return _grid_quad(origin, np.array([sx, 0.0, 0.0]), np.array([0.0, sy, 0.0]), nx, ny)


def _midpoint(verts: list[np.ndarray], cache: dict[tuple[int, int], int], i: int, j: int) -> int:
    """Index of the (new or cached) unit-sphere point halfway between vertices i and j."""
    key = (min(i, j), max(i, j))
    if key not in cache:
        m = verts[i] + verts[j]
        verts.append(m / np.linalg.norm(m))
        cache[key] = len(verts) - 1
    return cache[key]


def _icosphere(subdivisions: int) -> Mesh:
    """A unit sphere from a subdivided icosahedron (nearly uniform triangles)."""
    p = (1.0 + 5.0**0.5) / 2.0
    v = [[-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0], [0, -1, p], [0, 1, p], [0, -1, -p],
         [0, 1, -p], [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1]]
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
         [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
         [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    verts = [np.array(x, dtype=np.float64) / np.linalg.norm(x) for x in v]
    faces = [tuple(x) for x in f]
    for _ in range(subdivisions):
        cache: dict[tuple[int, int], int] = {}
        new = []
        for a, b, c in faces:
            ab, bc, ca = (_midpoint(verts, cache, i, j) for i, j in ((a, b), (b, c), (c, a)))
            new += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = new
    return np.array(verts), np.array(faces, dtype=np.int64)


def ellipsoid(center: tuple[float, float, float], semi_axes: tuple[float, float, float], *,
              subdivisions: int = 3) -> Mesh:
    """An ellipsoid with semi-axes (a, b, c) m along x, y, z (the PSM end-effector, Fig. 4.5).

    ``subdivisions`` of an icosahedron: 3 gives 1280 triangles.
    """
    if min(semi_axes) <= 0:
        raise DemError(f"ellipsoid: semi_axes {semi_axes} must all be positive")
    v, f = _icosphere(int(subdivisions))
    return v * np.asarray(semi_axes, dtype=np.float64) + np.asarray(center, dtype=np.float64), f


def _ring(radius: float, z: float, n: int) -> np.ndarray:
    phi = np.arange(n) * (2.0 * np.pi / n)
    return np.stack([radius * np.cos(phi), radius * np.sin(phi), np.full(n, z)], 1)


def frustum(r_bottom: float, r_top: float, z_bottom: float, z_top: float, *, segments: int = 48,
            bottom_cap: bool = False, top_cap: bool = False) -> Mesh:
    """The lateral surface of a cone frustum about the z axis (a funnel when r_top > r_bottom).

    Caps close the bottom/top with a fan of triangles (a radius of 0 needs no cap).
    """
    n = int(segments)
    if n < 3 or r_bottom < 0 or r_top < 0 or z_top <= z_bottom:
        raise DemError(f"frustum: need segments >= 3, radii >= 0 and z_top > z_bottom "
                       f"(got {segments}, {r_bottom}, {r_top}, {z_bottom}, {z_top})")
    verts = np.concatenate([_ring(r_bottom, z_bottom, n), _ring(r_top, z_top, n),
                            [[0.0, 0.0, z_bottom], [0.0, 0.0, z_top]]])
    i = np.arange(n)
    j = (i + 1) % n
    faces = [np.stack([i, j, n + j], 1), np.stack([i, n + j, n + i], 1)]
    if bottom_cap:
        faces.append(np.stack([np.full(n, 2 * n), j, i], 1))
    if top_cap:
        faces.append(np.stack([np.full(n, 2 * n + 1), n + i, n + j], 1))
    return weld(verts, np.concatenate(faces), tol=1e-12)


def cylinder(radius: float, z_bottom: float, z_top: float, *, segments: int = 48,
             caps: bool = False, length_divisions: int = 1) -> Mesh:
    """A cylinder of ``radius`` m about the z axis (a drum with ``caps``); rotate it with the mesh pose."""
    n, m = int(segments), int(length_divisions)
    parts = []
    zs = np.linspace(z_bottom, z_top, m + 1)
    for k in range(m):
        parts.append(frustum(radius, radius, zs[k], zs[k + 1], segments=n,
                             bottom_cap=caps and k == 0, top_cap=caps and k == m - 1))
    return merge(*parts, tol=1e-12)


def write_stl(path: str | Path, vertices: np.ndarray, faces: np.ndarray, *, scale: float = 1.0,
              ascii: bool = False) -> Path:
    """Write a triangle mesh as STL (binary unless ``ascii``); coordinates are multiplied by ``scale``.

    ``scale=1000`` writes millimetres, as CAD tools do.
    """
    from stl import mesh as stl_mesh

    v = np.asarray(vertices, dtype=np.float64) * scale
    f = np.asarray(faces, dtype=np.int64)
    data = np.zeros(len(f), dtype=stl_mesh.Mesh.dtype)
    data["vectors"] = v[f]
    out = stl_mesh.Mesh(data, calculate_normals=True)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    from stl import Mode

    out.save(str(path), mode=Mode.ASCII if ascii else Mode.BINARY)
    return path


def read_stl(path: str | Path, *, scale: float = 1.0, weld_tol: float = 0.0) -> Mesh:
    """Read an STL file (ASCII or binary) into welded (vertices, faces); ``scale`` converts to metres.

    STL from CAD is usually in millimetres: pass ``scale=1e-3``. Vertices within ``weld_tol``
    (in the file's units) are merged; the default merges only identical coordinates.
    """
    from stl import mesh as stl_mesh

    path = Path(path)
    if not path.is_file():
        raise DemError(f"{path}: no such STL file (check the path; relative paths start at "
                       f"the working directory {Path.cwd()})")
    try:
        m = stl_mesh.Mesh.from_file(str(path), calculate_normals=False)
    except (ValueError, OSError, RuntimeError, AssertionError) as exc:
        raise DemError(f"{path}: not a readable STL file ({exc})") from exc
    tri = np.asarray(m.vectors, dtype=np.float64).reshape(-1, 3)
    if len(tri) == 0:
        raise DemError(f"{path}: the STL file holds no triangles")
    if not np.all(np.isfinite(tri)):
        raise DemError(f"{path}: the STL file holds non-finite coordinates")
    faces = np.arange(len(tri)).reshape(-1, 3)
    v, f = weld(tri, faces, tol=weld_tol)
    if len(f) == 0:
        raise DemError(f"{path}: every triangle is degenerate (zero area)")
    return v * scale, f
