"""Parameter sweeps: a grid of scenes, each run for one duration and measured, written as one
Parquet dataset with one partition per point, so that a phase diagram can be resumed and
spread over a cluster.

    >>> def layer(gamma, f_star):
    ...     return gr.Scene.vibrated_layer(lx=40, ly=6, depth=4, gamma=gamma, f_star=f_star)
    >>> result = gr.sweep(layer, {"gamma": [2.5, 3.0], "f_star": [0.3, 0.4]}, "phase", cycles=20)
    >>> result.to_table()              # one row per point with the default measure

The dataset is hive-partitioned, ``phase/gamma=2.5/f_star=0.3/part-0.parquet``, and holds the
parameters as columns too; :func:`read_sweep` opens it again later. A point counts as done
once its folder exists: it is written under a hidden temporary name and renamed into place
whole, so a run that is killed leaves no partition half written, and the next call with the
same arguments runs only the points that are missing.

Units: σ = 1, m = 1, g = 1 (times in √(σ/g), energies in m g σ).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import itertools
import json
import numbers
import os
import pickle
import secrets
import shutil
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np

from ._args import integer
from ._files import WriteError, atomic_file, make_directory
from .replicas import advance
from .scene import Scene
from .simulation import UNITS, Simulation, _progress_bar, duration

__all__ = ["sweep", "read_sweep", "summary", "SweepResult", "SweepError"]

#: The file each partition holds.
PART = "part-0.parquet"

#: The sweep's description at the root of its dataset: the parameters with their Arrow
#: types, and the duration every point runs for.
SPEC = "_sweep.json"

#: Key of the JSON note in each partition file's schema metadata: the point, the duration,
#: and the measure that made it.
NOTE_KEY = "granular.sweep"

#: Longest name of a partition folder ``key=value`` (the value percent-encoded), so that it
#: and its temporary ``.key=value.<12 hex>.tmp`` fit the 255 bytes of a file name.
MAX_NAME_BYTES = 200

#: Arrow types of the parameter columns, by the name the spec stores.
_TYPES = {"bool": "bool_", "int64": "int64", "double": "float64", "string": "string"}


@dataclass(frozen=True)
class SweepResult:
    """What :func:`sweep` did.

    Attributes
    ----------
    path : the dataset's folder.
    points : every point of the grid, in grid order (parameter values as the scenes got them).
    ran : the points run by this call.
    skipped : the points already done by an earlier call, not run again.
    dataset : the whole dataset (``pyarrow.dataset.Dataset``), earlier points included.
    """

    path: Path
    points: list[dict]
    ran: list[dict]
    skipped: list[dict]
    dataset: Any

    def to_table(self):
        """All the rows of the dataset, as one ``pyarrow.Table``."""
        return self.dataset.to_table()


class SweepError(RuntimeError):
    """Points of a sweep whose scene, run or measure raised. The other points were written.

    Attributes
    ----------
    failures : (point, exception) for each failed point, in grid order.
    result : the :class:`SweepResult` of the points that are done.
    """

    def __init__(self, failures: list[tuple[dict, BaseException]], result: SweepResult):
        lines = [f"{_label(point)}: {type(error).__name__}: {error}" for point, error in failures]
        super().__init__(f"{len(failures)} of the {len(result.points)} points failed (the others are written "
                         f"to {result.path}; calling sweep again retries the failed ones):\n  " + "\n  ".join(lines))
        self.failures = failures
        self.result = result


def summary(sim: Simulation):
    """The default measure of :func:`sweep`: one row of time (√(σ/g)), cycles (None without
    a plate), events, pair_collisions, collisions_per_grain (2 × pair collisions / n: the
    collisions a grain took part in, on average), temperature (the granular temperature
    T = Σ m|v − u|² / 3n about the mean velocity u, in m g σ), kinetic_energy and
    rotational_energy, potential_energy (m g σ), and n."""
    import pyarrow as pa

    snap = sim.snapshot()
    masses = snap.masses[:, None]
    mean = (masses * snap.velocities).sum(axis=0) / masses.sum()
    temperature = float((masses * (snap.velocities - mean) ** 2).sum() / (3 * sim.n))
    translational, rotational = sim.kinetic_energy()
    counters = sim.counters
    row = {
        "time": (sim.time, pa.float64()),
        "cycles": (sim.cycles, pa.float64()),
        "events": (counters["events"], pa.int64()),
        "pair_collisions": (counters["pair_collisions"], pa.int64()),
        "collisions_per_grain": (2.0 * counters["pair_collisions"] / sim.n, pa.float64()),
        "temperature": (temperature, pa.float64()),
        "kinetic_energy": (translational, pa.float64()),
        "rotational_energy": (rotational, pa.float64()),
        "potential_energy": (sim.potential_energy(), pa.float64()),
        "n": (sim.n, pa.int64()),
    }
    return pa.table({name: pa.array([value], type=kind) for name, (value, kind) in row.items()})


#: The columns :func:`summary` returns.
SUMMARY_COLUMNS = ("time", "cycles", "events", "pair_collisions", "collisions_per_grain", "temperature",
                   "kinetic_energy", "rotational_energy", "potential_energy", "n")


def sweep(
    scene_fn: Callable[..., Scene],
    grid: Mapping[str, Any] | Sequence[Mapping[str, Any]],
    out: str | os.PathLike,
    *,
    time: float | None = None,
    cycles: float | None = None,
    events: int | None = None,
    measure: Callable[[Simulation], Any] | None = None,
    executor: concurrent.futures.Executor | None = None,
    batch: int | None = None,
    progress: Any = False,
) -> SweepResult:
    """Runs ``scene_fn(**point)`` for every point of ``grid`` for exactly one of ``time``
    (√(σ/g)), ``cycles`` (drive periods; the scenes need a plate) or ``events``, as
    :meth:`Simulation.run` takes them, measures each with ``measure(sim)``, and writes one
    Parquet dataset under ``out`` with one partition per point. Returns a
    :class:`SweepResult` (the dataset, the points run and those skipped).

    Parameters
    ----------
    scene_fn : a function of the parameters returning a :class:`Scene`. With a process-based
        ``executor`` it must be picklable: a function defined at module level (Dask sends
        functions of a script or notebook, lambdas too, by value).
    grid : ``{"gamma": [2.5, 3.0], "f_star": [0.3, 0.4]}``, the Cartesian product of the
        values (a single value stands for a list of one), or a list of points
        ``[{"gamma": 2.5, "f_star": 0.3}, ...]`` that all set the same parameters. Names are
        Python identifiers not starting with ``_`` (with the default measure, none of its
        columns); values are numbers, booleans or strings (they name the partitions, so
        ``name=value`` must fit in 200 bytes). A parameter with both integer and float values is
        float throughout. Put ``seed`` in the grid for independent replicas of one point.
    out : the dataset's folder, created if needed; a folder that holds anything but a sweep
        is refused. It holds one sweep: a later call must give the same parameters and
        duration (it then runs only the missing points, or new values of the same
        parameters), or it raises ``ValueError`` before anything runs.
    measure : ``measure(sim) -> dict or pyarrow.Table`` after the run: a dict of numbers is
        one row, a dict of equal-length columns (numbers broadcast) or a table is several.
        The point's parameters are added as columns. Default :func:`summary`.
    executor : None runs the points here as replicas, in parallel through the engine's
        threads (``RAYON_NUM_THREADS``), ``batch`` points at a time (default all: every
        scene is built before the run starts). Any ``concurrent.futures.Executor`` instead
        runs each point as one task that builds, runs and measures it and returns its
        table, which this process writes as it arrives. A ``ThreadPoolExecutor`` runs them
        here too (the engine releases the GIL); a ``ProcessPoolExecutor`` is best started with
        ``mp_context=multiprocessing.get_context("spawn")`` when this process has threads.
        For a cluster, Dask::

            from dask.distributed import Client
            client = Client("tcp://scheduler:8786")   # or Client(LocalCluster()), a SLURMCluster, ...
            gr.sweep(layer, grid, "phase", cycles=200, executor=client.get_executor())

        (every worker needs granular installed; ``out`` is written by this process only).
    batch : with ``executor=None``, how many points are built and run together; a point
        is written as soon as its batch ends.
    progress : True shows a tqdm bar (in the duration's unit summed over the points when
        run here, in points with an executor); an open bar is advanced instead.

    A point counts as done once its partition folder exists; each is written whole under a
    hidden temporary name and renamed into place, so a killed sweep leaves no half-written
    point, and calling again skips the points that are done (delete a point's folder to run
    it again). Ctrl-C stops the sweep within one chunk of events (or cancels the tasks not
    yet started); the points written stay. A point whose scene, run or measure raises does
    not stop the others, nor does a partition that cannot be written: once they are
    written, :class:`SweepError` lists the failures.
    Bad arguments (a ``scene_fn`` or ``measure`` that is not callable, an empty or malformed
    grid, not one duration, a ``batch`` < 1, an ``executor`` that is not an Executor) raise
    ``TypeError`` or ``ValueError`` naming the argument and the value before anything runs.
    """
    if not callable(scene_fn):
        raise TypeError(f"invalid scene_fn = {scene_fn!r}: must be a function of the parameters returning a granular.Scene")
    name, value = duration("sweep", time, cycles, events)
    points, types = _points(grid)
    if measure is None:
        measure = summary
        clash = [key for key in points[0] if key in SUMMARY_COLUMNS]
        if clash:
            raise ValueError(f"invalid grid: parameter {clash[0]!r} is also a column of the default measure "
                             f"(summary: {', '.join(SUMMARY_COLUMNS)}); rename it, or pass a measure")
    elif not callable(measure):
        raise TypeError(f"invalid measure = {measure!r}: must be a function of a Simulation returning a dict "
                        "or a pyarrow.Table")
    if executor is not None and not isinstance(executor, concurrent.futures.Executor):
        raise TypeError(f"invalid executor = {executor!r}: must be None (run here, in parallel) or a "
                        "concurrent.futures.Executor (a ThreadPoolExecutor, ProcessPoolExecutor, or Dask's "
                        "Client.get_executor())")
    if batch is not None:
        if executor is not None:
            raise ValueError(f"invalid batch = {batch!r}: batches are for executor=None; an executor runs one "
                             "point per task")
        batch = integer("batch", batch, 1, 2**63 - 1)
    if isinstance(executor, concurrent.futures.ProcessPoolExecutor):
        for argument, function in (("scene_fn", scene_fn), ("measure", measure)):
            try:
                pickle.dumps(function)
            except Exception as error:
                raise ValueError(f"invalid {argument} = {function!r}: a ProcessPoolExecutor cannot send it to its "
                                 f"workers ({error}); define it at module level") from None
    if not isinstance(out, (str, os.PathLike)):
        raise TypeError(f"invalid out = {out!r}: must be a folder path (str or os.PathLike)")
    root = Path(out)
    points, types = _claim(root, points, types, {name: value})

    done = [p for p in points if (root / _partition(p) / PART).is_file()]
    pending = [p for p in points if not (root / _partition(p) / PART).is_file()]
    for point in pending:
        _remove_temporaries(root / _partition(point))
    note = {"run": {name: value}, "measure": _qualified_name(measure)}
    failures: list[tuple[dict, BaseException]] = []
    ran: list[dict] = []

    def finished(point: dict, measured: Any) -> None:
        try:
            table = _with_parameters(_as_table(measured, point), point, types)
            _write_partition(root, point, table, note)
        except (TypeError, ValueError, OSError) as error:
            failures.append((point, error))
            return
        ran.append(point)

    if executor is None:
        _run_here(scene_fn, pending, name, value, measure, batch or max(len(pending), 1), progress,
                  finished, failures)
    else:
        _run_tasks(executor, scene_fn, pending, name, value, measure, progress, finished, failures)

    order = {_partition(p): k for k, p in enumerate(points)}
    failures.sort(key=lambda f: order[_partition(f[0])])
    ran.sort(key=lambda p: order[_partition(p)])
    result = SweepResult(path=root, points=points, ran=ran, skipped=done, dataset=read_sweep(root))
    if failures:
        raise SweepError(failures, result) from failures[0][1]
    return result


def read_sweep(out: str | os.PathLike):
    """The dataset :func:`sweep` wrote under ``out``, as a ``pyarrow.dataset.Dataset`` whose
    partitions are read with the parameters' own types (``.to_table()`` reads it all;
    ``filter=pyarrow.dataset.field("gamma") == 3.0`` reads only those partitions). Other
    readers: the parameters are columns of every file, so read it without hive partitioning,
    e.g. ``pyarrow.parquet.read_table(out, partitioning=None)``. Raises ``ValueError`` if
    ``out`` holds no sweep."""
    import pyarrow as pa
    import pyarrow.dataset as ds

    root = Path(out)
    spec = _read_spec(root)
    if spec is None:
        raise ValueError(f"invalid out = {os.fspath(out)!r}: holds no sweep (no {SPEC})")
    schema = pa.schema([(k, getattr(pa, _TYPES[t])()) for k, t in spec["parameters"].items()])
    # Only the points' files, in the order of their folders: not a temporary (hidden) or
    # anything else the folder may hold.
    depth = len(spec["parameters"])
    files = sorted(str(path) for path in root.glob("/".join(["[!.]*"] * depth + [PART])) if path.is_file())
    return ds.dataset(files, format="parquet", partitioning=ds.partitioning(schema, flavor="hive"),
                      partition_base_dir=str(root))


# --------------------------------------------------------------------------------- running


def _simulation(scene_fn: Callable[..., Scene], point: dict) -> Simulation:
    scene = scene_fn(**point)
    if not isinstance(scene, Scene):
        raise TypeError(f"scene_fn(**{point!r}) returned {scene!r}: must return a granular.Scene")
    return Simulation(scene)


def _run_point(scene_fn: Callable[..., Scene], point: dict, name: str, value: float | int,
               measure: Callable[[Simulation], Any]):
    """One point from scene to table (without its parameter columns): the task an executor
    runs."""
    sim = _simulation(scene_fn, point)
    sim.run(**{name: value})
    return _as_table(measure(sim), point)


def _run_here(scene_fn, pending, name, value, measure, batch, progress, finished, failures) -> None:
    """The points as replicas in this process, ``batch`` at a time."""
    bar, own_bar = _progress_bar(progress, value * len(pending), UNITS[name])
    try:
        for start in range(0, len(pending), batch):
            sims, points = [], []
            for point in pending[start:start + batch]:
                try:
                    sims.append(_simulation(scene_fn, point))
                    points.append(point)
                except Exception as error:
                    failures.append((point, error))
            outcomes = advance(sims, name, value, bar)
            for point, sim, failure in zip(points, sims, outcomes):
                if failure is not None:
                    failures.append((point, failure))
                    continue
                try:
                    measured = measure(sim)
                except Exception as error:
                    failures.append((point, error))
                    continue
                finished(point, measured)
    finally:
        if own_bar:
            bar.close()


def _run_tasks(executor, scene_fn, pending, name, value, measure, progress, finished, failures) -> None:
    """One task per point on ``executor``; each table is written as it arrives."""
    bar, own_bar = _progress_bar(progress, len(pending), "points")
    futures = {executor.submit(_run_point, scene_fn, point, name, value, measure): point for point in pending}
    try:
        for future in concurrent.futures.as_completed(futures):
            point = futures[future]
            try:
                measured = future.result()
            except Exception as error:
                failures.append((point, error))
            else:
                finished(point, measured)
            if bar is not None:
                bar.update(1)
    except BaseException:
        for future in futures:
            future.cancel()
        raise
    finally:
        if own_bar:
            bar.close()


# --------------------------------------------------------------------------------- the grid


def _points(grid: Any) -> tuple[list[dict], dict[str, str]]:
    """The points of ``grid`` in order, each a dict of plain values, and the Arrow type of
    each parameter."""
    if isinstance(grid, Mapping):
        if not grid:
            raise ValueError(f"invalid grid = {grid!r}: must name at least one parameter")
        axes = {}
        for key, values in grid.items():
            _check_name(f"grid key {key!r}", key)
            if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
                values = [values]
            values = list(values)
            if not values:
                raise ValueError(f"invalid grid[{key!r}] = {grid[key]!r}: must hold at least one value")
            axes[key] = [_value(f"grid[{key!r}][{k}]", v) for k, v in enumerate(values)]
        points = [dict(zip(axes, combination)) for combination in itertools.product(*axes.values())]
    elif isinstance(grid, Sequence) and not isinstance(grid, (str, bytes)):
        if not grid:
            raise ValueError(f"invalid grid = {grid!r}: must hold at least one point")
        points = []
        for k, point in enumerate(grid):
            if not isinstance(point, Mapping) or not point:
                raise ValueError(f"invalid grid[{k}] = {point!r}: must be a dict of parameter values")
            for key in point:
                _check_name(f"grid[{k}] key {key!r}", key)
            if k and set(point) != set(points[0]):
                raise ValueError(f"invalid grid[{k}] = {dict(point)!r}: must set the same parameters as grid[0] "
                                 f"({', '.join(points[0])})")
            points.append({key: _value(f"grid[{k}][{key!r}]", point[key]) for key in (points[0] if k else point)})
    else:
        raise TypeError(f"invalid grid = {grid!r}: must be a dict of parameter values or a list of points (dicts)")

    types = {}
    for key in points[0]:
        kinds = {_kind(p[key]) for p in points}
        if kinds == {"int64", "double"}:
            for p in points:
                p[key] = float(p[key])
            kinds = {"double"}
        if len(kinds) > 1:
            raise ValueError(f"invalid grid: parameter {key!r} mixes values of types {', '.join(sorted(kinds))}; "
                             "give it values of one type")
        types[key] = kinds.pop()
    for key in points[0]:
        for point in points:
            folder = f"{key}={_text(point[key])}"
            if len(folder.encode()) > MAX_NAME_BYTES:
                raise ValueError(f"invalid grid[{key!r}] value {str(point[key])[:40]!r}… : it names the partition "
                                 f"folder {folder[:40]}… of {len(folder.encode())} bytes, at most {MAX_NAME_BYTES}; "
                                 "give a shorter name or value")
    seen: dict[str, int] = {}
    for k, point in enumerate(points):
        where = _partition(point)
        if where in seen:
            raise ValueError(f"invalid grid: point {k} ({_label(point)}) repeats point {seen[where]}")
        seen[where] = k
    return points, types


def _check_name(what: str, key: Any) -> None:
    if not isinstance(key, str) or not key.isidentifier() or key.startswith("_"):
        raise ValueError(f"invalid {what}: a parameter name must be a Python identifier not starting with '_' "
                         "(it is a keyword of scene_fn and names a partition folder)")


def _value(where: str, value: Any) -> Any:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, str):
        # Hive readers take this value for a missing one.
        if value == "__HIVE_DEFAULT_PARTITION__":
            raise ValueError(f"invalid {where} = {value!r}: hive readers take this value for a missing one")
        return value
    if isinstance(value, bool):
        return value
    if isinstance(value, numbers.Integral):
        if not -2**63 <= value < 2**63:
            raise ValueError(f"invalid {where} = {value!r}: an integer parameter must fit in 64 bits")
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    raise ValueError(f"invalid {where} = {value!r}: a parameter value must be a number, a boolean or a string "
                     "(it names the partition)")


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int64"
    if isinstance(value, float):
        return "double"
    return "string"


def _text(value: Any) -> str:
    """The value as its partition folder spells it: exact for floats, lower case for
    booleans as hive readers expect, percent-encoded for strings."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return str(value)
    return quote(value, safe="")


