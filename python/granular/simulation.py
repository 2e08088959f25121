"""The simulation wrapper: runs a scene for a time, a number of drive cycles or of events.

Runs go in chunks of native calls that release the GIL; between chunks Python handles
signals, so Ctrl-C raises KeyboardInterrupt between two events and leaves the simulation
consistent: a later run continues the same trajectory. A checkpoint (:meth:`Simulation.save`,
:meth:`Simulation.load`) continues it the same way in another process, running averages
included (:attr:`Simulation.observers`).

Units: σ = 1, m = 1, g = 1 (times in √(σ/g), energies in m g σ).
"""

from __future__ import annotations

import json
import math
import numbers
import os
from collections.abc import Mapping
from typing import Any

from . import _granular
from ._args import integer
from .scene import Scene
from .snapshot import Snapshot

__all__ = ["Simulation"]

#: Most events handled by one native call; bounds the delay before Ctrl-C is seen.
CHUNK_EVENTS = 200_000

#: How a progress bar names the unit of each kind of duration.
UNITS = {"time": "τ", "cycles": "cycles", "events": "events"}

#: Format of the note that :meth:`Simulation.save` stores beside the engine's state (JSON):
#: 1 holds the scene and its parameters; 2 adds ``format`` and the running averages,
#: ``observers``, each ``{"kind": class name, "state": base64 of its bytes}`` (and
#: ``"dropped"`` for CollisionRates).
NOTE_FORMAT = 2


