"""Command-line interface: ``granular <command>`` or ``python -m granular <command>``.

Commands:
  run             run a scene file; writes a Parquet dataset of snapshots and a summary.
  scene-template  print a scene file (TOML) to start from.
  demo            a small vibrated layer, run for a few cycles; writes a side view and a snapshot.

Errors in what the user gave (a missing or bad file, a bad parameter) print one line and
exit with status 2; a run that cannot go on exits with status 1.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time as _time
from collections.abc import Sequence
from pathlib import Path

from ._files import WriteError, atomic_file
from ._granular import RunError


class _Failure(Exception):
    """A one-line message for the user; the command exits with status 2."""


def _one_line(message: str) -> str:
    """A multi-line message (e.g. a TOML parse error with its source excerpt) as one line."""
    lines = [line.strip() for line in str(message).splitlines()]
    kept = [line for line in lines if line and not re.match(r"^(\d+\s*)?\|", line)]
    if not kept:
        return ""
    return kept[0] + ("" if len(kept) == 1 else ": " + "; ".join(kept[1:]))


def _add_demo(subparsers: argparse._SubParsersAction) -> None:
    from . import demo

    p = subparsers.add_parser(
        "demo",
        help="run a small vibrated layer and write a side view (PNG) and a snapshot (Parquet)",
        description=(
            "Run a small frictional layer (40σ × 6σ, 4 grains deep, Γ = 3, f* = 0.3) on a shaken "
            "plate for a few drive cycles, print event counts, speed, energy and the largest "
            "overlap, and write DIR/side_view.png and DIR/snapshot.parquet. "
            "Units: σ = m = g = 1."
        ),
    )
    p.add_argument("--out", metavar="DIR", default="out",
                   help="folder for side_view.png and snapshot.parquet (default: %(default)s)")
    p.add_argument("--cycles", type=float, default=demo.CYCLES, help="drive cycles to run (default: %(default)g)")
    p.add_argument("--gamma", type=float, default=demo.LAYER["gamma"], help="Γ = A(2πf)²/g (default: %(default)g)")
    p.add_argument("--f-star", dest="f_star", type=float, default=demo.LAYER["f_star"],
                   help="f* = f·√(H/g) (default: %(default)g)")
    p.add_argument("--seed", type=int, default=demo.LAYER["seed"],
                   help="random seed of the initial state (default: %(default)s)")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="hide the progress bar")
    p.set_defaults(handler=_run_demo)


def _run_demo(args: argparse.Namespace) -> int:
    from . import demo

    demo.main(out=args.out, cycles=args.cycles, gamma=args.gamma, f_star=args.f_star, seed=args.seed,
              progress=args.progress)
    return 0


RUN_EXAMPLE = """\
examples:
  granular scene-template --preset vibrated_layer > scene.toml
  granular run scene.toml --cycles 20 --out run1
  python -c "import granular as gr; print(gr.read_dataset('run1').snapshots[-1])"
  granular run scene.toml --cycles 20 --slabs 0.5 --phase-bins 8 --out run2
  python -c "import granular as gr; print(gr.read_dataset('run2').series['slab_fields'])"
"""

TEMPLATE_EXAMPLE = """\
examples:
  granular scene-template > scene.toml
  granular run scene.toml --cycles 20 --out run1
  granular scene-template --preset vibrated_layer --lx 40 --depth 4 --gamma 3.5 > layer.toml
  granular scene-template --preset elastic_gas --n 2000 --packing-fraction 0.2 > gas.toml