def _partition(point: dict) -> str:
    return "/".join(f"{key}={_text(value)}" for key, value in point.items())


def _label(point: dict) -> str:
    return ", ".join(f"{key}={value!r}" for key, value in point.items())


# --------------------------------------------------------------------------------- writing


def _read_spec(root: Path) -> dict | None:
    try:
        text = (root / SPEC).read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        text = ""
    try:
        spec = json.loads(text)
    except ValueError:
        spec = None
    if (not isinstance(spec, dict) or not isinstance(spec.get("parameters"), dict) or "run" not in spec
            or not all(t in _TYPES for t in spec["parameters"].values())):
        raise ValueError(f"invalid out = {os.fspath(root)!r}: its {SPEC} is not a sweep's description")
    return spec


def _claim(root: Path, points: list[dict], types: dict[str, str], run: dict) -> tuple[list[dict], dict[str, str]]:
    """Makes ``root`` the home of this sweep, or a ValueError if it holds another: the points
    and parameter types as the folder holds them (its order of the parameters; integers as
    floats where it has floats)."""
    make_directory(root)
    held = _read_spec(root)
    if held is None:
        with contextlib.suppress(OSError):
            other = next((entry.name for entry in os.scandir(root)), None)
            if other is not None:
                raise ValueError(f"invalid out = {os.fspath(root)!r}: it holds {other!r} but no sweep "
                                 f"(no {SPEC}); give an empty or new folder")
        with atomic_file(root / SPEC) as f:
            json.dump({"format": 1, "parameters": types, "run": run}, f, indent=1)
        return points, types
    kept = held["parameters"]
    promoted = {k: "double" if (t, kept.get(k)) == ("int64", "double") else t for k, t in types.items()}
    if promoted != kept:
        raise ValueError(f"invalid out = {os.fspath(root)!r}: it holds a sweep over {_over(kept)}, not "
                         f"{_over(types)}; give another folder")
    if held["run"] != run:
        raise ValueError(f"invalid out = {os.fspath(root)!r}: its points ran for {_described(held['run'])}, "
                         f"this sweep asks {_described(run)}; give another folder")
    return [{k: float(p[k]) if promoted[k] != types[k] else p[k] for k in kept} for p in points], kept