class Simulation:
    """A running event-driven simulation of a :class:`Scene`, starting at time 0.

    The same scene (and seed) gives the same trajectory bit for bit, however the run is cut
    into calls of :meth:`run` and whatever is observed in between.
    """

    __slots__ = ("_native", "_scene", "_scene_json", "_observers")

    def __init__(self, scene: Scene):
        """Validates ``scene`` and builds the simulation at t = 0 (raises SceneError)."""
        if isinstance(scene, Scene):
            native_scene = scene.native
        elif isinstance(scene, _granular.Scene):
            native_scene, scene = scene, Scene(scene)
        else:
            raise TypeError(f"Simulation() takes a granular.Scene, not {type(scene).__name__}")
        self._native = _granular.Simulation(native_scene)
        self._scene = scene
        self._scene_json: str | None = None
        self._observers: dict[str, Any] = {}

    # ----------------------------------------------------------------------------- running

    def run(
        self,
        time: float | None = None,
        *,
        cycles: float | None = None,
        events: int | None = None,
        progress: Any = False,
    ) -> None:
        """Runs for exactly one of: ``time`` (in √(σ/g)), ``cycles`` (drive periods, counted
        through scheduled changes of frequency; needs a plate) or ``events`` (events of any
        kind), counted from now.

        ``progress=True`` shows a tqdm bar in that unit; an open tqdm bar (anything with an
        ``update`` method) is advanced in that unit instead and left open, so that one bar
        can follow several calls. Ctrl-C raises KeyboardInterrupt within one chunk of
        events and leaves the simulation usable. Raises
        :class:`granular.RunError` (a ``RuntimeError``) if grains jam so that events repeat
        without time advancing.
        """
        name, value = duration("run", time, cycles, events)
        start_time, start_cycles = self._native.time, self._native.cycles
        start_events = self._native.counters["events"]

        budget = None
        if name == "events":
            budget, until = value, math.inf
        elif name == "time":
            until = start_time + value
        else:
            # Refuses a scene without a plate and negative cycles, by name; the engine then
            # counts the cycles through any scheduled change of frequency on the way.
            self._native.time_after_cycles(value)
            target = self._native.cycles + value

        bar, own_bar = _progress_bar(progress, value, UNITS[name])
        try:
            shown = 0.0
            while True:
                chunk = CHUNK_EVENTS if budget is None else min(CHUNK_EVENTS, budget)
                if chunk == 0:
                    break
                before = self._native.counters["events"]
                if name == "cycles":
                    reached = self._native.advance_cycles(target, chunk)
                else:
                    reached = self._native.advance(until, chunk)
                done = self._native.counters["events"] - before
                if bar is not None:
                    now = self._measure(name, start_time, start_events, start_cycles)
                    bar.update(now - shown)
                    shown = now
                if reached:
                    break
                if budget is not None:
                    budget -= done
        finally:
            if own_bar:
                bar.close()

    def _measure(self, name: str, start_time: float, start_events: int, start_cycles: float | None) -> float:
        if name == "events":
            return self._native.counters["events"] - start_events
        if name == "time":
            return self._native.time - start_time
        return self._native.cycles - start_cycles

    def sample(
        self,
        observe: Any,
        time: float | None = None,
        *,
        cycles: float | None = None,
        every: int | None = None,
        phases: Any = None,
        interval: float | None = None,
        events: int | None = None,
        progress: Any = False,
    ) -> int:
        """Runs for ``time`` (√(σ/g)) or ``cycles`` (drive periods, counted through any
        scheduled change of frequency as :meth:`run` counts them), counted from now, and feeds
        every observable in ``observe`` at each sampling instant; returns the number of
        samples taken. The instants are given by one of:

        - ``every`` and ``phases``, a strobe: at each drive phase in ``phases`` (increasing,
          in [0, 1); phase 0 is the plate at its rest height moving up) of every
          ``every``-th cycle, counted from cycle 0. ``every=2, phases=[0.0]`` strobes at f/2,
          as one looks at period-doubled patterns; ``every`` defaults to 1 and ``phases`` to
          [0.0]. Needs a plate. Across a scheduled change of frequency the instants follow the
          cycles as they are counted (:attr:`cycles`). A sample lands on its phase to
          rounding (~10⁻¹⁵), so one due at phase 0 may read 0.999…: to fill phase bins,
          strobe at their centres.
        - ``interval``: every ``interval`` of time (√(σ/g)) from now, not now itself.
        - ``events``: every ``events`` events of any kind from now.

        ``observe`` is one item or a sequence of them: :mod:`granular.observables`
        accumulators (SlabFields, HorizontalFields, VelocityHistogram, PairCorrelation),
        which the engine feeds itself at each sample, without the GIL or a Python call, and
        callables, called with a :class:`Snapshot` of each sample. Feeding them so gives the
        same numbers, bit for bit, as ``add(sim)`` at the same instants; the trajectory is the
        one an unsampled run follows. A sample due at the very end of the run may fall on
        either side of it by rounding. While the run goes on the simulation cannot be read
        (a callable reads its snapshot).

        ``progress`` is as in :meth:`run` (in time or cycles). Ctrl-C raises
        KeyboardInterrupt within one sample or about 10⁶ events, whichever comes first, and
        an exception raised by a callable stops the run at that sample and propagates; either
        way the simulation is left usable at the instant it stopped and the accumulators
        hold the samples taken so far. Bad arguments (two ways of sampling at once, a phase
        outside [0, 1), every=0, interval ≤ 0) raise :class:`granular.SceneError` naming the
        argument and the value.
        """
        import numbers as _numbers

        from . import observables
        from ._args import real

        given = {k: v for k, v in (("time", time), ("cycles", cycles)) if v is not None}
        if len(given) != 1:
            got = ", ".join(f"{k}={v!r}" for k, v in given.items()) or "none of them"
            raise ValueError(f"sample() takes exactly one of time= or cycles=; got {got}")
        (name, value), = given.items()
        value = real(name, value)
        if not math.isfinite(value) or value < 0:
            raise ValueError(f"invalid {name} = {value!r}: must be a finite number >= 0")
        if every is not None:
            every = integer("every", every, 0, 2**64 - 1)
        if phases is not None:
            if isinstance(phases, _numbers.Real):
                phases = [phases]
            elif isinstance(phases, (str, bytes)) or not hasattr(phases, "__iter__"):
                raise _granular.SceneError(f"invalid phases = {phases!r}: must be drive phases in [0, 1)")
            phases = [real(f"phases[{k}]", p) for k, p in enumerate(phases)]
        if interval is not None:
            interval = real("interval", interval)
        if events is not None:
            events = integer("events", events, 0, 2**64 - 1)

        items = list(observe) if isinstance(observe, (list, tuple)) else [observe]
        native_items, accumulators, seen = [], [], set()
        for k, item in enumerate(items):
            if id(item) in seen:
                raise _granular.SceneError(f"invalid observe[{k}] = {item!r}: it is in observe twice")
            seen.add(id(item))
            if isinstance(item, observables._Accumulator):
                native_items.append(item._native)
                accumulators.append(item)
            elif isinstance(item, observables.CollisionRates):
                raise _granular.SceneError(
                    f"invalid observe[{k}] = {item!r}: collision rates count the collision record, "
                    "not samples; call record_collisions() before the run and rates.add(sim) after it")
            elif callable(item):
                native_items.append(self._snapshot_caller(item))
            else:
                raise _granular.SceneError(
                    f"invalid observe[{k}] = {item!r}: must be an observable (SlabFields, HorizontalFields, "
                    "VelocityHistogram, PairCorrelation) or a callable taking a Snapshot")

        start_time, start_cycles = self._native.time, self._native.cycles
        if name == "time":
            end = {"until": start_time + value}
        else:
            # Refuses a scene without a plate by name, with the value given.
            self._native.time_after_cycles(value)
            end = {"cycles": start_cycles + value}
        bar, own_bar = _progress_bar(progress, value, "τ" if name == "time" else "cycles")
        shown = 0.0

        def advance_bar(now_time: float, now_cycles: float | None) -> None:
            nonlocal shown
            now = now_time - start_time if name == "time" else now_cycles - start_cycles
            bar.update(now - shown)
            shown = now

        try:
            return _granular.run_sampled(
                self._native, **end, every=every, phases=phases, interval=interval, events=events,
                observe=native_items, progress=None if bar is None else advance_bar)
        finally:
            for accumulator in accumulators:
                accumulator._cache = None
            if bar is not None:
                advance_bar(self._native.time, self._native.cycles)
                if own_bar:
                    bar.close()

    def _snapshot_caller(self, function: Any) -> Any:
        """``function`` called with a :class:`Snapshot` where the engine hands a native one."""
        if self._scene_json is None:
            self._scene_json = self._scene.to_json()
        scene_json = self._scene_json

        def call(data: Any) -> None:
            try:
                function(Snapshot._from_native(data, scene_json))
            except RuntimeError as error:
                # The engine holds the simulation while it runs: pyo3 says only that it is borrowed.
                if "borrowed" in str(error):
                    raise RuntimeError(f"{function!r} used the simulation during its own sample(); a callable "
                                       "reads the Snapshot it is given (the simulation is free again once "
                                       "sample() returns)") from error
                raise

        return call

    # ----------------------------------------------------------------------------- measuring

    def record_collisions(self, start: float, stop: float, *, limit: int = 1_000_000) -> None:
        """Records every grain–grain collision at absolute times ``start`` ≤ t ≤ ``stop``
        (√(σ/g); ``stop=math.inf`` records until further notice), as the two grains were just
        before it; :meth:`collision_records` hands them over. At most ``limit`` are kept (about
        190 bytes each), the rest counted as dropped. A new call replaces the recording and
        forgets what it held. Times in cycles: ``sim.time_after_cycles(k)`` is the absolute
        time k cycles from now."""
        from ._args import real

        _granular.record_collisions(self._native, real("start", start), real("stop", stop),
                                    integer("limit", limit, 0, 2**63 - 1))

    def collision_records(self):
        """Takes the collisions recorded since the last call, as ``(table, dropped)``:
        ``dropped`` is the number in the window that were not kept for want of room (the
        ``limit`` of :meth:`record_collisions`), and ``table`` a ``pyarrow.Table`` with one row
        per collision in time order:

        - time (√(σ/g)); first, second (uint32 grain indices, as in snapshots' ``ids``);
        - x1, y1, z1 and x2, y2, z2 (σ): the centres at contact, the second grain's as the
          first sees it (its nearest periodic image), so that r₁ − r₂ has length
          (σ₁ + σ₂)/2; positions are not wrapped into the box;
        - vx1 … vz2 (√(gσ)) and wx1 … wz2 (√(g/σ), zero for smooth grains): velocities and
          angular velocities just before the collision;
        - protected (bool): whether collapse protection made it elastic and smooth;
        - plate_height (σ) and phase (drive phase in [0, 1)) at that instant, 0 without a plate.

        The normal relative velocity is g_n = (v₁ − v₂)·n̂ with n̂ = (r₁ − r₂)/|r₁ − r₂|
        (negative: approaching). The metadata holds the units, ``dropped`` and ``z_period``
        (the box height when z is periodic, for :class:`granular.observables.CollisionRates`).
        """
        import json

        import pyarrow as pa

        columns, dropped, z_period = _granular.take_collision_records(self._native)
        table = pa.table(columns)
        metadata = {"units": "times √(σ/g), lengths σ, velocities √(gσ), angular velocities √(g/σ)",
                    "dropped": str(dropped), "z_period": json.dumps(z_period)}
        return table.replace_schema_metadata(metadata), dropped

    @property
    def boundary_momentum(self) -> dict:
        """Momentum the grains have delivered to each boundary since t = 0, in m√(gσ) (grain
        mass × σ/√(σ/g)): the time integral of the force they exert on it. A dict of (3,)
        numpy arrays: plate, lid, wall_x_low, wall_x_high, wall_y_low, wall_y_high (the flat
        side walls at x = 0, x = Lx, y = 0, y = Ly) and cylinder; zero for a boundary the
        scene lacks.

        Two readings P₁ at t₁ and P₂ at t₂ give the mean force on a boundary over the window,
        F = (P₂ − P₁)/(t₂ − t₁) in m g, and the mean pressure on a flat one its component
        along the outward normal over its area A, p = F·n̂/A in m g/σ²: n̂ = +x̂ for
        wall_x_high, −x̂ for wall_x_low, −ẑ for the plate (A = Lx·Ly), +ẑ for the lid. The
        cylinder's reading is the net force on the whole wall, which cancels round the
        circle in a uniform layer. In total the grains' momentum obeys
        P(t) − P(0) = −M g t ẑ − Σ (momentum delivered), M their total mass."""
        return _granular.boundary_momentum(self._native)

    # ----------------------------------------------------------------------------- state

    @property
    def scene(self) -> Scene:
        """The scene the simulation started from."""
        return self._scene

    @property
    def time(self) -> float:
        """Absolute simulated time, in √(σ/g)."""
        return self._native.time

    @property
    def cycles(self) -> float | None:
        """Drive cycles elapsed, time·f (None without a plate)."""
        return self._native.cycles

    @property
    def phase(self) -> float:
        """Drive phase in [0, 1) (0 without a plate)."""
        return self._native.phase

    @property
    def plate(self) -> tuple[float, float] | None:
        """Plate height (σ) and velocity (√(gσ)) now (None without a plate)."""
        return self._native.plate

    @property
    def n(self) -> int:
        """Number of grains."""
        return self._native.n

    @property
    def is_rough(self) -> bool:
        """Whether grains carry angular velocities."""
        return self._native.is_rough

    @property
    def pair_virial(self) -> float:
        """Σ (r_i − r_j)·J_i over every pair collision since t = 0 (length times impulse, in
        m σ √(gσ)); the collisional pressure over a window Δt is ΔΣ / (3 V Δt)."""
        return self._native.pair_virial

    @property
    def drive(self) -> dict | None:
        """The plate's motion now, as :attr:`Scene.drive` gives it at t = 0 (it follows the
        schedule); None without a plate."""
        return self._native.drive

    def material(self, a: int, b: int) -> dict:
        """The grain–grain material of species a with b now (it follows the schedule)."""
        return self._native.material(_index("a", a), _index("b", b))

    def wall_material(self, a: int) -> dict:
        """The grain–wall material of species a now (it follows the schedule)."""
        return self._native.wall_material(_index("a", a))

    @property
    def counters(self) -> dict[str, int]:
        """Event counts so far: events (all kinds), pair_collisions, plate_collisions,
        wall_collisions (side walls and lid), cell_crossings, list_rebuilds (a grain left the
        skin of its neighbour list), stale_events,
        protected_collisions (made elastic by collapse protection), resting_lifts, kicks
        (kick times of white-noise heating, each kicking ``heating["pairs"]`` pairs) and
        schedule_changes (schedule entries applied)."""
        return self._native.counters

    @property
    def diagnostics(self) -> dict[str, float]:
        """Error figures so far: largest_pair_overlap and largest_wall_overlap (σ) at contact,
        largest_plate_jump (σ), the largest jump of the plate's position at a scheduled
        change (0 when every change found an instant of equal position), and largest_plate_gap
        (σ), the largest gap left at a plate or shaking-lid contact, the plate solver's
        residual (at most the scene's ``numerics["root_tolerance"]`` plus what the clock
        resolves, 4·|approach speed|·ε·t)."""
        return self._native.diagnostics

    def kinetic_energy(self) -> tuple[float, float]:
        """(translational, rotational) kinetic energy now, in m g σ."""
        return self._native.kinetic_energy()

    def potential_energy(self) -> float:
        """Gravitational potential energy Σ m g z now, in m g σ."""
        return self._native.potential_energy()

    def momentum(self) -> tuple[float, float, float]:
        """Total linear momentum now, in m √(gσ)."""
        return self._native.momentum()

    @property
    def bytes_per_grain(self) -> float:
        """Memory the evolving state holds per grain, in bytes (grain arrays, events, queue,
        cell lists; the scene's copy of the initial state not counted)."""
        return self._native.bytes_per_grain

    @property
    def neighbour_skin(self) -> float:
        """Skin of the neighbour lists this run uses, in σ; 0 when it uses cells (see
        :meth:`Scene.with_numerics`)."""
        return self._native.neighbour_skin

    def largest_overlap(self) -> tuple[float, int, int]:
        """Largest overlap of any two grains now, in σ, and the pair (i, j); an O(n) check."""
        return self._native.largest_overlap()

    def largest_plate_overlap(self) -> float | None:
        """Largest depth of a grain below the plate now, in σ (≤ 0 when all are above it;
        None without a plate)."""
        return self._native.largest_plate_overlap()

    def time_after_cycles(self, cycles: float) -> float:
        """Absolute time (√(σ/g)) at which ``cycles`` more drive cycles will have elapsed."""
        return self._native.time_after_cycles(float(cycles))

    def snapshot(self) -> Snapshot:
        """A self-contained copy of the state now; taking it changes nothing in the run."""
        return Snapshot._from_native(self._native.snapshot(), self._scene_text())

    def _scene_text(self) -> str:
        if self._scene_json is None:
            self._scene_json = self._scene.to_json()
        return self._scene_json

    # ----------------------------------------------------------------------------- checkpoints

    @property
    def observers(self) -> dict[str, Any]:
        """The running averages that travel with this run's checkpoints, by name: the
        :mod:`granular.observables` accumulators that :meth:`load` restored (empty for a run
        started here, or loaded from a checkpoint saved without any), and that :meth:`save`
        stores again unless told otherwise. A plain dict: put accumulators in it, or take
        them out, to change what the next save keeps.

            >>> sim = gr.Simulation.load("run.ckpt")
            >>> slabs = sim.observers["slabs"]       # the averages so far
            >>> sim.sample(slabs, cycles=100, phases=[(k + 0.5) / 8 for k in range(8)])
            >>> sim.save("run.ckpt")                 # the run and its averages, further on
        """
        return self._observers

    def save(self, path: str | os.PathLike, observe: Mapping[str, Any] | None = None) -> None:
        """Writes a checkpoint to ``path``: everything the run needs to go on (grains as the
        engine holds them, events, counters, diagnostics, random numbers, schedule position,
        the collision record, and the scene it started from), so that :meth:`load` continues
        it exactly as if it had never stopped, bit for bit. Saving changes nothing in the run.

        ``observe`` is a dict of running averages by name, :mod:`granular.observables`
        accumulators (SlabFields, HorizontalFields, VelocityHistogram, PairCorrelation,
        CollisionRates), stored whole in the same file: :meth:`load` gives them back as
        :attr:`observers`, each holding exactly the sums it held here, so that averages
        sampled across the stop equal those of a run that never stopped. By default the
        accumulators in :attr:`observers` are stored; ``observe={}`` stores none. Names
        are strings, and an accumulator is stored under one name only (two names would come
        back as two independent copies).

        The file is written whole or not at all (a temporary file beside it, renamed into
        place); a bad ``observe`` raises :class:`granular.SceneError` before anything is
        written. Raises :class:`granular.CheckpointError` (an ``OSError``) naming the path and
        the reason when it cannot be written.
        """
        from . import observables

        observers = self._observers if observe is None else observe
        if not isinstance(observers, Mapping):
            raise _granular.SceneError(f"invalid observe = {observe!r}: must be a dict of accumulators by name")
        entries, names = {}, {}
        for name, accumulator in observers.items():
            if not isinstance(name, str):
                raise _granular.SceneError(f"invalid observe name {name!r}: must be a string")
            if not isinstance(accumulator, observables._Saved):
                raise _granular.SceneError(
                    f"invalid observe[{name!r}] = {accumulator!r}: must be an accumulator of granular.observables "
                    f"({', '.join(observables.KINDS)})")
            if id(accumulator) in names:
                raise _granular.SceneError(f"invalid observe[{name!r}]: the same accumulator is "
                                           f"observe[{names[id(accumulator)]!r}]; store it under one name")
            names[id(accumulator)] = name
            entries[name] = observables._to_entry(accumulator)
        # The engine's scene follows the schedule (its drive changes); the scene the run
        # started from is stored beside it only where the two differ.
        started = None if self._scene.native == self._native.scene() else self._scene_text()
        note = json.dumps({"format": NOTE_FORMAT, "scene": started, "parameters": self._scene.parameters,
                           "observers": entries})
        _granular.save_checkpoint(self._native, path, note)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Simulation":
        """The simulation saved at ``path`` by :meth:`save`, ready to run on: it gives
        exactly what the saved run would have given, and its :attr:`observers` hold the
        running averages saved with it. A checkpoint written by the Rust engine itself loads
        too (its :attr:`scene` is then the engine's, with the drive as the schedule has left
        it, and it has no observers).

        Raises :class:`granular.CheckpointError` (an ``OSError``) naming the path and what is
        wrong: missing, empty, truncated, corrupted, of another format version, or not a
        checkpoint at all; or a stored running average that cannot be read back, named with
        the reason.
        """
        native, note = _granular.load_checkpoint(path)
        where = f"checkpoint {os.fspath(path)}"
        saved = _saved_state(note, where)
        started = saved.get("scene")
        scene_native = _started_scene(started, native, where) if started else native.scene()
        parameters = saved.get("parameters")
        if parameters is not None and not isinstance(parameters, dict):
            raise _granular.CheckpointError(f"{where}: its note's scene parameters are "
                                            f"{type(parameters).__name__}, not a dict of preset arguments")
        sim = cls.__new__(cls)
        sim._native = native
        sim._scene = Scene(scene_native, parameters)
        sim._scene_json = started
        sim._observers = _observers(saved.get("observers", {}), where)
        return sim

    def __repr__(self) -> str:
        cycles = "" if self.cycles is None else f", cycles={self.cycles:.6g}"
        return f"Simulation(n={self.n}, time={self.time:.6g}{cycles}, events={self.counters['events']})"


