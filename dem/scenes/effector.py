"""The PSM end-effector: the two wheels replaced by an ellipsoid of their radius of action
(reference 4.2.1, Fig. 4.5), written and read as an STL triangle mesh.

The mesh is a latitude-longitude ellipsoid with few nodes (the reference: "a simplified
conversion with a small number of nodes fastens the computation"). It is convex and closed,
which the contact kernel relies on (one contact per sphere, no double counting).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dem.errors import DemError


@dataclass(frozen=True)
class EffectorShape:
    """Ellipsoid of the wheels' radius of action, centred at the effector's reference point."""

    semi_axes_m: tuple[float, float, float] = (0.10, 0.40, 0.10)
    """Semi-axes along X (travel), Y (across) and Z (m): wheels of 100 mm radius; across, the radius
    of action spans the PSM scene's 0.8 m section. A narrower one (0.15 m) lifts a ridge across
    which the parcel, sliding at its friction limit, drifts off sideways: a 2 mm offset reaches the
    section's edge within 4 s; with 0.40 m a 5 mm offset stays within 7 mm."""
    n_longitude: int = 16
    """Segments around Z (16 x 8: 224 triangles). The faceting matters near the transport
    threshold: with 12 x 6 (120) a 0.30 m wave still carries the 0.7 kg parcel past 3.0 m, with
    16 x 8 a 0.40 m wave stalls it at 2.58 m; at the full 0.55 m both pass at 6.7-6.8 s."""
    n_latitude: int = 8
    """Segments pole to pole."""


def ellipsoid_triangles(shape: EffectorShape) -> np.ndarray:
    """Triangles (T, 3, 3) of the ellipsoid, counter-clockwise seen from outside (m)."""
    a = np.asarray(shape.semi_axes_m, dtype=np.float64)
    if np.any(a <= 0) or shape.n_longitude < 3 or shape.n_latitude < 2:
        raise DemError(f"EffectorShape: semi_axes_m {shape.semi_axes_m} must be > 0, n_longitude >= 3 "
                       f"and n_latitude >= 2 (got {shape.n_longitude}, {shape.n_latitude})")
    theta = np.linspace(0.0, np.pi, shape.n_latitude + 1)
    phi = np.linspace(0.0, 2 * np.pi, shape.n_longitude, endpoint=False)

    def point(i: int, j: int) -> np.ndarray:
        t, p = theta[i], phi[j % shape.n_longitude]
        return a * np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])

    tris = []
    for i in range(shape.n_latitude):
        for j in range(shape.n_longitude):
            p00, p01, p10, p11 = point(i, j), point(i, j + 1), point(i + 1, j), point(i + 1, j + 1)
            if i == 0:
                tris.append((p01, p10, p11))
            elif i == shape.n_latitude - 1:
                tris.append((p00, p10, p01))
            elif 2 * j < shape.n_longitude:  # y >= 0: one diagonal ...
                tris.extend(((p00, p10, p01), (p01, p10, p11)))
            else:  # ... y < 0: its mirror image, so that the mesh is symmetric in y as the wheels
                # are (one diagonal all round makes it chiral: it pushes the film sideways)
                tris.extend(((p00, p10, p11), (p00, p11, p01)))
    return np.array(tris)


def face_normals(tri: np.ndarray) -> np.ndarray:
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def write_effector_stl(path: str | Path, shape: EffectorShape = EffectorShape(),
                       scale: float = 1000.0) -> Path:
    """Write the ellipsoid as a binary STL; ``scale`` 1000 writes millimetres as CAD does."""
    from stl import mesh as stl_mesh

    tri = ellipsoid_triangles(shape) * scale
    data = np.zeros(len(tri), dtype=stl_mesh.Mesh.dtype)
    data["vectors"] = tri
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    stl_mesh.Mesh(data, calculate_normals=True).save(str(path))
    return path


def load_convex_stl(path: str | Path, scale: float = 1e-3,
                    tol_m: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Read a closed convex STL mesh: (triangles (T, 3, 3) in m, outward unit normals (T, 3)).

    The vertices are taken relative to the file's origin (the effector's reference point).
    Raises DemError naming the file when it is missing, empty or not convex.
    """
    from stl import mesh as stl_mesh

    path = Path(path)
    if not path.is_file():
        raise DemError(f"{path}: no such STL file (write one with dem.scenes.effector.write_effector_stl)")
    try:
        tri = np.asarray(stl_mesh.Mesh.from_file(str(path)).vectors, dtype=np.float64) * scale
    except (ValueError, OSError, RuntimeError, AssertionError) as exc:
        raise DemError(f"{path}: not a readable STL file ({exc})") from exc
    if len(tri) < 4:
        raise DemError(f"{path}: {len(tri)} triangles; a closed convex effector needs at least 4")
    normals = face_normals(tri)
    centre = tri.reshape(-1, 3).mean(0)
    outward = np.einsum("ij,ij->i", tri[:, 0] - centre, normals)
    normals[outward < 0] *= -1.0  # orient outward whatever the file's winding
    verts = np.unique(tri.reshape(-1, 3).round(12), axis=0)
    heights = np.einsum("tvk,tk->tv", verts[None, :, :] - tri[:, None, 0, :], normals)
    if heights.max() > tol_m + 1e-6 * np.abs(verts).max():
        t = int(np.argmax(heights.max(1)))
        raise DemError(f"{path}: the mesh is not convex (a vertex lies {heights.max():.3g} m outside the "
                       f"plane of triangle {t}); the effector contact needs a convex closed mesh")
    return np.ascontiguousarray(tri), np.ascontiguousarray(normals)
