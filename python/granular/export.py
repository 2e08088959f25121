"""Exports of snapshots that OVITO and ParaView open, and readers that parse them back exactly.

- :func:`write_lammps_dump` / :func:`read_lammps_dump`: a LAMMPS text dump, one frame per
  snapshot (OVITO: File → Load File; it also reads the time and the periodic axes).
- :func:`write_vtk` / :func:`read_vtp`: one VTK XML PolyData file (``.vtp``, ASCII) per
  snapshot and a ParaView collection (``.pvd``) holding their times (ParaView: open the
  ``.pvd``, then a Glyph filter, sphere, scaled by ``diameter``; or Point Gaussian by ``radius``).

Every float is written as its ``repr``, which reads back to the same float, so a snapshot
written and read back has the same numbers bit for bit. Files are written whole or not at
all (a temporary file renamed into place); a path that cannot be written raises
:class:`granular.WriteError` (an ``OSError``) naming it.

Units: σ = 1, m = 1, g = 1 (lengths in σ, velocities in √(gσ), angular velocities in
√(g/σ), times in √(σ/g)).
"""

from __future__ import annotations

import functools
import json
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Iterator
from os import PathLike
from pathlib import Path
from typing import IO

import numpy as np

from ._files import WriteError, atomic_file, make_directory
from .snapshot import Snapshot

__all__ = ["write_lammps_dump", "read_lammps_dump", "write_vtk", "read_vtp", "read_pvd", "FormatError", "WriteError"]

_LAMMPS_FORMAT = "granular.lammps/1"
_BASE_COLUMNS = ("id", "type", "radius", "mass", "x", "y", "z", "vx", "vy", "vz")
_SPIN_COLUMNS = ("omegax", "omegay", "omegaz")


class FormatError(ValueError):
    """A file that is not in the format its reader expects; the message names the path
    and, for text dumps, the line."""


def _snapshots(snapshots: Snapshot | Iterable[Snapshot]) -> Iterator[Snapshot]:
    """One snapshot or an iterable of them, checked one by one."""
    if isinstance(snapshots, Snapshot):
        yield snapshots
        return
    for k, snap in enumerate(snapshots):
        if not isinstance(snap, Snapshot):
            raise TypeError(f"invalid snapshots[{k}]: a {type(snap).__name__}, not a granular.Snapshot")
        yield snap


def _text(values: np.ndarray) -> str:
    """Rows of ``values`` as lines of space-separated exact numbers (repr of each float)."""
    return "\n".join(" ".join(map(repr, row)) for row in values.tolist())


# --------------------------------------------------------------------------------- LAMMPS


@functools.lru_cache(maxsize=8)
def _boundary_flags(scene_json: str | None) -> str:
    """' pp pp ff'-style flags of the scene's container (periodic: pp, walls or plate: ff),
    or '' when the scene is unknown."""
    if scene_json is None:
        return ""
    container = json.loads(scene_json)["container"]
    sides = [container["x"] == "periodic", container["y"] == "periodic", container["z"]["kind"] == "periodic"]
    return "".join(" pp" if periodic else " ff" for periodic in sides)


def _lammps_frame(snap: Snapshot, timestep: int, scene_changed: bool) -> str:
    """One dump frame of ``snap``: ids and types counted from 1, as LAMMPS does."""
    meta = {"format": _LAMMPS_FORMAT, "cycles": snap.cycles, "phase": snap.phase,
            "plate_height": snap.plate_height, "plate_velocity": snap.plate_velocity}
    if scene_changed:
        meta["scene"] = snap.scene_json
    header = [
        "ITEM: TIMESTEP", str(timestep),
        "ITEM: TIME", repr(snap.time),
        "ITEM: NUMBER OF ATOMS", str(snap.n),
        "ITEM: BOX BOUNDS" + _boundary_flags(snap.scene_json),
        *(f"0.0 {length!r}" for length in snap.box_size),
        "ITEM: GRANULAR", json.dumps(meta),
        "ITEM: ATOMS " + " ".join(_BASE_COLUMNS + (_SPIN_COLUMNS if snap.is_rough else ())),
    ]
    columns = [snap.ids.astype(np.int64) + 1, snap.species.astype(np.int64) + 1]
    ints = np.column_stack(columns).tolist()
    floats = [snap.radii[:, None], snap.masses[:, None], snap.positions, snap.velocities]
    if snap.is_rough:
        floats.append(snap.angular_velocities)
    reals = np.hstack(floats).tolist()
    rows = (f"{i} {t} " + " ".join(map(repr, row)) for (i, t), row in zip(ints, reals))
    return "\n".join(header) + "\n" + "\n".join(rows) + "\n"


