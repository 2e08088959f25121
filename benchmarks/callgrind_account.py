"""Where the time goes per event, in instructions counted by valgrind's callgrind.

Instruction counts do not depend on what else the machine is doing, so these figures repeat
where timings do not. Each scene is run twice under callgrind by the ``rate`` example (Rust
alone): once with only its warm-up, once with the warm-up and EVENTS more events; the
difference, divided by EVENTS, is the cost of an event in the equilibrated run, split by the
functions the engine spends it in.

    python benchmarks/callgrind_account.py [--events 200000] [--scenes B1,B1-dense,B1-dense-cells,B2,B3]
                                           [--python-layer 1000000]

``--python-layer EVENTS`` also runs B1 for EVENTS events by ``sim.run(events=...)`` from Python
and by the Rust example, both after the same warm-up (the same trajectory), and prints what the
Python layer adds per event.

Needs valgrind (``apt install valgrind``) and cargo; takes a few minutes per scene.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import granular as gr

ROOT = Path(__file__).resolve().parent.parent

SCENES = {
    "B1": ("elastic gas, N = 10 976, φ = 0.30", lambda: gr.Scene.elastic_gas(10976, 0.30, seed=1)),
    "B1-dense": ("elastic gas, N = 10 976, φ = 0.45 (neighbour lists, the default there)",
                 lambda: gr.Scene.elastic_gas(10976, 0.45, seed=1)),
    "B1-dense-cells": ("elastic gas, N = 10 976, φ = 0.45, on cells",
                       lambda: gr.Scene.elastic_gas(10976, 0.45, seed=1).with_numerics(neighbour_skin=0)),
    "B2": ("heated gas e = 0.5, N = 16 000, φ = 0.0429",
           lambda: gr.Scene.heated_gas(16000, 0.0429, 0.5, seed=1)),
    "B3": ("quasi-2d layer, N ≈ 8 900, Γ = 3, f* = 0.3", lambda: gr.Scene.vibrated_layer()),
}

# (row, pattern of the function whose inclusive count it takes).
FUNCTIONS = {
    "predict": r"engine\.rs:granular_core::engine::Engine<_,_>::predict \[",
    # On neighbour lists `predict` hands over to it, and a list rebuild calls it directly.
    "listed": r"engine\.rs:granular_core::engine::Engine<_,_>::predict_listed \[",
    "schedule": r"EventQueue(<T>)?::schedule \[",
    "open": r"EventQueue(<T>)?::open_current \[",
    "plate": r"PlateMotion::first_contact \[",
    "sort": r"sort_in_memory \[",
}
# Self counts of code inlined into a caller, as (file:function) rows: taking the next event from
# the queue is inlined into the event loop.
SELF = {
    "peek": r"queue\.rs:granular_core::engine::Engine<_,_>::run_events$",
}
# Rows every run has: a pattern that matches nothing no longer names the engine's functions,
# and the account would put their instructions in the wrong row.
REQUIRED = ("schedule", "open", "peek")
SOURCE = ROOT / "crates" / "granular-core" / "src"
ENGINE, CELLS = SOURCE / "engine.rs", SOURCE / "cells.rs"


def body(lines: list[str], start: int) -> range:
    """Line numbers (from 1) of the function whose signature is at index `start`."""
    indent = len(lines[start]) - len(lines[start].lstrip())
    end = next(k for k in range(start + 1, len(lines))
               if lines[k].startswith(" " * indent + "}") and len(lines[k].strip()) == 1)
    return range(start + 1, end + 2)


def prediction_lines() -> dict[Path, set[int]]:
    """Lines that predict a grain's events other than pair contacts: the body of
    `Engine::predict` outside its neighbour loops, the flight-time helpers it calls and the cell
    geometry it reads (cells.rs). The neighbour loops and the pair test are what is left of the
    prediction once these, the queue and the plate solver are taken out; library code inlined
    into the prediction (vector arithmetic, indexing) is counted with them."""
    chosen: dict[Path, set[int]] = {ENGINE: set(), CELLS: set()}
    lines = ENGINE.read_text().splitlines()
    for k, line in enumerate(lines):
        if re.match(r"\s*fn predict\(&mut self", line):
            inside = body(lines, k)
            pairs = next(j for j in inside if "// Pairs." in lines[j - 1])
            plate = next(j for j in inside if "// The plate," in lines[j - 1])
            chosen[ENGINE].update(j for j in inside if not pairs <= j < plate)
        elif re.match(r"fn (leave_slab|leave_circle|rise_to)\(", line):
            chosen[ENGINE].update(body(lines, k))
    lines = CELLS.read_text().splitlines()
    for k, line in enumerate(lines):
        if re.match(r"\s*pub fn (lower|upper|coords)\(", line):
            chosen[CELLS].update(body(lines, k))
    return chosen


def line_counts(text: str, path: Path) -> dict[int, int]:
    """Self counts by line of one source file, from `callgrind_annotate --auto=yes`."""
    counts: dict[int, int] = {}
    inside, line = False, 0
    for row in text.splitlines():
        if row.startswith("-- Auto-annotated source:"):
            # callgrind_annotate names files as compiled, relative to the workspace or not.
            inside = row.split(":", 1)[1].strip().endswith(str(path.relative_to(ROOT)))
            continue
        if not inside:
            continue
        m = re.match(r"-- line (\d+) -+", row)
        if m:
            line = int(m.group(1))
            continue
        m = re.match(r"\s*([\d,]+|\.)\s+(?:\([\d. ]+%\)\s+)?(=>|<)?", row)
        if m and m.group(2):
            # A call's inclusive count, or counts of no line: not a line of the source.
            continue
        if m and not row.startswith("--"):
            if m.group(1) != ".":
                counts[line] = counts.get(line, 0) + int(m.group(1).replace(",", ""))
            line += 1
    return counts


def counts_of(profile: Path) -> tuple[int, dict[str, int]]:
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(profile)],
                          capture_output=True, text=True, check=True).stdout
    total = int(re.search(r"([\d,]+) \(100\.0%\)\s+PROGRAM TOTALS", text).group(1).replace(",", ""))

    def rows(text: str) -> list[tuple[int, str]]:
        out = []
        for line in text.splitlines():
            m = re.match(r"\s*([\d,]+) \([\d. ]+%\)\s+(.*)", line)
            if m:
                out.append((int(m.group(1).replace(",", "")), m.group(2)))
        return out

    inclusive = rows(text)
    counts = {key: max((v for v, name in inclusive if re.search(pattern, name)), default=0)
              for key, pattern in FUNCTIONS.items()}
    auto = subprocess.run(["callgrind_annotate", "--auto=yes", "--context=0", "--threshold=100", str(profile)],
                          capture_output=True, text=True, check=True).stdout
    own = rows(auto)
    for key, pattern in SELF.items():
        counts[key] = sum(v for v, name in own if re.search(pattern, name))
    counts["rest"] = 0
    for path, chosen in prediction_lines().items():
        by_line = line_counts(auto, path)
        counts["rest"] += sum(by_line.get(k, 0) for k in chosen)
    return total, counts


def profile(command: list[str], out: Path) -> tuple[int, dict]:
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", *command],
                   check=True, capture_output=True)
    return counts_of(out)


def account(binary: Path, scene: gr.Scene, warmup: int, events: int, work: Path) -> list[tuple[str, float]]:
    scene_file = work / "scene.toml"
    scene_file.write_text(scene.to_toml())
    t0, before = profile([str(binary), str(scene_file), str(warmup), "0"], work / "before.out")
    t1, after = profile([str(binary), str(scene_file), str(warmup), str(events)], work / "after.out")
    per = {k: (after[k] - before[k]) / events for k in before}
    missing = [k for k in REQUIRED if after[k] == 0] + ([] if max(after["predict"], after["listed"]) else ["predict"])
    if missing:
        raise SystemExit(f"callgrind_account: no instructions found for {', '.join(missing)}: the patterns "
                         "in FUNCTIONS and SELF no longer match the engine's function names")
    total = (t1 - t0) / events
    queue = per["schedule"] + per["open"] + per["peek"]
    prediction = max(per["predict"], per["listed"])
    return [
        ("total", total),
        ("neighbours: the 27-cell walk or the neighbour list, and the pair tests (inlined together)",
         prediction - per["schedule"] - per["plate"] - per["rest"]),
        ("event queue (re-scheduling grains, taking the next event)", queue),
        ("plate solver (first root)", per["plate"]),
        ("rest of prediction (leaving the cell, walls, lid)", per["rest"]),
        ("collision operators, cell crossings or list rebuilds, kicks, event loop",
         total - prediction - per["open"] - per["peek"] - per["sort"]),
        ("sorting grains in memory", per["sort"]),
    ]


PYTHON_RUN = """
import sys
import granular as gr
scene = gr.Scene.from_toml(open(sys.argv[1]).read())
sim = gr.Simulation(scene)
sim.run(events=int(sys.argv[2]))
if int(sys.argv[3]):
    sim.run(events=int(sys.argv[3]))