def _started_scene(text: Any, native: Any, where: str) -> Any:
    """The scene a note says the run started from, as a native scene; a CheckpointError if it
    cannot be read or does not hold the saved state's grains."""
    try:
        if not isinstance(text, str):
            raise TypeError(f"it is {type(text).__name__}, not a scene's JSON text")
        scene = _granular.Scene.from_json(text)
    except (_granular.SceneError, TypeError, ValueError, RecursionError) as error:
        raise _granular.CheckpointError(f"{where}: the scene in its note cannot be read: {error}") from None
    # A schedule changes the drive and the materials on the way, never the grains or the box.
    held, noted = json.loads(native.scene().to_json()), json.loads(text)
    for part in ("container", "gravity", "species"):
        if held[part] != noted[part]:
            raise _granular.CheckpointError(f"{where}: the scene in its note has another {part} than its state "
                                            "(the note is not this run's)")
    if scene.n != native.n:
        raise _granular.CheckpointError(f"{where}: the scene in its note has {scene.n} grains, its state "
                                        f"{native.n}: the note is not this run's")
    return scene


def _saved_state(note: str, where: str) -> dict:
    """What :meth:`Simulation.save` stores beside the engine's state, as a dict: nothing for a
    checkpoint written without it (or with another front end's note). The note is JSON: its
    format 1 (no ``format`` key) holds the scene and its parameters, format 2 adds the running
    averages, ``observers``; a later format, which may hold what this version cannot restore,
    is refused rather than half read."""
    try:
        saved = json.loads(note) if note else {}
    except (ValueError, RecursionError):
        return {}
    if not isinstance(saved, dict):
        return {}
    version = saved.get("format", 1)
    if isinstance(version, bool) or not isinstance(version, int) or not 1 <= version <= NOTE_FORMAT:
        raise _granular.CheckpointError(
            f"{where}: its note is of format {version!r}, which this version of granular cannot read "
            f"(it reads formats 1 to {NOTE_FORMAT})")
    return saved


