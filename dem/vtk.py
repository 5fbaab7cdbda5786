"""VTK output for ParaView: particles and triangle meshes as XML PolyData (.vtp), time series as .pvd.

Written with numpy and the standard library only. Data arrays are inline base64 binary
(``binary=True``, compact; uncompressed, a UInt64 byte-count header encoded together with
the data, as VTK's own writer does) or ascii (readable by eye). Particles are points
with one vertex cell each, so ParaView's "Point Gaussian" representation or a Glyph filter
(scale by ``radius``) shows them as spheres.

A ``PvdSeries`` rewrites its .pvd after every frame, so the frames written before a crash
stay readable as a time series.
"""

from __future__ import annotations

import base64
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from dem.errors import DemError

if TYPE_CHECKING:
    from dem.simulation import Simulation

_VTK_TYPES = {np.dtype(np.float64): "Float64", np.dtype(np.float32): "Float32",
              np.dtype(np.int64): "Int64", np.dtype(np.int32): "Int32", np.dtype(np.uint8): "UInt8"}


def _data_array(parent: ET.Element, name: str | None, data: np.ndarray, binary: bool) -> ET.Element:
    arr = np.ascontiguousarray(data)
    if arr.dtype not in _VTK_TYPES:
        arr = arr.astype(np.float64 if arr.dtype.kind == "f" else np.int64)
    ncomp = 1 if arr.ndim == 1 else arr.shape[1]
    attrs = {"type": _VTK_TYPES[arr.dtype], "NumberOfComponents": str(ncomp)}
    if name is not None:
        attrs["Name"] = name
    el = ET.SubElement(parent, "DataArray", attrs)
    flat = arr.astype(arr.dtype.newbyteorder("<"), copy=False).ravel()
    if binary:
        el.set("format", "binary")
        raw = flat.tobytes()
        # Header and data in ONE base64 block, as vtkXMLWriter does for uncompressed data.
        el.text = base64.b64encode(np.uint64(len(raw)).tobytes() + raw).decode("ascii")
    else:
        el.set("format", "ascii")
        el.text = " ".join(repr(float(x)) if arr.dtype.kind == "f" else str(int(x)) for x in flat)
    return el


def _write_polydata(path: str | Path, points: np.ndarray, *, verts: bool, polys: np.ndarray | None,
                    point_data: Mapping[str, np.ndarray], cell_data: Mapping[str, np.ndarray],
                    binary: bool) -> Path:
    path = Path(path)
    n = len(points)
    n_polys = 0 if polys is None else len(polys)
    n_cells = n if verts else n_polys
    problems = [f"point_data['{k}'] has {len(v)} rows, expected {n}" for k, v in point_data.items()
                if len(v) != n]
    problems += [f"cell_data['{k}'] has {len(v)} rows, expected {n_cells}" for k, v in cell_data.items()
                 if len(v) != n_cells]
    if problems:
        raise DemError(f"{path}: " + "; ".join(problems))
    root = ET.Element("VTKFile", {"type": "PolyData", "version": "1.0", "byte_order": "LittleEndian",
                                  "header_type": "UInt64"})
    piece = ET.SubElement(ET.SubElement(root, "PolyData"), "Piece", {
        "NumberOfPoints": str(n), "NumberOfVerts": str(n if verts else 0), "NumberOfLines": "0",
        "NumberOfStrips": "0", "NumberOfPolys": str(n_polys)})
    pd = ET.SubElement(piece, "PointData")
    for k, v in point_data.items():
        _data_array(pd, k, np.asarray(v), binary)
    cd = ET.SubElement(piece, "CellData")
    for k, v in cell_data.items():
        _data_array(cd, k, np.asarray(v), binary)
    _data_array(ET.SubElement(piece, "Points"), "Points", np.asarray(points, dtype=np.float64).reshape(n, 3),
                binary)
    # only the cell sections in use (VTK's reader takes absent sections as empty)
    if verts:
        el = ET.SubElement(piece, "Verts")
        _data_array(el, "connectivity", np.arange(n, dtype=np.int64), binary)
        _data_array(el, "offsets", np.arange(1, n + 1, dtype=np.int64), binary)
    if polys is not None:
        el = ET.SubElement(piece, "Polys")
        _data_array(el, "connectivity", np.asarray(polys, dtype=np.int64).ravel(), binary)
        _data_array(el, "offsets", 3 * np.arange(1, n_polys + 1, dtype=np.int64), binary)
    path.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(root).write(path, encoding="utf-8", xml_declaration=True)
    return path


def write_particles(path: str | Path, x: np.ndarray, radius: np.ndarray, *, v: np.ndarray | None = None,
                    omega: np.ndarray | None = None, mtype: np.ndarray | None = None,
                    extra: Mapping[str, np.ndarray] | None = None, binary: bool = True) -> Path:
    """Write spheres as a .vtp point cloud: positions x (m), point data radius (m), velocity (m/s),
    angular_velocity (rad/s), type (material type) and any ``extra`` per-particle arrays."""
    x = np.asarray(x, dtype=np.float64).reshape(-1, 3)
    data: dict[str, np.ndarray] = {"radius": np.asarray(radius, dtype=np.float64)}
    if v is not None:
        data["velocity"] = np.asarray(v, dtype=np.float64)
    if omega is not None:
        data["angular_velocity"] = np.asarray(omega, dtype=np.float64)
    if mtype is not None:
        data["type"] = np.asarray(mtype, dtype=np.int32)
    data.update(extra or {})
    return _write_polydata(path, x, verts=True, polys=None, point_data=data, cell_data={}, binary=binary)