def _copy_dump(source: Path, target: IO[str]) -> tuple[int, str | None, bool]:
    """Copies an existing dump into ``target``; returns its next timestep, its last frame's
    scene and whether it has any frame."""
    next_timestep, scene, frames = 0, None, False
    with open(source, encoding="utf-8") as old:
        lines = iter(old)
        for line in lines:
            target.write(line)
            if line.startswith("ITEM: TIMESTEP"):
                value = next(lines, "")
                target.write(value)
                next_timestep, frames = int(value) + 1, True
            elif line.startswith("ITEM: GRANULAR"):
                value = next(lines, "")
                target.write(value)
                scene = _metadata(value).get("scene", scene)
    return next_timestep, scene, frames


def _metadata(line: str) -> dict:
    """The JSON object of an ``ITEM: GRANULAR`` line (a ValueError if it is not one)."""
    meta = json.loads(line)
    if not isinstance(meta, dict):
        raise ValueError(f"the granular metadata is {type(meta).__name__}, not a JSON object")
    return meta


def write_lammps_dump(path_or_file: str | PathLike | IO[str], snapshots: Snapshot | Iterable[Snapshot], *,
                      append: bool = False) -> None:
    """Writes ``snapshots`` (one or an iterable) as a LAMMPS text dump, one frame each.

    Each frame holds ``ITEM: TIMESTEP`` (the frame's number in the file), ``ITEM: TIME`` (the
    snapshot time in √(σ/g)), ``ITEM: NUMBER OF ATOMS``, ``ITEM: BOX BOUNDS`` (0 to L along
    each axis in σ, flagged ``pp`` where the scene's axis is periodic and ``ff`` where it has
    walls or the plate; no flags when the scene is unknown), ``ITEM: GRANULAR`` (one JSON
    line: cycles, phase, plate height in σ and velocity in √(gσ), and the scene where it
    changes from the previous frame; other readers skip it) and
    ``ITEM: ATOMS id type radius mass x y z vx vy vz [omegax omegay omegaz]``.
    ``id`` and ``type`` are the snapshot's ids and species plus 1 (LAMMPS counts from 1).

    ``path_or_file`` is a path, written whole or not at all, or an open text file, written
    from its current position. ``append=True`` adds the frames after those already in the
    file at the path (numbering on), still replacing it whole: it copies the file, so pass
    many frames in one call rather than one call each. Raises WriteError naming the path
    when it cannot be written.
    """
    if not isinstance(path_or_file, (str, PathLike)):
        if append:
            raise ValueError("append=True needs a path; an open file is written from its current position")
        _write_frames(path_or_file, snapshots, 0, None, False)
        return
    path = Path(path_or_file)
    with atomic_file(path) as target:
        timestep, scene, frames = 0, None, False
        if append and path.is_file():
            try:
                timestep, scene, frames = _copy_dump(path, target)
            except ValueError as error:
                raise FormatError(f"cannot append to {path}: not a dump written by granular ({error})") from None
        _write_frames(target, snapshots, timestep, scene, frames)


def _write_frames(target: IO[str], snapshots, timestep: int, scene: str | None, frames: bool) -> None:
    for snap in _snapshots(snapshots):
        changed = not frames or snap.scene_json != scene
        target.write(_lammps_frame(snap, timestep, changed))
        timestep, scene, frames = timestep + 1, snap.scene_json, True


