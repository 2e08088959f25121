"""Command-line interface: ``granular <command>`` or ``python -m granular <command>``.

Commands:
  demo   a small vibrated layer, run for a few cycles; writes a side view and a snapshot.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence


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
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--out", metavar="DIR", default="out", help="folder for side_view.png and snapshot.parquet")
    p.add_argument("--cycles", type=float, default=demo.CYCLES, help="drive cycles to run")
    p.add_argument("--gamma", type=float, default=demo.LAYER["gamma"], help="Γ = A(2πf)²/g")
    p.add_argument("--f-star", dest="f_star", type=float, default=demo.LAYER["f_star"], help="f* = f·√(H/g)")
    p.add_argument("--seed", type=int, default=demo.LAYER["seed"], help="random seed of the initial state")
    p.add_argument("--no-progress", dest="progress", action="store_false", help="hide the progress bar")
    p.set_defaults(handler=_run_demo)


def _run_demo(args: argparse.Namespace) -> int:
    from . import demo

    demo.main(out=args.out, cycles=args.cycles, gamma=args.gamma, f_star=args.f_star, seed=args.seed,
              progress=args.progress)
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
    except ValueError as error:  # bad parameters: a message, not a traceback
        print(f"granular: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("granular: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
