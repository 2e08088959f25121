"""Where the time goes per event, in instructions counted by valgrind's callgrind.

Instruction counts do not depend on what else the machine is doing, so these figures repeat
where timings do not. Each scene is run twice under callgrind by the ``rate`` example (Rust
alone): once with only its warm-up, once with the warm-up and EVENTS more events; the
difference, divided by EVENTS, is the cost of an event in the equilibrated run, split by the
functions the engine spends it in.

    python benchmarks/callgrind_account.py [--events 200000] [--scenes B1,B1-dense,B2,B3]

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
    "B1-dense": ("elastic gas, N = 10 976, φ = 0.45", lambda: gr.Scene.elastic_gas(10976, 0.45, seed=1)),
    "B2": ("heated gas e = 0.5, N = 16 000, φ = 0.0429",
           lambda: gr.Scene.heated_gas(16000, 0.0429, 0.5, seed=1)),
    "B3": ("quasi-2d layer, N ≈ 8 900, Γ = 3, f* = 0.3", lambda: gr.Scene.vibrated_layer()),
}

# (row, pattern of the function whose inclusive count it takes). Inlined code is attributed
# to the file it comes from, which is how the pair test (a closure in engine.rs called from
# the cell scan in cells.rs) is told apart from the scan itself.
FUNCTIONS = {
    "predict": r"engine\.rs:granular_core::engine::Engine<_,_>::predict \[",
    "scan": r"cells\.rs:granular_core::engine::Engine<_,_>::predict$",
    "pairs": r"function\.rs:core::ops::function::impls::<impl core::ops::function::FnMut<A> for &mut F>::call_mut \[",
    "queue": r"EventQueue::schedule \[",
    "plate": r"PlateMotion::first_contact \[",
    "sort": r"sort_in_memory \[",
}


def inclusive_counts(profile: Path) -> tuple[int, dict[str, int]]:
    text = subprocess.run(["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(profile)],
                          capture_output=True, text=True, check=True).stdout
    total = int(re.search(r"([\d,]+) \(100\.0%\)\s+PROGRAM TOTALS", text).group(1).replace(",", ""))
    rows = []
    for line in text.splitlines():
        m = re.match(r"\s*([\d,]+) \([\d. ]+%\)\s+(.*)", line)
        if m:
            rows.append((int(m.group(1).replace(",", "")), m.group(2)))
    counts = {key: max((v for v, name in rows if re.search(pattern, name)), default=0)
              for key, pattern in FUNCTIONS.items()}
    return total, counts


def profile(binary: Path, scene_file: Path, warmup: int, events: int, out: Path) -> tuple[int, dict]:
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", str(binary),
                    str(scene_file), str(warmup), str(events)],
                   check=True, capture_output=True)
    return inclusive_counts(out)


def account(binary: Path, scene: gr.Scene, warmup: int, events: int, work: Path) -> list[tuple[str, float]]:
    scene_file = work / "scene.toml"
    scene_file.write_text(scene.to_toml())
    t0, before = profile(binary, scene_file, warmup, 0, work / "before.out")
    t1, after = profile(binary, scene_file, warmup, events, work / "after.out")
    per = {k: (after[k] - before[k]) / events for k in FUNCTIONS}
    total = (t1 - t0) / events
    return [
        ("total", total),
        ("pair tests (collision times with neighbours)", per["pairs"]),
        ("cell scan (visiting the 27 cells and their lists)", per["scan"] - per["pairs"]),
        ("event queue (re-scheduling grains)", per["queue"]),
        ("plate solver (first root)", per["plate"]),
        ("rest of prediction (leaving the cell, walls, lid)",
         per["predict"] - per["scan"] - per["queue"] - per["plate"]),
        ("collision operators, crossings, kicks, event loop", total - per["predict"]),
        ("sorting grains in memory", per["sort"]),
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--events", type=int, default=200_000, help="events counted per scene")
    parser.add_argument("--warmup", type=int, default=300_000, help="events run before counting")
    parser.add_argument("--scenes", default=",".join(SCENES), help="comma-separated: " + ", ".join(SCENES))
    args = parser.parse_args(argv)
    names = [s.strip() for s in args.scenes.split(",") if s.strip()]
    unknown = [s for s in names if s not in SCENES]
    if unknown:
        parser.error(f"--scenes: unknown scene {unknown[0]!r}; choose from {', '.join(SCENES)}")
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