def _over(types: dict) -> str:
    return ", ".join(f"{k} ({t})" for k, t in types.items())


def _described(d: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in d.items())


def _remove_temporaries(final: Path) -> None:
    """Removes what a killed sweep left of the point that ``final`` will hold."""
    with contextlib.suppress(OSError):
        for left in final.parent.glob(f".{final.name}.*.tmp"):
            shutil.rmtree(left, ignore_errors=True)


def _write_partition(root: Path, point: dict, table: Any, note: dict) -> None:
    """Writes ``table`` as the point's partition: into a hidden folder first, renamed into
    place once the file is whole (a folder that appeared meanwhile is kept)."""
    import pyarrow.parquet as pq

    final = root / _partition(point)
    make_directory(final.parent)
    temporary = final.parent / f".{final.name}.{secrets.token_hex(6)}.tmp"
    make_directory(temporary)
    try:
        metadata = dict(table.schema.metadata or {})
        metadata[NOTE_KEY.encode()] = json.dumps({"point": point, **note}).encode()
        with atomic_file(temporary / PART, binary=True) as f:
            pq.write_table(table.replace_schema_metadata(metadata), f)
        try:
            os.rename(temporary, final)
        except OSError as error:
            if not (final / PART).is_file():
                raise WriteError(error.errno, error.strerror or str(error), str(final)) from None
    finally:
        shutil.rmtree(temporary, ignore_errors=True)


