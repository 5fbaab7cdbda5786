"""A rigid triangle mesh wall, read from STL or given as arrays, with a prescribed motion.

The mesh keeps its vertices in its own body frame; its pose is the world position of its
``origin`` (the point it rotates about, and about which its torque is reported) and a
rotation. Python may change the motion between steps in three ways:

* ``set_motion(velocity=..., angular_velocity=..., origin=...)``: constant velocities (m/s,
  rad/s, world frame) from now on;
* ``set_pose(position, rotation, duration_s=...)``: go to a pose in ``duration_s`` at the
  implied constant velocities, then stop (without a duration: jump there, at rest);
* a motion function ``f(t) -> position`` or ``-> (position, rotation)``: the pose is f(t) at
  every step, the velocity its central difference.

The wall velocity at a contact point c, v + omega x (c - origin), enters damping and
friction. After each step ``force`` (N) and ``torque`` (N m, about the origin) hold the total
contact load on the mesh. Contacts are computed by dem/kernels/mesh_contact.py.

Meshing: on flat and convex parts any tessellation gives one contact per sphere; in a concave
fold (inside a drum, a box corner) each facet the sphere presses is a contact of its own, as in
LIGGGHTS, so keep the facets there larger than the contact patch (the drum of 210 mm with 48
facets of 14 mm is fine for millimetre spheres).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dem.errors import DemError, DemWarning
from dem.geometry.base import Geometry
from dem.geometry.stl_shapes import read_stl, write_stl
from dem.materials import P_MUR

if TYPE_CHECKING:
    from dem.simulation import Simulation

MotionFunction = Callable[[float], Any]
MAX_CELLS = 2_000_000  # cap of the triangle grid (int64 offsets: 16 MB)
SLOTS = 4  # contacts with history per particle and mesh (a box corner needs 3)


@dataclass(frozen=True)
class Motion:
    """Constant prescribed velocities: of the origin (m/s) and about it (rad/s), world frame."""

    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angular_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    origin: tuple[float, float, float] | None = None


# --- rotations as unit quaternions (w, x, y, z) -------------------------------------------
def quat_from_rotvec(rv: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation vector (axis * angle, rad)."""
    angle = float(np.linalg.norm(rv))
    if angle < 1e-300:
        return np.array([1.0, 0.0, 0.0, 0.0])
    axis = np.asarray(rv, dtype=np.float64) / angle
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * axis])


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def quat_from_matrix(r: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation matrix (Shepperd's method, w >= 0)."""
    r = np.asarray(r, dtype=np.float64)
    if r.shape != (3, 3) or not np.allclose(r @ r.T, np.eye(3), atol=1e-9) or np.linalg.det(r) < 0:
        raise DemError(f"rotation must be a proper 3x3 rotation matrix (orthonormal, det +1); "
                       f"got {r.tolist()}")
    tr = np.trace(r)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        k = int(np.argmax(np.diag(r)))
        i, j = (k + 1) % 3, (k + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[k, k] - r[i, i] - r[j, j])
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (r[j, i] - r[i, j]) / s
        q[1 + k] = 0.25 * s
        q[1 + i] = (r[i, k] + r[k, i]) / s
        q[1 + j] = (r[j, k] + r[k, j]) / s
    q = np.array(q)
    return (q if q[0] >= 0 else -q) / np.linalg.norm(q)


def rotvec_between(q_from: np.ndarray, q_to: np.ndarray) -> np.ndarray:
    """The rotation vector (rad, world frame) that turns q_from into q_to, the short way."""
    conj = q_from * np.array([1.0, -1.0, -1.0, -1.0])
    d = quat_mul(q_to, conj)
    if d[0] < 0:
        d = -d
    s = float(np.linalg.norm(d[1:]))
    if s < 1e-300:
        return np.zeros(3)
    return d[1:] / s * 2.0 * math.atan2(s, d[0])


def rotation_matrix(axis: tuple[float, float, float], angle_rad: float) -> np.ndarray:
    """Rotation matrix about ``axis`` by ``angle_rad`` (right hand)."""
    a = np.asarray(axis, dtype=np.float64)
    return quat_to_matrix(quat_from_rotvec(a / np.linalg.norm(a) * angle_rad))


def _as_rotation(rotation: Any) -> np.ndarray:
    """A quaternion from a 3x3 matrix or a rotation vector (3,)."""
    r = np.asarray(rotation, dtype=np.float64)
    if r.shape == (3,):
        return quat_from_rotvec(r)
    return quat_from_matrix(r)


def _vec3(value: Any, what: str) -> np.ndarray:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise DemError(f"{what} must be 3 finite numbers (x, y, z); got {value!r}")
    return a


class TriangleMesh(Geometry):
    """A rigid triangle-mesh wall of material type ``material_type`` (see the module docstring)."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, *, material_type: int = 0,
                 name: str = "mesh", origin: tuple[float, float, float] | None = None,
                 motion: Motion | dict | MotionFunction | None = None):
        v = np.asarray(vertices, dtype=np.float64)
        f = np.asarray(faces, dtype=np.int64)
        problems = []
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 3:
            problems.append(f"vertices must be (V >= 3, 3); got shape {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            problems.append(f"faces must be (F >= 1, 3) vertex indices; got shape {f.shape}")
        elif len(v) and (f.min() < 0 or f.max() >= len(v)):
            problems.append(f"faces index vertices {f.min()}..{f.max()} but there are {len(v)}")
        if v.size and not np.all(np.isfinite(v)):
            problems.append("vertices hold non-finite values")
        if problems:
            raise DemError(f"mesh '{name}': " + "; ".join(problems))
        cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        area2 = np.linalg.norm(cross, axis=1)
        ok = area2 > 1e-14 * max(float(np.ptp(v, axis=0).max()), 1e-300) ** 2
        if not np.any(ok):
            raise DemError(f"mesh '{name}': every triangle has zero area")
        f, cross, area2 = f[ok], cross[ok], area2[ok]
        self.name = name
        self.material_type = int(material_type)
        self.faces = np.ascontiguousarray(f)
        self._normals_b = np.ascontiguousarray(cross / area2[:, None])
        self._build_edges()
        o = 0.5 * (v.min(axis=0) + v.max(axis=0)) if origin is None else _vec3(origin, "origin")
        self._verts_b = np.ascontiguousarray(v - o)
        self._origin = o.copy()
        self._q = np.array([1.0, 0.0, 0.0, 0.0])
        self._rot, self._rot_of = np.eye(3), self._q
        self._vel = np.zeros(3)
        self._omega = np.zeros(3)
        self._function: MotionFunction | None = None
        self._segment: tuple[np.ndarray, np.ndarray, float] | None = None  # target o, q, remaining s
        self._fn_ready = False
        self.force = np.zeros(3)
        self.torque = np.zeros(3)
        self._grid: tuple | None = None
        self._margin = 0.0
        self._hist_n = np.zeros((2, 0), dtype=np.int32)
        self._hist_tri = np.zeros((2, 0, SLOTS), dtype=np.int32)
        self._hist = np.zeros((2, 0, SLOTS, 6))
        self._parity = 0
        self.overflow_count = 0
        self._table: np.ndarray | None = None
        self._rolling = False
        self._sums = np.zeros((0, 7))
        self._overflow = np.zeros(0, dtype=np.uint8)
        if isinstance(motion, dict):  # from a scenario file: the fields of Motion
            unknown = set(motion) - {"velocity", "angular_velocity", "origin"}
            if unknown:
                raise DemError(f"mesh '{name}': motion has unknown keys {sorted(unknown)} "
                               "(allowed: velocity, angular_velocity, origin)")
            motion = Motion(**motion)
        if isinstance(motion, Motion):
            self.set_motion(motion.velocity, motion.angular_velocity, motion.origin)
        elif callable(motion):
            self.set_motion_function(motion)
        elif motion is not None:
            raise DemError(f"mesh '{name}': motion must be a Motion, a function f(t) or None; got {motion!r}")

    @classmethod
    def from_stl(cls, path: str | Path, *, scale: float = 1.0, weld_tol: float = 0.0,
                 **kwargs: Any) -> TriangleMesh:
        """Load an STL file; ``scale`` converts its units to metres (1e-3 for mm)."""
        v, f = read_stl(path, scale=scale, weld_tol=weld_tol)
        kwargs.setdefault("name", Path(path).stem)
        return cls(v, f, **kwargs)

    def _build_edges(self) -> None:
        f = self.faces
        pairs = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2)
        pairs.sort(axis=1)
        edges, inverse = np.unique(pairs, axis=0, return_inverse=True)
        self.edge_verts = np.ascontiguousarray(edges.astype(np.int64))
        self.tri_edges = np.ascontiguousarray(inverse.reshape(-1, 3).astype(np.int64))

    # --- pose and motion -----------------------------------------------------------------
    @property
    def origin(self) -> np.ndarray:
        """World position of the mesh origin (m): the pivot, and the point torques are about."""
        return self._origin.copy()

    @property
    def rotation(self) -> np.ndarray:
        """Body-to-world rotation matrix (identity as loaded)."""
        return self._matrix().copy()

    def _matrix(self) -> np.ndarray:
        if self._rot_of is not self._q:  # every change of the pose assigns a new quaternion array
            self._rot, self._rot_of = quat_to_matrix(self._q), self._q
        return self._rot

    @property
    def velocity(self) -> np.ndarray:
        return self._vel.copy()

    @property
    def angular_velocity(self) -> np.ndarray:
        return self._omega.copy()

    @property
    def vertices(self) -> np.ndarray:
        """World coordinates of the vertices (m), a new array."""
        return self._origin + self._verts_b @ self.rotation.T

    def set_motion(self, velocity: Any = None, angular_velocity: Any = None, origin: Any = None) -> None:
        """Constant velocities from now on (None keeps the current value); ``origin`` moves the pivot."""
        self._function = None
        self._segment = None
        if origin is not None:
            new = _vec3(origin, f"mesh '{self.name}': origin")
            shift = self.rotation.T @ (self._origin - new)
            self._verts_b = np.ascontiguousarray(self._verts_b + shift)
            if self._grid is not None:
                self._grid = (self._grid[0] + shift, *self._grid[1:])
            self._origin = new
        if velocity is not None:
            self._vel = _vec3(velocity, f"mesh '{self.name}': velocity")
        if angular_velocity is not None:
            self._omega = _vec3(angular_velocity, f"mesh '{self.name}': angular_velocity")

    def set_pose(self, position: Any, rotation: Any = None, duration_s: float | None = None) -> None:
        """Move the origin to ``position`` with ``rotation`` (3x3 or rotation vector; None keeps it).

        With ``duration_s`` the mesh gets there in that time at constant velocities (which enter
        the contacts), then stops; without, it jumps there and is at rest.
        """
        pos = _vec3(position, f"mesh '{self.name}': position")
        q = self._q.copy() if rotation is None else _as_rotation(rotation)
        self._function = None
        if duration_s is None:
            self._origin, self._q = pos, q
            self._vel, self._omega = np.zeros(3), np.zeros(3)
            self._segment = None
            return
        if not duration_s > 0:
            raise DemError(f"mesh '{self.name}': set_pose duration_s={duration_s} must be > 0 "
                           "(or None to jump)")
        self._vel = (pos - self._origin) / duration_s
        self._omega = rotvec_between(self._q, q) / duration_s
        self._segment = (pos, q, float(duration_s))

    def set_motion_function(self, function: MotionFunction) -> None:
        """Prescribe the pose as ``function(t) -> position`` or ``-> (position, rotation)``."""
        self._segment = None
        self._function = function
        self._fn_ready = False

    def _pose_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        out = self._function(t)  # type: ignore[misc]
        if isinstance(out, tuple) and len(out) == 2:
            return _vec3(out[0], f"mesh '{self.name}': motion function position"), _as_rotation(out[1])
        return _vec3(out, f"mesh '{self.name}': motion function position at t={t}"), self._q

    def _apply_function(self, t: float, dt: float) -> None:
        (o0, q0), (o1, q1), (o2, q2) = self._pose_at(t - dt), self._pose_at(t), self._pose_at(t + dt)
        self._origin, self._q = o1, q1
        self._vel = (o2 - o0) / (2.0 * dt)
        self._omega = rotvec_between(q0, q2) / (2.0 * dt)
        self._fn_ready = True

    def update(self, time_s: float, dt_s: float) -> None:
        """Advance the pose from ``time_s`` to ``time_s + dt_s``."""
        if self._function is not None:
            self._apply_function(time_s + dt_s, dt_s)
            return
        if self._segment is not None and self._segment[2] <= dt_s * (1.0 + 1e-9):
            self._origin, self._q = self._segment[0].copy(), self._segment[1].copy()
            self._vel, self._omega = np.zeros(3), np.zeros(3)
            self._segment = None
            return
        self._origin = self._origin + self._vel * dt_s
        wx, wy, wz = (float(c) * dt_s for c in self._omega)
        angle = math.sqrt(wx * wx + wy * wy + wz * wz)
        if angle > 0.0:  # q <- exp(omega dt / 2) q, on floats (this runs every step)
            s = math.sin(0.5 * angle) / angle
            a0, a1, a2, a3 = math.cos(0.5 * angle), s * wx, s * wy, s * wz
            b0, b1, b2, b3 = (float(c) for c in self._q)
            q = (a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3, a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
                 a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1, a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0)
            norm = math.sqrt(sum(c * c for c in q))
            self._q = np.array([c / norm for c in q])
        if self._segment is not None:
            self._segment = (self._segment[0], self._segment[1], self._segment[2] - dt_s)

    # --- contacts ----------------------------------------------------------------------------
    def _ensure_grid(self, rmax: float) -> None:
        if self._grid is not None and rmax <= self._margin:
            return
        from dem.kernels.mesh_geom import bin_triangles

        margin = max(rmax, 1e-12)
        lo = self._verts_b.min(axis=0) - margin
        span = self._verts_b.max(axis=0) + margin - lo
        h = 2.0 * margin
        h = max(h, float(np.prod(span) / MAX_CELLS) ** (1.0 / 3.0))
        dims = np.maximum(np.ceil(span / h).astype(np.int64), 1)
        while int(np.prod(dims)) > MAX_CELLS:  # long thin meshes: the volume bound is not enough
            h *= 1.25
            dims = np.maximum(np.ceil(span / h).astype(np.int64), 1)
        start, tris = bin_triangles(self._verts_b, self.faces, lo, h, dims, margin)
        self._grid = (lo, h, dims, start, tris)
        self._margin = margin

    def _ensure_history(self, n: int) -> None:
        have = self._hist_n.shape[1]
        if n <= have:
            return
        cap = max(n, 2 * have, 64)
        hn = np.zeros((2, cap), dtype=np.int32)
        ht = np.full((2, cap, SLOTS), -1, dtype=np.int32)
        hh = np.zeros((2, cap, SLOTS, 6))
        hn[:, :have], ht[:, :have], hh[:, :have] = self._hist_n, self._hist_tri, self._hist
        self._hist_n, self._hist_tri, self._hist = hn, ht, hh
        self._overflow = np.zeros(cap, dtype=np.uint8)

    def _prepare_contacts(self, sim: Simulation) -> np.ndarray:
        """Grid, history buffers and material check for sim's particles; returns the pair table."""
        st = sim.state
        self._ensure_grid(float(st.radius.max()))
        self._ensure_history(st.n)
        table = sim.materials.pair_table()
        if table is not self._table:  # a new table: check the type once, note whether rolling is on
            if not 0 <= self.material_type < table.shape[0]:
                raise DemError(f"mesh '{self.name}': material_type {self.material_type} does not exist "
                               f"({table.shape[0]} types); add it with Materials.add_type")
            self._table, self._rolling = table, bool(np.any(table[:, :, P_MUR] > 0))
        return table

    def add_forces(self, sim: Simulation) -> None:
        """Add the contact forces of this mesh to the particles; sets ``force`` and ``torque``."""
        from dem.kernels.mesh_contact import CHUNK, mesh_forces, mesh_forces_serial
        from dem.simulation import PARALLEL_MIN

        st = sim.state
        n = st.n
        if self._function is not None and not self._fn_ready:
            self._apply_function(float(sim.time), float(sim.dt))
        # The simulation's setup pass (before its first step, or on compute_forces) evaluates
        # forces with dt = 0 so that histories do not advance; do the same here.
        dt = float(sim.dt) if getattr(sim, "_forces_ready", True) else 0.0
        self.force, self.torque = np.zeros(3), np.zeros(3)
        if n == 0:
            return
        table = self._prepare_contacts(sim)
        lo, h, dims, start, tris = self._grid  # type: ignore[misc]
        pose = np.concatenate([self._origin, self._matrix().ravel()])
        motion = np.concatenate([self._vel, self._omega])
        p, q = self._parity, 1 - self._parity
        nch = (n + CHUNK - 1) // CHUNK
        if self._sums.shape[0] < nch:
            self._sums = np.zeros((nch, 7))
        sums = self._sums[:nch]
        overflow = self._overflow[:n]
        parallel = sim.parallel if getattr(sim, "parallel", None) is not None else n >= PARALLEL_MIN
        kernel = mesh_forces if parallel else mesh_forces_serial
        kernel(n, st.x, st.v, st.omega, st.radius, st.mass, st.mtype, st.force, st.torque,
               self._verts_b, self.faces, self.tri_edges, self.edge_verts, self._normals_b,
               lo, h, dims, start, tris, pose, motion, self.material_type, table, dt, self._rolling,
               self._hist_n[p], self._hist_tri[p], self._hist[p],
               self._hist_n[q], self._hist_tri[q], self._hist[q], sums, overflow)
        self._parity = q
        total = sums.sum(axis=0)
        self.force, self.torque = total[:3], total[3:6]
        self._count_overflow(int(total[6]), "particle(s) touch", stacklevel=3)

    # --- the compiled step loop (dem/kernels/mesh_driver.py) ---------------------------------
    def compiled_steps(self, dt_s: float, limit: int) -> int:
        """How many of the next steps (at most ``limit``) the compiled loop may take: all while the
        velocities are constant, none with a motion function, up to the end of a set_pose move."""
        if self._function is not None:
            return 0
        if self._segment is None:
            return limit
        remaining, k = self._segment[2], 0
        while k < limit and not remaining <= dt_s * (1.0 + 1e-9):  # update()'s test of the last step
            remaining -= dt_s
            k += 1
        return k

    def _count_overflow(self, bad: int, what: str, stacklevel: int) -> None:
        """Count contacts the kernel had no room for and warn the user (never silently dropped)."""
        from dem.kernels.mesh_contact import MAX_CANDIDATES

        if not bad:
            return
        self.overflow_count += bad
        warnings.warn(f"mesh '{self.name}': {bad} {what} more triangles than the kernel keeps "
                      f"({MAX_CANDIDATES} candidates, {SLOTS} contacts with history); some contacts "
                      "were left out: coarsen the mesh (triangles not much smaller than the particles)",
                      DemWarning, stacklevel=stacklevel)

    def _pack(self, sim: Simulation) -> tuple:
        """The arrays the compiled loop advances in place (layout: dem/kernels/mesh_driver.py)."""
        from dem.kernels.mesh_contact import CHUNK

        n = sim.state.n
        self._prepare_contacts(sim)
        lo, h, dims, start, tris = self._grid  # type: ignore[misc]
        nch = (n + CHUNK - 1) // CHUNK
        if self._sums.shape[0] < nch:
            self._sums = np.zeros((nch, 7))
        pose = np.concatenate([self._origin, self._matrix().ravel()])
        motion = np.concatenate([self._vel, self._omega])
        scal = np.array([h, self.material_type, float(self._rolling), self._parity, 0.0])
        return (self._verts_b, self.faces, self.tri_edges, self.edge_verts, self._normals_b, lo, dims, start,
                tris, pose, motion, self._q.copy(), self._hist_n, self._hist_tri, self._hist, self._sums,
                self._overflow, scal)

    def _unpack(self, packed: tuple, steps: int, dt_s: float, n: int) -> None:
        """Take back the pose, history parity and loads after ``steps`` compiled steps."""
        from dem.kernels.mesh_contact import CHUNK

        if steps == 0:
            return
        pose, q, scal = packed[9], packed[11], packed[17]
        self._origin, self._q = pose[:3].copy(), q.copy()
        self._parity = int(scal[3])
        if self._segment is not None:
            remaining = self._segment[2]
            for _ in range(steps):  # as update() counts it, step by step
                remaining -= dt_s
            self._segment = (self._segment[0], self._segment[1], remaining)
        total = self._sums[:(n + CHUNK - 1) // CHUNK].sum(axis=0)
        self.force, self.torque = total[:3], total[3:6]
        self._count_overflow(int(scal[4]), f"particle contact(s) over {steps} steps touched",
                             stacklevel=4)

    def kept_contacts(self, x: np.ndarray, radius: np.ndarray) -> np.ndarray:
        """(particle, triangle, region) of the contacts spheres (x, radius) would have now.

        Region: 0 face, 1-3 corner A-C, 4-6 edge AB, BC, CA of the triangle (mesh_geom codes).
        A sphere with more candidate triangles than the kernel keeps is not flagged here (the
        force kernel warns).
        """
        from dem.kernels.mesh_contact import MAX_CANDIDATES, kept_contacts

        x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
        radius = np.ascontiguousarray(radius, dtype=np.float64).reshape(-1)
        self._ensure_grid(float(radius.max()))
        lo, h, dims, start, tris = self._grid  # type: ignore[misc]
        pose = np.concatenate([self._origin, self.rotation.ravel()])
        out = np.zeros((len(x) * MAX_CANDIDATES, 3), dtype=np.int64)
        rows = kept_contacts(len(x), x, radius, self._verts_b, self.faces, self.tri_edges, self.edge_verts,
                             pose, lo, h, dims, start, tris, out)
        return out[:rows]

    @property
    def n_contacts(self) -> int:
        """Contacts (after de-duplication) in the last ``add_forces``."""
        return int(self._hist_n[self._parity].sum()) if self._hist_n.shape[1] else 0

    def contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """(particle index, triangle index) of each contact of the last step (with history kept)."""
        hn, ht = self._hist_n[self._parity], self._hist_tri[self._parity]
        idx = np.repeat(np.arange(len(hn)), hn)
        slot = np.concatenate([np.arange(k) for k in hn]) if len(hn) else np.zeros(0, dtype=np.int64)
        return idx, ht[idx, slot.astype(np.int64)]

    def history(self) -> np.ndarray:
        """(C, 6) tangential spring (m) and rolling torque (N m) of the contacts() of the last step."""
        hn = self._hist_n[self._parity]
        idx = np.repeat(np.arange(len(hn)), hn)
        slot = np.concatenate([np.arange(k) for k in hn]).astype(np.int64) if len(hn) else idx
        return self._hist[self._parity][idx, slot]

    # --- checkpoints and output ------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        p = self._parity
        n = self._hist_n.shape[1]
        seg = self._segment
        return {"origin": self._origin.copy(), "q": self._q.copy(), "velocity": self._vel.copy(),
                "angular_velocity": self._omega.copy(), "verts_b": self._verts_b.copy(),
                "margin": np.array(self._margin),
                "segment": np.zeros(0) if seg is None else np.concatenate([seg[0], seg[1], [seg[2]]]),
                "hist_n": self._hist_n[p, :n].copy(), "hist_tri": self._hist_tri[p, :n].copy(),
                "hist": self._hist[p, :n].copy(), "has_function": np.array(self._function is not None)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a state_dict; a motion function is code, not state: set it again afterwards."""
        self._origin = np.array(state["origin"], dtype=np.float64)
        self._q = np.array(state["q"], dtype=np.float64)
        self._vel = np.array(state["velocity"], dtype=np.float64)
        self._omega = np.array(state["angular_velocity"], dtype=np.float64)
        self._verts_b = np.ascontiguousarray(state["verts_b"], dtype=np.float64)
        seg = np.asarray(state["segment"])
        self._segment = None if seg.size == 0 else (seg[:3].copy(), seg[3:7].copy(), float(seg[7]))
        self._grid, self._margin = None, 0.0
        margin = float(state["margin"])
        if margin > 0:
            self._ensure_grid(margin)
        n = len(state["hist_n"])
        self._hist_n = np.zeros((2, 0), dtype=np.int32)
        self._hist_tri = np.zeros((2, 0, SLOTS), dtype=np.int32)
        self._hist = np.zeros((2, 0, SLOTS, 6))
        self._ensure_history(n)
        self._parity = 0
        self._hist_n[0], self._hist_tri[0], self._hist[0] = state["hist_n"], state["hist_tri"], state["hist"]
        if bool(state["has_function"]) and self._function is None:
            warnings.warn(f"mesh '{self.name}': the checkpoint was moving by a motion function, which "
                          "is code and not saved; pass motion=f when building the mesh for Simulation.load, "
                          "or call set_motion_function(f) (until then it keeps its last velocities)",
                          DemWarning, stacklevel=2)

    def write_vtk(self, path: str | Path, *, binary: bool = True) -> Path:
        """The mesh at its current pose as .vtp (cell data: triangle normal) or .stl."""
        from dem.vtk import write_mesh

        normals = self._normals_b @ self.rotation.T
        return write_mesh(path, self.vertices, self.faces, cell_data={"normal": normals}, binary=binary)

    def write_stl(self, path: str | Path, *, scale: float = 1.0) -> Path:
        """The mesh at its current pose as binary STL (coordinates times ``scale``)."""
        return write_stl(path, self.vertices, self.faces, scale=scale)


def add_mesh(sim: Simulation, source: str | Path | TriangleMesh | tuple[np.ndarray, np.ndarray], *,
             material_type: int | str = 0, motion: Motion | MotionFunction | None = None,
             scale: float = 1.0, name: str | None = None,
             origin: tuple[float, float, float] | None = None) -> TriangleMesh:
    """Add a mesh wall to ``sim``: an STL path, (vertices, faces) arrays or a TriangleMesh."""
    mt = sim.materials.index(material_type)
    if isinstance(source, TriangleMesh):
        mesh = source
    elif isinstance(source, (str, Path)):
        mesh = TriangleMesh.from_stl(source, scale=scale, material_type=mt, origin=origin, motion=motion,
                                     **({"name": name} if name else {}))
    else:
        v, f = source
        mesh = TriangleMesh(np.asarray(v) * scale, f, material_type=mt, origin=origin, motion=motion,
                            name=name or "mesh")
    sim.add_geometry(mesh)
    return mesh
