"""LAMMPS dumps and VTK files: what OVITO and ParaView read, and exact round trips."""

import dataclasses
import io
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import granular as gr
from granular import export


@pytest.fixture(params=["gas", "layer"])
def frames(request, gas_scene, layer_scene):
    """Two snapshots of a short run: a smooth periodic gas or a rough layer on a plate."""
    scene = gas_scene if request.param == "gas" else layer_scene
    sim = gr.Simulation(scene)
    sim.run(time=0.75)
    first = sim.snapshot()
    sim.run(time=0.5)
    return [first, sim.snapshot()]


def frame_lines(path, item):
    """The line after each 'ITEM: <item>' line of a dump."""
    lines = path.read_text().splitlines()
    head = f"ITEM: {item}"
    return [lines[k + 1] for k, line in enumerate(lines) if line == head or line.startswith(head + " ")]


# ------------------------------------------------------------------------------ LAMMPS


def test_lammps_round_trip_is_exact(frames, tmp_path):
    path = tmp_path / "grains.dump"
    export.write_lammps_dump(path, frames)
    back = export.read_lammps_dump(path)
    assert len(back) == 2
    for snap, read in zip(frames, back):
        assert read == snap
        assert read.positions.tobytes() == snap.positions.tobytes()
        assert read.scene_json == snap.scene_json
        assert (read.angular_velocities is None) == (snap.angular_velocities is None)


def test_lammps_header_follows_the_container(frames, tmp_path):
    path = tmp_path / "grains.dump"
    export.write_lammps_dump(path, frames)
    text = path.read_text()
    rough = frames[0].is_rough
    assert text.startswith("ITEM: TIMESTEP\n0\nITEM: TIME\n")
    assert frame_lines(path, "TIMESTEP") == ["0", "1"]
    assert frame_lines(path, "NUMBER OF ATOMS") == [str(frames[0].n)] * 2
    assert [float(t) for t in frame_lines(path, "TIME")] == [s.time for s in frames]
    assert ("ITEM: BOX BOUNDS pp pp ff" if rough else "ITEM: BOX BOUNDS pp pp pp") in text
    columns = "id type radius mass x y z vx vy vz" + (" omegax omegay omegaz" if rough else "")
    assert f"ITEM: ATOMS {columns}\n" in text
    first_atom = frame_lines(path, "ATOMS")[0].split()
    assert first_atom[:2] == [str(frames[0].ids[0] + 1), str(frames[0].species[0] + 1)]
    assert float(first_atom[2]) == frames[0].diameters[0] / 2


def test_lammps_writes_the_scene_once_per_file(layer_scene, tmp_path):
    sim = gr.Simulation(layer_scene)
    snaps = []
    for _ in range(3):
        sim.run(time=0.2)
        snaps.append(sim.snapshot())
    path = tmp_path / "grains.dump"
    export.write_lammps_dump(path, snaps)
    assert path.read_text().count('"scene"') == 1
    assert all(s.scene_json == snaps[0].scene_json for s in export.read_lammps_dump(path))


def test_lammps_append_numbers_on(frames, tmp_path):
    path = tmp_path / "grains.dump"
    export.write_lammps_dump(path, frames[0])
    export.write_lammps_dump(path, frames[1], append=True)
    assert export.read_lammps_dump(path) == frames
    assert frame_lines(path, "TIMESTEP") == ["0", "1"]
    assert path.read_text().count('"scene"') == 1


def test_lammps_to_an_open_file_matches_the_path(frames, tmp_path):
    path = tmp_path / "grains.dump"
    export.write_lammps_dump(path, frames)
    buffer = io.StringIO()
    export.write_lammps_dump(buffer, iter(frames))
    assert buffer.getvalue() == path.read_text()
    with pytest.raises(ValueError, match="append"):
        export.write_lammps_dump(io.StringIO(), frames, append=True)


def test_lammps_without_a_scene_has_no_boundary_flags(frames, tmp_path):
    snap = dataclasses.replace(frames[0], scene_json=None)
    path = tmp_path / "grains.dump"
    export.write_lammps_dump(path, snap)
    assert "ITEM: BOX BOUNDS\n0.0 " in path.read_text()
    assert export.read_lammps_dump(path) == [snap]


def test_lammps_reads_dumps_of_other_writers(tmp_path):
    path = tmp_path / "other.dump"
    path.write_text(
        "ITEM: UNITS\nlj\n"
        "ITEM: TIMESTEP\n100\n"
        "ITEM: NUMBER OF ATOMS\n2\n"
        "ITEM: BOX BOUNDS pp pp ff\n-1.0 9.0\n0.0 5.0\n0.0 20.0\n"
        "ITEM: ATOMS id type diameter mass x y z vx vy vz\n"
        "1 1 1.0 1.0 0.5 1.5 2.5 0.1 0.2 0.3\n"
        "2 2 2.0 8.0 4.0 1.0 1.0 -0.1 0.0 0.0\n"
    )
    snap, = export.read_lammps_dump(path)
    assert np.isnan(snap.time) and snap.scene_json is None and snap.angular_velocities is None
    assert snap.box_size == (10.0, 5.0, 20.0)
    assert snap.ids.tolist() == [0, 1] and snap.species.tolist() == [0, 1]
    assert snap.diameters.tolist() == [1.0, 2.0] and snap.masses.tolist() == [1.0, 8.0]
    assert snap.positions[:, 0].tolist() == [1.5, 5.0]  # relative to the box's low corner
    assert snap.velocities[0].tolist() == [0.1, 0.2, 0.3]


