"""VTK output: particles and meshes as XML PolyData, time series as .pvd, parsed back and checked
against the arrays written (the format ParaView reads: VTK XML, inline base64 with a UInt64
byte-count header, or ascii)."""

from __future__ import annotations

import base64
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from dem import materials
from dem.errors import DemError
from dem.geometry import stl_shapes
from dem.geometry.mesh import TriangleMesh
from dem.simulation import Simulation
from dem.vtk import PvdSeries, VtkWriter, read_vtp, write_mesh, write_particles


def _particles(n=57, seed=2):
    rng = np.random.default_rng(seed)
    return (rng.normal(size=(n, 3)), rng.uniform(1e-3, 2e-3, n), rng.normal(size=(n, 3)),
            rng.normal(size=(n, 3)), rng.integers(0, 3, n).astype(np.int32))


@pytest.mark.parametrize("binary", [True, False])
def test_particles_round_trip(tmp_path, binary):
    x, r, v, w, t = _particles()
    path = write_particles(tmp_path / "p.vtp", x, r, v=v, omega=w, mtype=t, binary=binary)
    back = read_vtp(path)
    piece = back["piece"]
    assert int(piece["NumberOfPoints"]) == 57 and int(piece["NumberOfVerts"]) == 57
    assert int(piece["NumberOfPolys"]) == 0
    assert np.array_equal(back["Points"]["Points"], x)  # repr() keeps every bit in ascii too
    assert np.array_equal(back["PointData"]["radius"], r)
    assert np.array_equal(back["PointData"]["velocity"], v)
    assert np.array_equal(back["PointData"]["angular_velocity"], w)
    assert np.array_equal(back["PointData"]["type"], t)
    assert np.array_equal(back["Verts"]["connectivity"], np.arange(57))
    assert np.array_equal(back["Verts"]["offsets"], np.arange(1, 58))


def test_binary_layout_is_vtks_header_plus_data_in_one_base64_block(tmp_path):
    x, r, *_ = _particles(n=5)
    path = write_particles(tmp_path / "p.vtp", x, r)
    root = ET.parse(path).getroot()
    assert root.get("type") == "PolyData" and root.get("header_type") == "UInt64"
    assert root.get("byte_order") == "LittleEndian"
    arr = root.find("PolyData/Piece/Points/DataArray")
    assert arr.get("type") == "Float64" and arr.get("NumberOfComponents") == "3"
    raw = base64.b64decode(arr.text)
    assert int.from_bytes(raw[:8], "little") == 5 * 3 * 8 == len(raw) - 8
    assert np.array_equal(np.frombuffer(raw[8:], "<f8").reshape(5, 3), x)


def test_mesh_round_trip_with_cell_data(tmp_path):
    v, f = stl_shapes.box((0, 0, 0), (1, 2, 3), divisions=2)
    normals = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    path = write_mesh(tmp_path / "m.vtp", v, f, cell_data={"normal": normals})
    back = read_vtp(path)
    assert int(back["piece"]["NumberOfPolys"]) == len(f) == 48
    assert int(back["piece"]["NumberOfVerts"]) == 0
    assert np.array_equal(back["Polys"]["connectivity"].reshape(-1, 3), f)
    assert np.array_equal(back["Polys"]["offsets"], 3 * np.arange(1, 49))
    assert np.array_equal(back["Points"]["Points"], v)
    assert np.array_equal(back["CellData"]["normal"], normals)
    stl = write_mesh(tmp_path / "m.stl", v, f)
    v2, f2 = stl_shapes.read_stl(stl)
    assert f2.shape == f.shape


def test_wrong_lengths_name_the_file_and_the_array(tmp_path):
    x, r, *_ = _particles(n=4)
    with pytest.raises(DemError, match=r"bad.vtp: point_data\['heat'\] has 3 rows, expected 4"):
        write_particles(tmp_path / "bad.vtp", x, r, extra={"heat": np.zeros(3)})


def test_pvd_series_lists_frames_and_survives_each_write(tmp_path):
    pvd = PvdSeries(tmp_path / "out" / "particles.pvd")
    for k, t in enumerate([0.0, 0.5, 1.25]):
        f = write_particles(tmp_path / "out" / f"p_{k}.vtp", np.zeros((1, 3)), [1.0])
        pvd.add(t, f)
        sets = ET.parse(pvd.path).getroot().findall("Collection/DataSet")  # valid after every frame
        assert len(sets) == k + 1
    assert [float(s.get("timestep")) for s in sets] == [0.0, 0.5, 1.25]
    assert [s.get("file") for s in sets] == ["p_0.vtp", "p_1.vtp", "p_2.vtp"]
    assert all((pvd.path.parent / s.get("file")).is_file() for s in sets)


def test_writer_frames_of_a_simulation_with_a_moving_mesh(tmp_path):
    sim = Simulation(dt=1e-5, materials=materials.single(youngs_modulus_pa=5e7), gravity=(0, 0, -9.81))
    sim.add_particles([[0.0, 0.0, 0.02], [0.01, 0.0, 0.03]], 0.004)
    sim.freeze([0])
    plate = TriangleMesh(*stl_shapes.rectangle((0, 0, 0), (0.1, 0.1), nx=2, ny=2), material_type=1,
                         name="plate")
    plate.set_motion(velocity=(0.0, 0.0, 0.5))
    sim.add_geometry(plate)
    writer = VtkWriter(tmp_path / "vtk")
    for _ in range(3):
        sim.step(100)
        writer.write(sim)
    names = sorted(p.name for p in (tmp_path / "vtk").iterdir())
    assert names == ["particles.pvd", "particles_000000.vtp", "particles_000001.vtp", "particles_000002.vtp",
                     "plate.pvd", "plate_000000.vtp", "plate_000001.vtp", "plate_000002.vtp"]
    last = read_vtp(tmp_path / "vtk" / "plate_000002.vtp")
    assert np.allclose(last["Points"]["Points"][:, 2], 0.5 * sim.time, rtol=1e-12)
    frame = read_vtp(tmp_path / "vtk" / "particles_000002.vtp")
    assert np.array_equal(frame["Points"]["Points"], sim.state.x)
    assert np.array_equal(frame["PointData"]["flags"], [1, 0])  # the frozen one is marked
    sets = ET.parse(tmp_path / "vtk" / "plate.pvd").getroot().iter("DataSet")
    times = [float(s.get("timestep")) for s in sets]
    assert times == pytest.approx([1e-3, 2e-3, 3e-3], rel=1e-12)