"""

#: Arguments of the scene templates (small enough to run in seconds).
TEMPLATES = {
    "vibrated_layer": {"lx": 20.0, "ly": 6.0, "depth": 3.0, "gamma": 3.0, "f_star": 0.3},
    "elastic_gas": {"n": 500, "packing_fraction": 0.3},
}

#: Most snapshots one run may write.
MAX_SNAPSHOTS = 100_000


def _add_run(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "run",
        help="run a scene file and write its snapshots as a Parquet dataset",
        description=(
            "Load a scene file (TOML, as 'granular scene-template' or Scene.to_toml write it),\n"
            "run it for --cycles drive cycles or for --time, and write into DIR:\n"
            "  snapshots/snapshot-NNNNN.parquet  the state at the start and every --snapshot-every\n"
            "  series/observables/               time, cycles, event counts and energies at each snapshot\n"
            "  series/slab_fields/               with --slabs: fields by height above the plate between\n"
            "                                    snapshots, strobed in the engine at the drive phases\n"
            "  summary.json                      events, collisions, events/s, energy, time, cycles\n"
            "then print a summary. Read the dataset with granular.read_dataset(DIR).\n"
            "Units: σ = m = g = 1, times in √(σ/g), energies in m g σ."
        ),
        epilog=RUN_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scene", metavar="SCENE.toml", help="the scene file")
    length = p.add_mutually_exclusive_group(required=True)
    length.add_argument("--cycles", type=float, metavar="N", help="drive cycles to run (scenes with a plate)")
    length.add_argument("--time", type=float, metavar="T", help="time to run, in √(σ/g) (any scene)")
    p.add_argument("--out", metavar="DIR", required=True, help="folder for the dataset; must not hold one already")
    p.add_argument("--snapshot-every", dest="snapshot_every", type=float, metavar="K",
                   help="a snapshot every K cycles (with --cycles) or K time units (with --time); "
                        "default: a tenth of the run, so 11 snapshots with the first")
    p.add_argument("--seed", type=int,
                   help="replace the scene's seed (its random numbers during the run); the grains "
                        "start where the scene file puts them")
    p.add_argument("--slabs", type=float, metavar="DZ",
                   help="also measure volume fraction, mean velocity and temperatures in slabs DZ σ thick by "
                        "height above the plate, in --phase-bins bins of the drive phase, sampled at each "
                        "bin's centre every cycle, and write them for each stretch between two snapshots "
                        "(scenes with a plate)")
    p.add_argument("--phase-bins", dest="phase_bins", type=int, default=8, metavar="P",
                   help="phase bins of --slabs (default: 8; 1 samples at phase 0.5 only)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary; errors still print")
    p.set_defaults(handler=_run_scene)


def _read_scene(path: Path):
    from .scene import Scene

    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise _Failure(f"cannot read scene file {path}: {error.strerror or error}") from None
    except UnicodeDecodeError:
        raise _Failure(f"cannot read scene file {path}: not UTF-8 text") from None
    try:
        return Scene.from_toml(text)
    except ValueError as error:
        raise _Failure(f"{path}: {_one_line(error)}") from None


def _with_seed(scene, seed: int):
    from .scene import Scene

    if not 0 <= seed < 2**64:
        raise _Failure(f"invalid --seed = {seed}: must be an integer in [0, 2^64)")
    data = json.loads(scene.to_json())
    data["seed"] = seed
    return Scene.from_json(json.dumps(data))


def _stops(total: float, every: float) -> list[float]:
    """Where the run stops for a snapshot, in its unit: every ``every`` and at ``total``."""
    if total == 0:
        return []
    count = max(1, math.ceil(total / every - 1e-9))
    if count > MAX_SNAPSHOTS:
        raise _Failure(f"--snapshot-every {every:g} gives {count:,} snapshots; at most {MAX_SNAPSHOTS:,}")
    return [min(total, k * every) for k in range(1, count)] + [total]


def _observables(sim) -> dict:
    counters = sim.counters
    translational, rotational = sim.kinetic_energy()
    return {
        "time": sim.time,
        "cycles": math.nan if sim.cycles is None else sim.cycles,
        "events": counters["events"],
        "pair_collisions": counters["pair_collisions"],
        "plate_collisions": counters["plate_collisions"],
        "wall_collisions": counters["wall_collisions"],
        "kinetic_translational": translational,
        "kinetic_rotational": rotational,
        "potential": sim.potential_energy(),
    }


def _summary(path: Path, sim, unit: str, total: float, seconds: float, snapshots: int, completed: bool,
             series: list[str]) -> dict:
    from . import __version__

    counters = sim.counters
    observables = _observables(sim)
    energy = {k: observables[k] for k in ("kinetic_translational", "kinetic_rotational", "potential")}
    energy["total"] = sum(energy.values())
    return {
        "granular": __version__,
        "scene": str(path),
        "n": sim.n,
        "seed": sim.scene.seed,
        "requested": {unit: total},
        "completed": completed,
        "time": sim.time,
        "cycles": sim.cycles,
        "events": counters["events"],
        "collisions": counters["pair_collisions"] + counters["plate_collisions"] + counters["wall_collisions"],
        "counters": counters,
        "run_seconds": seconds,
        "events_per_second": counters["events"] / seconds if seconds > 0 else None,
        "energy": energy,
        "diagnostics": sim.diagnostics,
        "snapshots": snapshots,
        "series": series,
    }


def _write_summary(out: Path, summary: dict) -> Path:
    path = out / "summary.json"
    with atomic_file(path) as handle:
        json.dump(summary, handle, indent=2)
        handle.write("\n")
    return path


def _print_summary(summary: dict, out: Path) -> None:
    n, c = summary["n"], summary["counters"]
    span = f"{summary['cycles']:.4g} cycles, t = {summary['time']:.4g}" if summary["cycles"] is not None \
        else f"t = {summary['time']:.4g}"
    rate = summary["events_per_second"]
    print(f"ran {n} grains for {span} √(σ/g) in {summary['run_seconds']:.2f} s: "
          f"{summary['events']:,} events" + ("" if rate is None else f" ({rate:,.0f} per second)"))
    print(f"  collisions: {c['pair_collisions']:,} grain–grain, {c['plate_collisions']:,} plate, "
          f"{c['wall_collisions']:,} wall; {c['protected_collisions']:,} made elastic by collapse protection")
    e = summary["energy"]
    print(f"  energy per grain (m g σ): kinetic {e['kinetic_translational'] / n:.4g} translational + "
          f"{e['kinetic_rotational'] / n:.4g} rotational, potential {e['potential'] / n:.4g}")
    series = ", ".join(str(out / "series" / name) for name in summary["series"])
    print(f"wrote {summary['snapshots']} snapshots to {out / 'snapshots'}, the series {series}, "
          f"and {out / 'summary.json'}")


def _slab_fields(sim, dz: float, phase_bins: int):
    """Slab fields of thickness ``dz`` by height above the plate, up to the top of the box."""
    from .observables import SlabFields

    return SlabFields(dz=dz, z_max=sim.snapshot().box_size[2], phase_bins=phase_bins)


def _slab_rows(slabs, snapshot: int, cycles_start: float, cycles_end: float):
    """The slab fields of one stretch as rows of the series, led by the stretch: the index of
    the snapshot that ends it and the cycles at its two ends."""
    import pyarrow as pa

    table = slabs.to_table()
    rows = table.num_rows
    stretch = pa.table({"snapshot": pa.array([snapshot] * rows, pa.int64()),
                        "cycles_start": pa.array([cycles_start] * rows, pa.float64()),
                        "cycles_end": pa.array([cycles_end] * rows, pa.float64())})
    for name in table.column_names:
        stretch = stretch.append_column(name, table.column(name))
    return stretch


def _run_scene(args: argparse.Namespace) -> int:
    from .dataset import DatasetWriter
    from .simulation import Simulation

    path = Path(args.scene)
    scene = _read_scene(path)
    if args.seed is not None:
        scene = _with_seed(scene, args.seed)
    unit, total = ("cycles", args.cycles) if args.cycles is not None else ("time", args.time)
    if unit == "cycles" and not scene.has_plate:
        raise _Failure(f"{path}: the scene has no plate, so no drive cycles; give --time instead")
    if not (math.isfinite(total) and total >= 0):
        raise _Failure(f"invalid --{unit} = {total:g}: must be a finite number >= 0")
    every = args.snapshot_every if args.snapshot_every is not None else total / 10
    if total > 0 and not (math.isfinite(every) and every > 0):
        raise _Failure(f"invalid --snapshot-every = {every:g}: must be a finite number > 0")
    stops = _stops(total, every)
    if args.slabs is not None:
        if not scene.has_plate:
            raise _Failure(f"{path}: --slabs samples at drive phases, and the scene has no plate")
        if not (math.isfinite(args.slabs) and args.slabs > 0):
            raise _Failure(f"invalid --slabs = {args.slabs:g}: must be a slab thickness in σ > 0")
        if args.phase_bins < 1:
            raise _Failure(f"invalid --phase-bins = {args.phase_bins}: must be an integer >= 1")
    series = ["observables"] + ([] if args.slabs is None or not stops else ["slab_fields"])

    sim = Simulation(scene)
    out = Path(args.out)
    try:
        writer = DatasetWriter(out)
    except FileExistsError:
        raise _Failure(f"{out} already holds a dataset; give another --out or remove it") from None
    bar = None
    if not args.quiet:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, unit=unit, disable=None, dynamic_ncols=True,
                   bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} " + unit + " [{elapsed}<{remaining}]")
    progress = bar
    start_time, start_cycles = sim.time, sim.cycles
    seconds, snapshots, completed = 0.0, 0, False
    try:
        with writer:
            writer.add_snapshot(sim.snapshot())
            writer.add_series("observables", _observables(sim))
            snapshots = 1
            for stop in stops:
                start = _time.perf_counter()
                # Cycles are counted through any scheduled change of frequency, as run() counts them.
                done = sim.time - start_time if unit == "time" else sim.cycles - start_cycles
                left = {unit: max(0.0, stop - done)}
                if args.slabs is None:
                    sim.run(**left, progress=progress)
                else:
                    slabs = _slab_fields(sim, args.slabs, args.phase_bins)
                    cycles_start = sim.cycles
                    sim.sample(slabs, **left, progress=progress,
                               phases=[(k + 0.5) / args.phase_bins for k in range(args.phase_bins)])
                    writer.add_series("slab_fields", _slab_rows(slabs, snapshots, cycles_start, sim.cycles))
                seconds += _time.perf_counter() - start
                writer.add_snapshot(sim.snapshot())
                writer.add_series("observables", _observables(sim))
                snapshots += 1
        completed = True
    finally:
        if bar is not None:
            bar.close()
        summary = _summary(path, sim, unit, total, seconds, snapshots, completed, series)
        try:
            _write_summary(out, summary)
        except OSError:
            if completed:  # else the run's own error is the one to report
                raise
    if not args.quiet:
        _print_summary(summary, out)
    return 0


def _add_template(subparsers: argparse._SubParsersAction) -> None:
    layer, gas = TEMPLATES["vibrated_layer"], TEMPLATES["elastic_gas"]
    p = subparsers.add_parser(
        "scene-template",
        help="print a scene file (TOML) to start from",
        description=(
            "Print a scene file (TOML) built from a preset, with comments on every field, to edit\n"
            "and run with 'granular run'. The vibrated layer's default is small (20σ × 6σ, 3 grains\n"
            "deep, 360 grains) so that it runs in seconds. Units: σ = m = g = 1."
        ),
        epilog=TEMPLATE_EXAMPLE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--preset", choices=list(TEMPLATES), default="vibrated_layer",
                   help="the kind of scene (default: vibrated_layer)")
    p.add_argument("--seed", type=int, default=1, help="seed of the initial state (default: 1)")
    group = p.add_argument_group("vibrated_layer options")
    group.add_argument("--lx", type=float, help=f"horizontal period along x, in σ (default: {layer['lx']:g})")
    group.add_argument("--ly", type=float, help=f"horizontal period along y, in σ (default: {layer['ly']:g})")
    group.add_argument("--depth", type=float, help=f"layer depth N in grains (default: {layer['depth']:g})")
    group.add_argument("--gamma", type=float, help=f"Γ = A(2πf)²/g (default: {layer['gamma']:g})")
    group.add_argument("--f-star", dest="f_star", type=float,
                       help=f"f* = f·√(H/g), H = Nσ (default: {layer['f_star']:g})")
    group = p.add_argument_group("elastic_gas options")
    group.add_argument("--n", type=int, help=f"number of grains (default: {gas['n']})")
    group.add_argument("--packing-fraction", dest="packing_fraction", type=float,
                       help=f"volume fraction φ (default: {gas['packing_fraction']:g})")
    p.set_defaults(handler=_print_template)


_FIELDS = """\
# Units: grain diameter σ = 1, grain mass m = 1, gravity g = 1: lengths in σ, velocities in
# √(gσ), times in √(σ/g), frequencies in 1/√(σ/g) (granular.units converts from SI).
#
# gravity           acceleration along −z, in g (0 for a gas)
# seed              seed of the scene's random numbers
# [container]       size = [Lx, Ly, Lz] in σ; x, y = "periodic" or "walls"; z: kind = "periodic",
#                   or kind = "plate" (the shaken bottom; lid = its height in σ, optional)
# [drive]           plate height A·sin(2πft): amplitude A in σ, frequency f (scenes with a plate)
# [[species]]       diameter (σ), mass (m), inertia_factor K = 4I/(mσ²) (0.4: uniform sphere)
# [grain_grain]     restitution e0, friction μ (0: smooth grains), beta0 β0; law: kind =
# [grain_wall]      "velocity_dependent" (e(v_n) → 1 as v_n → 0, crossover_velocity in √(gσ)) or "constant"
# [collapse]        contact_time t_c in √(σ/g): a collision within t_c of a grain's previous one is elastic
# [grains]          species index, positions (σ) and velocities (√(gσ)) of every grain; for another
#                   box or number of grains, make a new template (granular scene-template --help)
"""


def _print_template(args: argparse.Namespace) -> int:
    from .scene import Scene

    preset = args.preset
    for other, options in TEMPLATES.items():
        if other != preset:
            for name in options:
                if getattr(args, name) is not None:
                    flag = "--" + name.replace("_", "-")
                    raise _Failure(f"{flag} is an option of --preset {other}, not of --preset {preset}")
    arguments = {k: v if getattr(args, k) is None else getattr(args, k) for k, v in TEMPLATES[preset].items()}
    arguments["seed"] = args.seed
    scene = getattr(Scene, preset)(**arguments)
    given = ", ".join(f"{k} = {v:g}" for k, v in arguments.items())
    header = [f"# A granular scene: preset {preset} ({given}), {scene.n} grains.",
              "# Run it: granular run scene.toml " + ("--cycles 20" if scene.has_plate else "--time 10")
              + " --out run1", "#"]
    if scene.has_plate:
        header.append(f"# Its drive: Γ = A(2πf)²/g = {scene.gamma:.6g} and f* = f·√(H/g) = {scene.f_star:.6g} "
                      f"for H = {scene.depth:g}σ, from A = {scene.amplitude:.6g}σ and f = {scene.frequency:.6g}.")
        header.append("#")
    sys.stdout.write("\n".join(header) + "\n" + _FIELDS + "\n" + scene.to_toml())
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser, one subcommand per task."""
    parser = argparse.ArgumentParser(
        prog="granular",
        description=(
            "Event-driven simulation of frictional, inelastic hard spheres "
            "(units: grain diameter σ = 1, mass m = 1, gravity g = 1)."
        ),
        epilog="Run 'granular COMMAND --help' for the options of one command.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"granular {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_run(subparsers)
    _add_template(subparsers)
    _add_demo(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``granular`` command; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "handler", None) is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return args.handler(args)
    except (_Failure, ValueError) as error:  # bad input: a message, not a traceback
        print(f"granular: error: {_one_line(error)}", file=sys.stderr)
        return 2
    except OSError as error:  # a file or folder that cannot be read or written
        if isinstance(error, WriteError) or not error.filename or not error.strerror:
            message = str(error)
        else:
            message = f"{error.filename}: {error.strerror}"
        print(f"granular: error: {_one_line(message)}", file=sys.stderr)
        return 2
    except RunError as error:
        print(f"granular: run failed: {_one_line(error)}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("granular: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
