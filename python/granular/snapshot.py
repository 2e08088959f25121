"""Snapshots: self-contained numpy copies of a simulation's state at one time.

A snapshot is a table — id, species, diameter, mass, x, y, z, vx, vy, vz and, for rough
grains, wx, wy, wz — with the time, drive phase, plate height and velocity, and the scene (as
JSON) as metadata. It converts to a ``pyarrow.Table`` and to Parquet and back without loss.

Units: σ = 1, m = 1, g = 1 (lengths in σ, velocities in √(gσ), angular velocities in
√(g/σ), times in √(σ/g)).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields
from os import PathLike
from typing import Any

import numpy as np

from ._files import atomic_file

__all__ = ["Snapshot"]

_FORMAT = "granular.snapshot/1"


def _num(x: float | None) -> bytes:
    """Exact text of a float (repr round-trips), or 'null'."""
    return b"null" if x is None else repr(float(x)).encode()


def _unnum(b: bytes | None) -> float | None:
    if b is None or b == b"null":
        return None
    return float(b.decode())


def _indices(name: str, values: Any) -> np.ndarray:
    """``values`` as unsigned 32-bit indices, refused by name where they are not whole numbers
    in [0, 2³²) (a cast would wrap −1 to 4294967295)."""
    array = np.asarray(values)
    whole = array.dtype.kind in "iu" or (array.dtype.kind == "f" and bool(np.all(np.floor(array) == array)))
    if array.size and (not whole or array.min() < 0 or array.max() >= 2**32):
        raise ValueError(f"invalid {name}: must be whole numbers from 0 to 2**32 - 1 (found {array.dtype} "
                         f"values from {array.min()} to {array.max()})")
    return np.ascontiguousarray(array, dtype=np.uint32)


@dataclass(eq=False)
class Snapshot:
    """The state of every grain at one time, as numpy arrays (a copy: later runs don't change it).

    Attributes
    ----------
    time : absolute simulated time, √(σ/g).
    cycles : drive cycles elapsed (None without a plate).
    phase : drive phase in [0, 1) (0 without a plate).
    plate_height : plate height z_p in σ (0 without a plate).
    plate_velocity : plate velocity in √(gσ) (0 without a plate).
    box_size : (Lx, Ly, Lz) in σ; with a plate Lz is the grid's height, or the lid's.
    ids, species : (n,) uint32.
    diameters, masses : (n,) float64, in σ and m.
    positions : (n, 3) float64, in σ, wrapped into [0, L) along periodic axes.
    velocities : (n, 3) float64, in √(gσ).
    angular_velocities : (n, 3) float64 in √(g/σ), or None for smooth grains.
    scene_json : the scene the run started from, as JSON text (None if unknown).
    """

    time: float
    cycles: float | None
    phase: float
    plate_height: float
    plate_velocity: float
    box_size: tuple[float, float, float]
    ids: np.ndarray
    species: np.ndarray
    diameters: np.ndarray
    masses: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    angular_velocities: np.ndarray | None = None
    scene_json: str | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.time = float(self.time)
        self.cycles = None if self.cycles is None else float(self.cycles)
        self.phase = float(self.phase)
        self.plate_height = float(self.plate_height)
        self.plate_velocity = float(self.plate_velocity)
        self.box_size = tuple(float(x) for x in self.box_size)
        if len(self.box_size) != 3:
            raise ValueError(f"invalid box_size = {self.box_size!r}: must be the box's three sides")
        self.ids = _indices("ids", self.ids)
        self.species = _indices("species", self.species)
        self.diameters = np.ascontiguousarray(self.diameters, dtype=np.float64)
        self.masses = np.ascontiguousarray(self.masses, dtype=np.float64)
        self.positions = np.ascontiguousarray(self.positions, dtype=np.float64).reshape(-1, 3)
        self.velocities = np.ascontiguousarray(self.velocities, dtype=np.float64).reshape(-1, 3)
        if self.angular_velocities is not None:
            self.angular_velocities = np.ascontiguousarray(self.angular_velocities, dtype=np.float64).reshape(-1, 3)
        n = len(self.ids)
        for name in ("species", "diameters", "masses", "positions", "velocities", "angular_velocities"):
            value = getattr(self, name)
            if value is not None and len(value) != n:
                raise ValueError(f"invalid {name}: {len(value)} rows for {n} grains")

    @classmethod
    def _from_native(cls, data: dict, scene_json: str | None) -> "Snapshot":
        return cls(
            time=data["time"],
            cycles=data["cycles"],
            phase=data["phase"],
            plate_height=data["plate_height"],
            plate_velocity=data["plate_velocity"],
            box_size=data["box_size"],
            ids=data["ids"],
            species=data["species"],
            diameters=data["diameters"],
            masses=data["masses"],
            positions=data["positions"],
            velocities=data["velocities"],
            angular_velocities=data["angular_velocities"],
            scene_json=scene_json,
        )

    # ------------------------------------------------------------------------- derived views

    @property
    def n(self) -> int:
        """Number of grains."""
        return len(self.ids)

    @property
    def is_rough(self) -> bool:
        """Whether the snapshot carries angular velocities."""
        return self.angular_velocities is not None

    @property
    def box(self) -> np.ndarray:
        """freud-style box [Lx, Ly, Lz, xy, xz, yz] = [Lx, Ly, Lz, 0, 0, 0], in σ."""
        return np.array([*self.box_size, 0.0, 0.0, 0.0])

    @property
    def points(self) -> np.ndarray:
        """Positions shifted to the box centre (positions − box/2), in σ: in [−L/2, L/2) along
        periodic axes, as freud expects."""
        return self.positions - np.asarray(self.box_size) / 2.0

    @property
    def radii(self) -> np.ndarray:
        """(n,) grain radii in σ."""
        return 0.5 * self.diameters

    @property
    def scene(self):
        """The scene the run started from (a :class:`granular.Scene`), or None if unknown."""
        if self.scene_json is None:
            return None
        from .scene import Scene

        return Scene.from_json(self.scene_json)

    def kinetic_energy(self) -> tuple[float, float]:
        """(translational, rotational) kinetic energy in m g σ; rotational uses the scene's
        inertia factors (0 for smooth grains, or when the scene is unknown)."""
        translational = 0.5 * float(np.sum(self.masses * np.einsum("ij,ij->i", self.velocities, self.velocities)))
        rotational = 0.0
        if self.angular_velocities is not None and self.scene_json is not None:
            species = json.loads(self.scene_json)["species"]
            k = np.array([s.get("inertia_factor", 0.4) for s in species])[self.species]
            inertia = 0.25 * k * self.masses * self.diameters**2
            w2 = np.einsum("ij,ij->i", self.angular_velocities, self.angular_velocities)
            rotational = 0.5 * float(np.sum(inertia * w2))
        return translational, rotational

    # ------------------------------------------------------------------------- Arrow / Parquet

    def to_arrow(self):
        """The snapshot as a ``pyarrow.Table``.

        Columns: id, species (uint32), diameter, mass, x, y, z, vx, vy, vz and, for rough
        grains, wx, wy, wz (float64). Schema metadata (UTF-8 text): time, cycles, phase,
        plate_height, plate_velocity, box (JSON list), scene (JSON) and format.
        """
        import pyarrow as pa

        columns = {
            "id": pa.array(self.ids, type=pa.uint32()),
            "species": pa.array(self.species, type=pa.uint32()),
            "diameter": pa.array(self.diameters, type=pa.float64()),
            "mass": pa.array(self.masses, type=pa.float64()),
        }
        for k, name in enumerate("xyz"):
            columns[name] = pa.array(self.positions[:, k], type=pa.float64())
        for k, name in enumerate(("vx", "vy", "vz")):
            columns[name] = pa.array(self.velocities[:, k], type=pa.float64())
        if self.angular_velocities is not None:
            for k, name in enumerate(("wx", "wy", "wz")):
                columns[name] = pa.array(self.angular_velocities[:, k], type=pa.float64())
        metadata = {
            b"format": _FORMAT.encode(),
            b"time": _num(self.time),
            b"cycles": _num(self.cycles),
            b"phase": _num(self.phase),
            b"plate_height": _num(self.plate_height),
            b"plate_velocity": _num(self.plate_velocity),
            b"box": json.dumps([repr(x) for x in self.box_size]).encode(),
        }
        if self.scene_json is not None:
            metadata[b"scene"] = self.scene_json.encode()
        return pa.table(columns).replace_schema_metadata(metadata)

    @classmethod
    def from_arrow(cls, table) -> "Snapshot":
        """Reads a table written by :meth:`to_arrow` back into a snapshot (exactly)."""
        meta = table.schema.metadata or {}
        missing = [c for c in ("id", "species", "diameter", "mass", "x", "y", "z", "vx", "vy", "vz")
                   if c not in table.column_names]
        if missing:
            raise ValueError(f"invalid table: missing snapshot columns {missing}")
        if b"time" not in meta or b"box" not in meta:
            raise ValueError("invalid table: schema metadata lacks 'time' or 'box' (not a granular snapshot)")

        def col(name: str) -> np.ndarray:
            return table.column(name).to_numpy()

        def stack(names: tuple[str, str, str]) -> np.ndarray:
            return np.column_stack([col(c).astype(np.float64, copy=False) for c in names])

        angular = None
        if all(c in table.column_names for c in ("wx", "wy", "wz")):
            angular = stack(("wx", "wy", "wz"))
        scene = meta.get(b"scene")
        return cls(
            time=_unnum(meta[b"time"]),
            cycles=_unnum(meta.get(b"cycles")),
            phase=_unnum(meta.get(b"phase")) or 0.0,
            plate_height=_unnum(meta.get(b"plate_height")) or 0.0,
            plate_velocity=_unnum(meta.get(b"plate_velocity")) or 0.0,
            box_size=tuple(float(x) for x in json.loads(meta[b"box"].decode())),
            ids=col("id"),
            species=col("species"),
            diameters=col("diameter"),
            masses=col("mass"),
            positions=stack(("x", "y", "z")),
            velocities=stack(("vx", "vy", "vz")),
            angular_velocities=angular,
            scene_json=None if scene is None else scene.decode(),
        )

    def to_parquet(self, path: str | PathLike, **kwargs: Any) -> None:
        """Writes the snapshot to a Parquet file (the :meth:`to_arrow` table, metadata
        included); extra keyword arguments go to ``pyarrow.parquet.write_table``. The file is
        written whole or not at all: a failed write leaves an earlier file at ``path`` as it
        was, and a path that cannot be written raises :class:`WriteError` naming it."""
        import pyarrow.parquet as pq

        with atomic_file(path, binary=True) as handle:
            pq.write_table(self.to_arrow(), handle, **kwargs)

    @classmethod
    def read_parquet(cls, path: str | PathLike) -> "Snapshot":
        """Reads a snapshot written by :meth:`to_parquet`."""
        import pyarrow.parquet as pq

        return cls.from_arrow(pq.read_table(path))

    # ------------------------------------------------------------------------- comparison

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Snapshot):
            return NotImplemented
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if a is None or b is None or not np.array_equal(a, b):
                    return False
            elif isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
                continue
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        cycles = "" if self.cycles is None else f", cycles={self.cycles:.6g}"
        box = ", ".join(f"{x:.6g}" for x in self.box_size)
        return (f"Snapshot(n={self.n}, time={self.time:.6g}{cycles}, plate_height={self.plate_height:.6g}, "
                f"box=({box}), rough={self.is_rough})")