"""


def python_layer(binary: Path, scene: gr.Scene, warmup: int, events: int, work: Path) -> tuple[float, float]:
    """Instructions per event of `events` events after `warmup`, run by `sim.run(events=...)`
    from Python and by the Rust example; the same scene and the same trajectory, so the
    difference is what the Python layer adds."""
    scene_file = work / "scene.toml"
    scene_file.write_text(scene.to_toml())
    script = work / "run.py"
    script.write_text(PYTHON_RUN)
    rust = [profile([str(binary), str(scene_file), str(warmup), str(n)], work / f"rust{n}.out")[0]
            for n in (0, events)]
    python = [profile([sys.executable, str(script), str(scene_file), str(warmup), str(n)],
                      work / f"python{n}.out")[0] for n in (0, events)]
    return (rust[1] - rust[0]) / events, (python[1] - python[0]) / events


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--events", type=int, default=200_000, help="events counted per scene")
    parser.add_argument("--warmup", type=int, default=300_000, help="events run before counting")
    parser.add_argument("--scenes", default=",".join(SCENES), help="comma-separated: " + ", ".join(SCENES))
    parser.add_argument("--python-layer", type=int, default=0, metavar="EVENTS",
                        help="also count what the Python layer adds to a run of EVENTS events of B1 (e.g. 1000000)")
    args = parser.parse_args(argv)
    names = [s.strip() for s in args.scenes.split(",") if s.strip()]
    unknown = [s for s in names if s not in SCENES]
    if unknown:
        parser.error(f"--scenes: unknown scene {unknown[0]!r}; choose from {', '.join(SCENES)}")
    if args.python_layer < 0:
        parser.error(f"--python-layer must be a number of events, got {args.python_layer}")
    if args.events <= 0 or args.warmup < 0:
        parser.error(f"--events must be positive and --warmup non-negative "
                     f"(got {args.events} and {args.warmup})")
    if shutil.which("valgrind") is None:
        parser.error("valgrind is not installed (apt install valgrind)")
    target = ROOT / "target" / "callgrind"
    env = dict(os.environ, CARGO_PROFILE_RELEASE_DEBUG="line-tables-only")
    subprocess.run(["cargo", "build", "--release", "-p", "granular-core", "--example", "rate",
                    "--target-dir", str(target)], cwd=ROOT, env=env, check=True)
    binary = target / "release" / "examples" / "rate"
    print(f"Instructions per event (callgrind), {args.events} events after {args.warmup} of warm-up.\n")
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            label, build = SCENES[name]
            rows = account(binary, build(), args.warmup, args.events, Path(tmp))
            total = rows[0][1]
            print(f"### {name}: {label}\n")
            print("| where | instructions per event | share |\n|---|---:|---:|")
            for row, value in rows[1:]:
                print(f"| {row} | {value:.0f} | {100 * value / total:.1f}% |")
            print(f"| **total** | **{total:.0f}** | |\n", flush=True)
        if args.python_layer:
            rust, python = python_layer(binary, SCENES["B1"][1](), args.warmup, args.python_layer, Path(tmp))
            print(f"### The Python layer: B1, {args.python_layer} events\n")
            print("| run by | instructions per event |\n|---|---:|")
            print(f"| the Rust example `rate` | {rust:.1f} |\n| `sim.run(events=...)` from Python | {python:.1f} |")
            print(f"\nThe Python layer adds {100 * (python - rust) / rust:+.3f}% of the instructions.\n", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