def _as_table(measured: Any, point: dict):
    """What a measure returned, as a ``pyarrow.Table``."""
    import pyarrow as pa

    if isinstance(measured, pa.Table):
        return measured
    if isinstance(measured, Mapping) and measured:
        columns = {str(k): v for k, v in measured.items()}
        lengths = {len(v) for v in columns.values() if _is_column(v)}
        if len(lengths) > 1:
            raise ValueError(f"measure(sim) at {_label(point)} returned columns of lengths "
                             f"{sorted(lengths)}: they must have one length")
        rows = lengths.pop() if lengths else 1
        return pa.table({k: v if _is_column(v) else [v] * rows for k, v in columns.items()})
    raise TypeError(f"measure(sim) at {_label(point)} returned {measured!r}: must return a dict of values or "
                    "columns, or a pyarrow.Table")


def _is_column(value: Any) -> bool:
    import pyarrow as pa

    if isinstance(value, np.ndarray):
        return value.ndim > 0
    return isinstance(value, (list, tuple, pa.Array, pa.ChunkedArray))


def _with_parameters(table: Any, point: dict, types: dict[str, str]):
    """``table`` with the point's parameters as its first columns."""
    import pyarrow as pa

    for key in point:
        if key in table.column_names:
            raise ValueError(f"measure(sim) at {_label(point)} returned a column {key!r}, which is a parameter "
                             "of the sweep; rename it")
    for k, (key, value) in enumerate(point.items()):
        kind = getattr(pa, _TYPES[types[key]])()
        table = table.add_column(k, pa.field(key, kind), pa.array([value] * table.num_rows, type=kind))
    return table


def _qualified_name(function: Any) -> str:
    module = getattr(function, "__module__", None) or "?"
    return f"{module}.{getattr(function, '__qualname__', type(function).__name__)}"