def _observers(entries: Any, where: str) -> dict[str, Any]:
    """The running averages a note stores, by name; a CheckpointError names the first that
    cannot be read back and why."""
    from . import observables

    if not isinstance(entries, dict):
        raise _granular.CheckpointError(f"{where}: its running averages are {type(entries).__name__}, "
                                        "not a dict of accumulators by name")
    observers = {}
    for name, entry in entries.items():
        try:
            observers[name] = observables._from_entry(entry)
        except (ValueError, TypeError) as error:
            raise _granular.CheckpointError(
                f"{where}: running average {name!r} cannot be read back: {error}") from None
    return observers


def duration(caller: str, time: Any, cycles: Any, events: Any) -> tuple[str, float | int]:
    """The one duration of ``time``, ``cycles`` and ``events`` that is given, as (name, value):
    a finite float >= 0 for time and cycles, an int >= 0 for events; a ValueError naming
    ``caller`` or the argument otherwise."""
    given = {k: v for k, v in (("time", time), ("cycles", cycles), ("events", events)) if v is not None}
    if len(given) != 1:
        got = ", ".join(f"{k}={v!r}" for k, v in given.items()) or "none of them"
        raise ValueError(f"{caller}() takes exactly one of time=, cycles= or events=; got {got}")
    (name, value), = given.items()
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"invalid {name} = {value!r}: must be a number")
    if name == "events":
        if not isinstance(value, numbers.Integral) or not 0 <= value < 2**64:
            raise ValueError(f"invalid events = {value!r}: must be an integer from 0 to 2**64 - 1")
        return name, int(value)
    value = float(value)
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"invalid {name} = {value!r}: must be a finite number >= 0")
    return name, value


def _index(name: str, value: Any) -> int:
    return integer(name, value, 0, 2**32 - 1)


def _progress_bar(progress: Any, total: float, unit: str):
    """(bar, whether this run opened it and so closes it)."""
    if hasattr(progress, "update"):
        return progress, False
    if not progress:
        return None, False
    from tqdm.auto import tqdm

    fmt = None
    if unit != "events":
        fmt = "{l_bar}{bar}| {n:.3g}/{total:.3g} " + unit + " [{elapsed}<{remaining}]"
    bar = tqdm(total=total, unit=unit, bar_format=fmt, unit_scale=(unit == "events"), dynamic_ncols=True)
    return bar, True