def test_lammps_bad_files_name_path_and_line(frames, tmp_path):
    path = tmp_path / "cut.dump"
    export.write_lammps_dump(path, frames[0])
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:-3]) + "\n")
    with pytest.raises(export.FormatError, match=r"cut\.dump, line \d+: file ends inside"):
        export.read_lammps_dump(path)
    path.write_text("hello\n")
    with pytest.raises(ValueError, match=r"cut\.dump, line 1: expected an ITEM line"):
        export.read_lammps_dump(path)
    path.write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(export.FormatError, match=r"cut\.dump: not a text file"):
        export.read_lammps_dump(path)
    # metadata that is JSON but not an object, read or appended to
    path.write_text("\n".join(line if not line.startswith("{") else "[1, 2]" for line in lines) + "\n")
    with pytest.raises(export.FormatError, match="granular metadata is list"):
        export.read_lammps_dump(path)
    with pytest.raises(export.FormatError, match="cannot append to .*granular metadata is list"):
        export.write_lammps_dump(path, frames[0], append=True)


# ------------------------------------------------------------------------------ atomic writes


def test_unwritable_paths_raise_write_error(frames, tmp_path):
    missing = tmp_path / "no" / "such" / "grains.dump"
    with pytest.raises(gr.WriteError, match="no/such/grains.dump") as error:
        export.write_lammps_dump(missing, frames)
    assert isinstance(error.value, OSError)
    (tmp_path / "folder").mkdir()
    with pytest.raises(gr.WriteError, match="folder"):
        export.write_lammps_dump(tmp_path / "folder", frames)
    (tmp_path / "file").write_text("x")
    with pytest.raises(gr.WriteError, match="file"):
        export.write_vtk(tmp_path / "file", frames)
    assert list(tmp_path.rglob("*.tmp")) == []


def test_a_failed_write_leaves_the_old_file(frames, tmp_path):
    path = tmp_path / "grains.dump"
    export.write_lammps_dump(path, frames)
    before = path.read_bytes()
    with pytest.raises(TypeError, match=r"snapshots\[1\]"):
        export.write_lammps_dump(path, [frames[0], "not a snapshot"])
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["grains.dump"]


# ------------------------------------------------------------------------------ VTK


def test_vtk_round_trip_is_exact(frames, tmp_path):
    pvd = export.write_vtk(tmp_path / "vtk", frames)
    assert pvd == tmp_path / "vtk" / "grains.pvd"
    listed = export.read_pvd(pvd)
    assert [t for t, _ in listed] == [s.time for s in frames]
    assert [p.name for _, p in listed] == ["grains_00000.vtp", "grains_00001.vtp"]
    for snap, (_, path) in zip(frames, listed):
        read = export.read_vtp(path)
        assert read == dataclasses.replace(snap, scene_json=None)
        assert read.velocities.tobytes() == snap.velocities.tobytes()


def test_vtp_is_polydata_with_one_vertex_per_grain(frames, tmp_path):
    export.write_vtk(tmp_path, frames[0], name="layer")
    root = ET.parse(tmp_path / "layer_00000.vtp").getroot()
    assert root.get("type") == "PolyData"
    piece = root.find("PolyData/Piece")
    n = frames[0].n
    assert piece.get("NumberOfPoints") == piece.get("NumberOfVerts") == str(n)
    names = [a.get("Name") for a in piece.find("PointData")]
    rough = frames[0].is_rough
    spin = ["angular_velocity"] if rough else []
    assert names == ["id", "species", "diameter", "radius", "mass", "velocity"] + spin
    offsets = piece.find("Verts/DataArray[@Name='offsets']").text.split()
    assert offsets[0] == "1" and offsets[-1] == str(n) and len(offsets) == n
    field = [a.get("Name") for a in root.find("PolyData/FieldData")]
    assert field[0] == "TimeValue" and ("cycles" in field) == rough


def test_vtk_refuses_names_with_folders(frames, tmp_path):
    with pytest.raises(ValueError, match="name"):
        export.write_vtk(tmp_path, frames, name="a/b")


def test_read_vtp_refuses_other_files(tmp_path):
    path = tmp_path / "other.vtp"
    path.write_text('<VTKFile type="UnstructuredGrid"/>')
    with pytest.raises(export.FormatError, match="other.vtp"):
        export.read_vtp(path)
    path.write_text("not xml <")
    with pytest.raises(ValueError, match="not an XML file"):
        export.read_vtp(path)