class _Lines:
    """The lines of a text file, with the path and line number for error messages."""

    def __init__(self, path: Path):
        self.path = path
        try:
            with open(path, encoding="utf-8") as handle:
                self.lines = handle.read().splitlines()
        except UnicodeDecodeError as error:
            raise FormatError(f"{path}: not a text file ({error})") from None
        self.at = 0

    def more(self) -> bool:
        return self.at < len(self.lines)

    def next(self, what: str) -> str:
        if self.at >= len(self.lines):
            raise self.error(f"file ends where {what} should be")
        self.at += 1
        return self.lines[self.at - 1]

    def take(self, count: int, what: str) -> list[str]:
        if self.at + count > len(self.lines):
            raise self.error(f"file ends inside {what}")
        self.at += count
        return self.lines[self.at - count:self.at]

    def error(self, message: str) -> FormatError:
        return FormatError(f"{self.path}, line {self.at}: {message}")


def read_lammps_dump(path: str | PathLike) -> list[Snapshot]:
    """Reads every frame of a LAMMPS text dump into a list of snapshots.

    Reads back exactly what :func:`write_lammps_dump` writes, scene included. From other
    dumps it needs the columns id, type, x, y, z, vx, vy, vz, mass and radius or diameter
    (ids and types become ids − 1 and types − 1; positions are taken relative to the box's
    low corner); frames without ``ITEM: TIME`` get time NaN, and the plate fields 0.
    Raises FormatError (a ValueError) naming the path and line of anything it cannot read.
    """
    lines = _Lines(Path(path))
    snapshots: list[Snapshot] = []
    frame: dict = {}
    scene = None
    while lines.more():
        item = lines.next("an ITEM line").strip()
        if not item:
            continue
        if not item.startswith("ITEM:"):
            raise lines.error(f"expected an ITEM line, found {item[:60]!r}")
        key = item[len("ITEM:"):].strip()
        try:
            if key == "TIMESTEP":
                frame = {"timestep": int(lines.next("the timestep"))}
            elif key == "TIME":
                frame["time"] = float(lines.next("the time"))
            elif key == "NUMBER OF ATOMS":
                frame["n"] = int(lines.next("the number of atoms"))
            elif key.startswith("BOX BOUNDS"):
                if any(word in key.split() for word in ("xy", "xz", "yz", "abc")):
                    raise lines.error("triclinic boxes are not supported")
                frame["bounds"] = np.array([row.split()[:2] for row in lines.take(3, "the box bounds")],
                                           dtype=np.float64)
            elif key == "GRANULAR":
                meta = _metadata(lines.next("the granular metadata"))
                scene = meta.get("scene", scene)
                frame["meta"] = meta
            elif key.startswith("ATOMS"):
                snapshots.append(_lammps_snapshot(lines, frame, key.split()[1:], scene))
                frame = {}
            else:
                while lines.more() and not lines.lines[lines.at].startswith("ITEM:"):
                    lines.at += 1
        except FormatError:
            raise
        except ValueError as error:
            raise lines.error(str(error)) from None
    return snapshots


def _lammps_snapshot(lines: _Lines, frame: dict, columns: list[str], scene: str | None) -> Snapshot:
    for needed, what in (("n", "ITEM: NUMBER OF ATOMS"), ("bounds", "ITEM: BOX BOUNDS")):
        if needed not in frame:
            raise lines.error(f"ITEM: ATOMS comes before {what}")
    n = frame["n"]
    size_name = "radius" if "radius" in columns else "diameter"
    missing = [c for c in ("id", "type", size_name, "mass", "x", "y", "z", "vx", "vy", "vz") if c not in columns]
    if missing:
        raise lines.error(f"ITEM: ATOMS lacks the columns {missing}")
    rows = lines.take(n, f"the {n} atom rows")
    tokens = " ".join(rows).split()
    if len(tokens) != n * len(columns):
        raise lines.error(f"the {n} atom rows above hold {len(tokens)} values, not {n} × {len(columns)}")
    table = np.array(tokens).reshape(n, len(columns))

    def column(name: str, dtype) -> np.ndarray:
        return table[:, columns.index(name)].astype(dtype)

    def vectors(names: tuple[str, str, str]) -> np.ndarray:
        return np.column_stack([column(c, np.float64) for c in names])

    size = column(size_name, np.float64)
    diameters = 2.0 * size if size_name == "radius" else size
    lo, hi = frame["bounds"][:, 0], frame["bounds"][:, 1]
    positions = vectors(("x", "y", "z"))
    if np.any(lo != 0.0):
        positions -= lo
    spin = None
    if all(c in columns for c in _SPIN_COLUMNS):
        spin = vectors(_SPIN_COLUMNS)
    meta = frame.get("meta", {})
    return Snapshot(
        time=frame.get("time", math.nan),
        cycles=meta.get("cycles"),
        phase=meta.get("phase", 0.0),
        plate_height=meta.get("plate_height", 0.0),
        plate_velocity=meta.get("plate_velocity", 0.0),
        box_size=tuple((hi - lo).tolist()),
        ids=column("id", np.int64) - 1,
        species=column("type", np.int64) - 1,
        diameters=diameters,
        masses=column("mass", np.float64),
        positions=positions,
        velocities=vectors(("vx", "vy", "vz")),
        angular_velocities=spin,
        scene_json=scene if meta else None,
    )


