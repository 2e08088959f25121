"""Replicas: several simulations run side by side, in parallel, in one call.

The engine advances each simulation on its own thread of its pool (as many threads as
cores, or ``RAYON_NUM_THREADS``), without the GIL; one trajectory stays sequential, so each
replica follows bit for bit the trajectory it follows when run alone. Use it for independent
seeds of one scene (better statistics) or for parameter points (:func:`granular.sweep`).

Units: σ = 1, m = 1, g = 1 (times in √(σ/g)).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from . import _granular
from .simulation import CHUNK_EVENTS, UNITS, Simulation, _progress_bar, duration

__all__ = ["run_replicas"]

#: Largest event budget the engine takes: "no limit".
NO_LIMIT = 2**64 - 1


def run_replicas(
    simulations: Sequence[Simulation],
    time: float | None = None,
    *,
    cycles: float | None = None,
    events: int | None = None,
    progress: Any = False,
) -> None:
    """Runs every simulation in ``simulations`` for exactly one of: ``time`` (in √(σ/g)),
    ``cycles`` (drive periods; each needs a plate) or ``events`` (events of any kind), each
    counted from its own now, all at once in parallel. Each ends exactly where
    ``sim.run(...)`` with the same argument would have left it, bit for bit.

        >>> sims = [gr.Simulation(gr.Scene.heated_gas(n=4000, seed=s)) for s in range(8)]
        >>> gr.run_replicas(sims, time=10.0, progress=True)

    ``progress=True`` shows a tqdm bar in that unit, summed over the replicas; an open tqdm
    bar (anything with an ``update`` method) is advanced instead and left open. Ctrl-C
    raises KeyboardInterrupt within one chunk of events and leaves every simulation usable,
    each at the event it had reached. A replica whose run fails (grains jammed: a
    :class:`granular.RunError`) stops there while the others run to the end; then the first
    failure is raised, naming its index. Bad arguments (not one duration, a bad value, an
    item that is not a :class:`Simulation` or appears twice, ``cycles`` for a replica
    without a plate) raise ``ValueError`` naming the argument before anything runs.
    """
    name, value = duration("run_replicas", time, cycles, events)
    if isinstance(simulations, (str, bytes)) or not isinstance(simulations, Sequence):
        raise ValueError(f"invalid simulations = {simulations!r}: must be a list of granular.Simulation")
    seen: dict[int, int] = {}
    for k, sim in enumerate(simulations):
        if not isinstance(sim, Simulation):
            raise ValueError(f"invalid simulations[{k}] = {sim!r}: must be a granular.Simulation")
        if id(sim) in seen:
            raise ValueError(f"invalid simulations[{k}] = {sim!r}: it is simulations[{seen[id(sim)]}] too; "
                             "each simulation runs once per call (make independent ones for replicas)")
        seen[id(sim)] = k
        if name == "cycles" and not sim.scene.has_plate:
            raise ValueError(f"invalid cycles = {value!r}: simulations[{k}] has no driven plate; "
                             "give time= or events= instead")
    failures = advance(list(simulations), name, value, progress)
    for k, failure in enumerate(failures):
        if failure is not None:
            others = sum(f is not None for f in failures) - 1
            also = f" ({others} other replicas failed too)" if others else ""
            raise type(failure)(f"simulations[{k}]: {failure}{also}") from failure


def advance(simulations: list[Simulation], name: str, value: float | int, progress: Any) -> list:
    """Runs ``simulations`` for ``value`` of the duration ``name`` (checked by the caller) in
    parallel; returns, for each, None or the exception that stopped it (its run or, for
    ``cycles``, a missing plate)."""
    failures: list = [None] * len(simulations)
    # Each replica's end: an absolute time, or its cycles in all, which the engine counts
    # through any scheduled change of frequency on the way.
    natives, ends, budgets, running = [], [], [], []
    for k, sim in enumerate(simulations):
        native = sim._native
        try:
            if name == "events":
                ends.append(math.inf)
            elif name == "time":
                ends.append(native.time + value)
            else:
                native.time_after_cycles(value)
                ends.append(native.cycles + value)
        except _granular.SceneError as error:
            failures[k] = error
            continue
        budgets.append(value if name == "events" else NO_LIMIT)
        natives.append(native)
        running.append(k)
    if not natives:
        return failures

    start_time = [n.time for n in natives]
    start_events = [n.counters["events"] for n in natives]
    start_cycles = [n.cycles for n in natives]
    bar, own_bar = _progress_bar(progress, value * len(natives), UNITS[name])
    shown = 0.0

    def report(times: list[float], events: list[int], cycles: list[float | None]) -> None:
        nonlocal shown
        if name == "events":
            now = sum(e - e0 for e, e0 in zip(events, start_events))
        elif name == "time":
            now = sum(t - t0 for t, t0 in zip(times, start_time))
        else:
            now = sum(c - c0 for c, c0 in zip(cycles, start_cycles))
        bar.update(now - shown)
        shown = now

    # Each replica's chunk is a single run's: the engine tells jammed grains by events counted
    # within one call, so smaller chunks would hide what a single run reports.
    try:
        outcomes = _granular.advance_replicas(natives, **{"cycles" if name == "cycles" else "until": ends},
                                              max_events=budgets, chunk_events=CHUNK_EVENTS,
                                              progress=None if bar is None else report)
    finally:
        if own_bar:
            bar.close()
    for k, outcome in zip(running, outcomes):
        if isinstance(outcome, BaseException):
            failures[k] = outcome
    return failures