def write_mesh(path: str | Path, vertices: np.ndarray, faces: np.ndarray, *,
               point_data: Mapping[str, np.ndarray] | None = None,
               cell_data: Mapping[str, np.ndarray] | None = None, binary: bool = True) -> Path:
    """Write a triangle mesh as .vtp (or, if ``path`` ends in .stl, as binary STL, without data)."""
    path = Path(path)
    if path.suffix.lower() == ".stl":
        from dem.geometry.stl_shapes import write_stl

        return write_stl(path, vertices, faces)
    return _write_polydata(path, np.asarray(vertices, dtype=np.float64), verts=False,
                           polys=np.asarray(faces), point_data=point_data or {},
                           cell_data=cell_data or {}, binary=binary)


class PvdSeries:
    """A ParaView .pvd collection of frames; ``add`` records a file and rewrites the .pvd."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.entries: list[tuple[float, int, str]] = []

    def add(self, time_s: float, file: str | Path, part: int = 0) -> None:
        rel = Path(file).resolve().relative_to(self.path.parent.resolve()) if Path(file).is_absolute() \
            else Path(file)
        self.entries.append((float(time_s), int(part), rel.as_posix()))
        self.write()

    def write(self) -> Path:
        root = ET.Element("VTKFile", {"type": "Collection", "version": "0.1", "byte_order": "LittleEndian"})
        col = ET.SubElement(root, "Collection")
        for t, part, file in self.entries:
            ET.SubElement(col, "DataSet", {"timestep": repr(t), "group": "", "part": str(part), "file": file})
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".pvd.tmp")
        ET.ElementTree(root).write(tmp, encoding="utf-8", xml_declaration=True)
        tmp.replace(self.path)  # atomic: a reader never sees half a file
        return self.path


class VtkWriter:
    """Frames of a Simulation for ParaView: particles.pvd plus one .pvd per triangle mesh.

    Particle point data: radius (m), velocity (m/s), angular_velocity (rad/s), type, flags
    (1 frozen, 2 rigid-body member). Mesh cell data: the triangle normal.

    ``writer.write(sim)`` writes ``particles_000012.vtp`` and ``<mesh name>_000012.vtp`` into
    ``directory`` and appends them to the collections at the simulation's time.
    """

    def __init__(self, directory: str | Path, *, binary: bool = True):
        self.directory = Path(directory)
        self.binary = binary
        self.frame = 0
        self._series: dict[str, PvdSeries] = {}

    def _add(self, key: str, time_s: float, file: Path) -> None:
        if key not in self._series:
            self._series[key] = PvdSeries(self.directory / f"{key}.pvd")
        self._series[key].add(time_s, file.name)

    def write(self, sim: Simulation, meshes: Iterable | None = None) -> list[Path]:
        """Write one frame of ``sim`` (all its TriangleMesh geometries unless ``meshes`` is given)."""
        from dem.geometry.mesh import TriangleMesh

        st, t, k = sim.state, float(sim.time), self.frame
        out = [write_particles(self.directory / f"particles_{k:06d}.vtp", st.x, st.radius, v=st.v,
                               omega=st.omega, mtype=st.mtype, extra={"flags": st.flags.astype(np.int32)},
                               binary=self.binary)]
        self._add("particles", t, out[-1])
        if meshes is None:
            meshes = [g for g in getattr(sim, "geometries", []) if isinstance(g, TriangleMesh)]
        for m in meshes:
            out.append(m.write_vtk(self.directory / f"{m.name}_{k:06d}.vtp", binary=self.binary))
            self._add(m.name, t, out[-1])
        self.frame += 1
        return out


def read_vtp(path: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """Parse a .vtp written here back into arrays: {"points": .., "point_data": {..}, ...} (for tests)."""
    root = ET.parse(path).getroot()
    piece = root.find("PolyData/Piece")
    if piece is None:
        raise DemError(f"{path}: no PolyData/Piece element; not a .vtp PolyData file")
    inv = {v: k for k, v in _VTK_TYPES.items()}

    def parse(el: ET.Element) -> np.ndarray:
        dtype = inv[el.get("type", "")]
        ncomp = int(el.get("NumberOfComponents", "1"))
        text = (el.text or "").strip()
        if el.get("format") == "binary":
            raw = base64.b64decode(text)
            nbytes = int(np.frombuffer(raw[:8], dtype="<u8")[0])
            arr = np.frombuffer(raw[8:8 + nbytes], dtype=dtype.newbyteorder("<"))
        else:
            arr = np.array(text.split(), dtype=dtype) if text else np.zeros(0, dtype=dtype)
        return arr.reshape(-1, ncomp) if ncomp > 1 else arr

    out: dict[str, dict[str, np.ndarray]] = {"piece": {k: np.array(int(v)) for k, v in piece.attrib.items()}}
    for section in ("PointData", "CellData", "Points", "Verts", "Polys"):
        el = piece.find(section)
        out[section] = {} if el is None else {d.get("Name", ""): parse(d) for d in el.findall("DataArray")}
    return out