# --------------------------------------------------------------------------------- VTK


def _data_array(parent: ET.Element, name: str | None, vtk_type: str, values: np.ndarray) -> None:
    attributes = {"type": vtk_type}
    if name is not None:
        attributes["Name"] = name
    values = np.asarray(values)
    if values.ndim == 2:
        attributes["NumberOfComponents"] = str(values.shape[1])
    else:
        values = values[:, None]
    if parent.tag == "FieldData":
        attributes["NumberOfTuples"] = str(len(values))
    attributes["format"] = "ascii"
    ET.SubElement(parent, "DataArray", attributes).text = "\n" + _text(values) + "\n"


def _vtp(snap: Snapshot) -> ET.ElementTree:
    """The snapshot as a VTK XML PolyData tree: one point (and one vertex cell) per grain."""
    root = ET.Element("VTKFile", type="PolyData", version="1.0", byte_order="LittleEndian",
                      header_type="UInt64")
    poly = ET.SubElement(root, "PolyData")
    field = ET.SubElement(poly, "FieldData")
    _data_array(field, "TimeValue", "Float64", np.array([snap.time]))
    if snap.cycles is not None:
        _data_array(field, "cycles", "Float64", np.array([snap.cycles]))
    for name in ("phase", "plate_height", "plate_velocity"):
        _data_array(field, name, "Float64", np.array([getattr(snap, name)]))
    _data_array(field, "box_size", "Float64", np.array([snap.box_size]))
    n = str(snap.n)
    piece = ET.SubElement(poly, "Piece", NumberOfPoints=n, NumberOfVerts=n, NumberOfLines="0",
                          NumberOfStrips="0", NumberOfPolys="0")
    point_data = ET.SubElement(piece, "PointData", Scalars="diameter", Vectors="velocity")
    _data_array(point_data, "id", "UInt32", snap.ids)
    _data_array(point_data, "species", "UInt32", snap.species)
    _data_array(point_data, "diameter", "Float64", snap.diameters)
    _data_array(point_data, "radius", "Float64", snap.radii)
    _data_array(point_data, "mass", "Float64", snap.masses)
    _data_array(point_data, "velocity", "Float64", snap.velocities)
    if snap.is_rough:
        _data_array(point_data, "angular_velocity", "Float64", snap.angular_velocities)
    _data_array(ET.SubElement(piece, "Points"), "position", "Float64", snap.positions)
    verts = ET.SubElement(piece, "Verts")
    _data_array(verts, "connectivity", "Int64", np.arange(snap.n))
    _data_array(verts, "offsets", "Int64", np.arange(1, snap.n + 1))
    return ET.ElementTree(root)


def _write_xml(path: Path, tree: ET.ElementTree) -> None:
    ET.indent(tree, space=" ")
    with atomic_file(path) as handle:
        tree.write(handle, encoding="unicode", xml_declaration=True)
        handle.write("\n")


def write_vtk(directory: str | PathLike, snapshots: Snapshot | Iterable[Snapshot], *,
              name: str = "grains") -> Path:
    """Writes ``snapshots`` (one or an iterable) for ParaView: ``directory/NAME_00000.vtp``,
    ``NAME_00001.vtp``, ... (VTK XML PolyData, ASCII) and the collection
    ``directory/NAME.pvd`` listing them with their times; returns the ``.pvd`` path.

    Each ``.vtp`` holds the grain positions (σ) as points, each with a vertex cell, and as
    point data ``id``, ``species``, ``diameter`` and ``radius`` (σ), ``mass`` (m),
    ``velocity`` (√(gσ)) and, for rough grains, ``angular_velocity`` (√(g/σ)); as field
    data ``TimeValue`` (√(σ/g)), ``cycles`` (with a plate), ``phase``, ``plate_height`` (σ),
    ``plate_velocity`` (√(gσ)) and ``box_size`` (σ). The collection is written last, so it
    never lists a file that is not there. Raises WriteError naming a path that cannot be
    written.
    """
    if not name or os.sep in name or (os.altsep and os.altsep in name) or name.startswith("."):
        raise ValueError(f"invalid name = {name!r}: must be a plain file name without folders")
    directory = make_directory(directory)
    collection = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    datasets = ET.SubElement(collection, "Collection")
    for index, snap in enumerate(_snapshots(snapshots)):
        file_name = f"{name}_{index:05d}.vtp"
        _write_xml(directory / file_name, _vtp(snap))
        ET.SubElement(datasets, "DataSet", timestep=repr(snap.time), group="", part="0", file=file_name)
    pvd = directory / f"{name}.pvd"
    _write_xml(pvd, ET.ElementTree(collection))
    return pvd


def _read_array(element: ET.Element, path: Path) -> np.ndarray:
    if element.get("format", "ascii") != "ascii":
        raise FormatError(f"{path}: DataArray {element.get('Name')!r} is not ASCII")
    dtype = np.float64 if element.get("type", "").startswith("Float") else np.int64
    values = np.array((element.text or "").split()).astype(dtype)
    components = int(element.get("NumberOfComponents", "1"))
    return values.reshape(-1, components) if components > 1 else values


def read_vtp(path: str | PathLike) -> Snapshot:
    """Reads a ``.vtp`` file written by :func:`write_vtk` back into a snapshot, with the same
    numbers (its ``scene_json`` is None: the scene is not part of the file). Raises
    FormatError (a ValueError) naming the path when it is not such a file."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as error:
        raise FormatError(f"{path}: not an XML file ({error})") from None
    if root.tag != "VTKFile" or root.get("type") != "PolyData":
        raise FormatError(f"{path}: not a VTK PolyData file")

    def arrays(section: str) -> dict[str, np.ndarray]:
        found = root.find(f"PolyData/{section}") if section == "FieldData" else root.find(f"PolyData/Piece/{section}")
        if found is None:
            return {}
        return {a.get("Name"): _read_array(a, path) for a in found.findall("DataArray")}

    field, point, points = arrays("FieldData"), arrays("PointData"), root.find("PolyData/Piece/Points/DataArray")
    missing = [k for k in ("TimeValue", "phase", "plate_height", "plate_velocity", "box_size") if k not in field]
    missing += [k for k in ("id", "species", "diameter", "mass", "velocity") if k not in point]
    if points is None:
        missing.append("Points")
    if missing:
        raise FormatError(f"{path}: not written by granular.export.write_vtk (lacks {missing})")
    cycles = field.get("cycles")
    return Snapshot(
        time=field["TimeValue"][0],
        cycles=None if cycles is None else cycles[0],
        phase=field["phase"][0],
        plate_height=field["plate_height"][0],
        plate_velocity=field["plate_velocity"][0],
        box_size=tuple(field["box_size"].ravel().tolist()),
        ids=point["id"],
        species=point["species"],
        diameters=point["diameter"],
        masses=point["mass"],
        positions=_read_array(points, path).reshape(-1, 3),
        velocities=point["velocity"].reshape(-1, 3),
        angular_velocities=None if "angular_velocity" not in point else point["angular_velocity"].reshape(-1, 3),
    )


def read_pvd(path: str | PathLike) -> list[tuple[float, Path]]:
    """The (time in √(σ/g), ``.vtp`` path) pairs a ``.pvd`` collection lists, in its order."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as error:
        raise FormatError(f"{path}: not an XML file ({error})") from None
    if root.tag != "VTKFile" or root.get("type") != "Collection":
        raise FormatError(f"{path}: not a VTK collection (.pvd) file")
    return [(float(d.get("timestep")), path.parent / d.get("file")) for d in root.iter("DataSet")]
