#!/usr/bin/env python3
"""The speed-against-error report (DESIGN.md §7): the standard scenes B1–B5, how their cost grows
with N, the memory each grain takes, one curve per knob that trades speed for error, and what the
Python layer adds to a run.

    python benchmarks/report.py --out benchmarks/report --quick      # a few minutes
    python benchmarks/report.py --out benchmarks/report              # 10³ to 10⁶ grains, up to an hour

Writes ``report.md``, one PNG per figure and ``results.json`` (every measurement) into ``--out``,
printing each measurement as it finishes. Everything is run through the public Python API; the
Python-layer comparison also runs the Rust example ``crates/granular-core/examples/rate.rs``.

Units: σ = 1, m = 1, g = 1 (times in √(σ/g), energies in m g σ).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

import granular as gr

REPOSITORY = Path(__file__).resolve().parent.parent

#: The size at which the issue's rate targets and the published peers are quoted: 4·14³ grains,
#: a whole face-centred cubic lattice.
REFERENCE_N = 10_976

#: The sizes whose rates the cost-growth target compares.
TARGET_GROWTH_SIZES = (10_000, 1_000_000)


# ----------------------------------------------------------------------------------- tiers

@dataclass(frozen=True)
class Tier:
    """How long each measurement runs, and at which knob values."""

    name: str
    sizes: tuple[int, ...]
    #: Pair collisions per grain before a gas is timed (its lattice start forgotten).
    warmup_collisions: int
    #: The same for the heated gas, whose kicks and e = 0.5 bring it to its steady temperature
    #: within a few collisions, and which costs some twenty events per collision.
    heated_warmup_collisions: int
    #: Timed events of each gas measurement.
    gas_events: int
    #: Drive cycles before a layer is timed, and timed cycles.
    layer_warmup_cycles: float
    layer_cycles: float
    #: Energy readings per timed cycle (taken between timed stretches, not timed themselves).
    readings_per_cycle: int
    contact_times: tuple[float, ...]
    crossover_velocities: tuple[float, ...]
    root_tolerances: tuple[float, ...]
    cell_widths: tuple[float, ...]
    #: Neighbour-list skins swept on B1 (0: cells).
    neighbour_skins: tuple[float, ...]
    #: Timed events of the Python-against-Rust comparison, and how often each side runs.
    overhead_events: int
    overhead_repeats: int
    #: Largest number of warm-up events of a gas (None: as many as the collisions need).
    warmup_event_cap: int | None = None
    #: B4's plate side and B5's length in σ (the shorter tiers run smaller patches of them).
    b4_side: float = 100.0
    b5_length: float = 200.0
    #: Alternating timed stretches of two sizes of each gas series, for the ratio of their rates
    #: (the two sides then share the machine's state of the moment); run where both sizes are.
    growth_sizes: tuple[int, int] = TARGET_GROWTH_SIZES
    growth_rounds: int = 6
    #: Timed events of each replica, and rounds of one-after-another against all-at-once.
    replica_events: int = 1_000_000
    replica_rounds: int = 8


TIERS = {
    "full": Tier(
        name="full", sizes=(1_000, 10_000, 100_000, 1_000_000), warmup_collisions=20, heated_warmup_collisions=10,
        gas_events=2_000_000, layer_warmup_cycles=6, layer_cycles=6, readings_per_cycle=8,
        contact_times=(1e-6, 3e-6, 1e-5, 3e-5, 1e-4, 3e-4, 1e-3),
        crossover_velocities=(0.03, 0.1, 0.3, 1.0, 3.0, 10.0),
        root_tolerances=(1e-12, 1e-11, 1e-10, 1e-9, 1e-8, 1e-7, 1e-6, 1e-5, 1e-4),
        cell_widths=(1.0, 1.25, 1.5, 2.0, 2.5, 3.0), neighbour_skins=(0.0, 0.05, 0.1, 0.15, 0.25, 0.3, 0.4, 0.6),
        overhead_events=1_000_000, overhead_repeats=10, replica_events=2_000_000, replica_rounds=12,
    ),
    "quick": Tier(
        name="quick", sizes=(1_000, 10_000), warmup_collisions=20, heated_warmup_collisions=10,
        gas_events=500_000, layer_warmup_cycles=2, layer_cycles=2, readings_per_cycle=4,
        contact_times=(1e-6, 1e-5, 1e-4, 1e-3),
        crossover_velocities=(0.1, 0.3, 1.0, 3.0),
        root_tolerances=(1e-12, 1e-9, 1e-6, 1e-4),
        cell_widths=(1.0, 1.5, 2.0, 2.5), neighbour_skins=(0.0, 0.1, 0.25, 0.3, 0.4),
        overhead_events=1_000_000, overhead_repeats=5, b4_side=40.0, b5_length=100.0,
    ),
    # A check that every part of the report runs; its numbers mean nothing.
    "smoke": Tier(
        name="smoke", sizes=(500, 1_000), growth_sizes=(500, 1_000), growth_rounds=2,
        warmup_collisions=1, heated_warmup_collisions=1, warmup_event_cap=20_000,
        gas_events=20_000, layer_warmup_cycles=0, layer_cycles=1 / 32, readings_per_cycle=32,
        contact_times=(1e-5, 1e-4), crossover_velocities=(1.0, 3.0), root_tolerances=(1e-12, 1e-6),
        cell_widths=(1.0, 2.0), neighbour_skins=(0.0, 0.25), overhead_events=20_000, overhead_repeats=2, b4_side=40.0, b5_length=100.0,
        replica_events=20_000, replica_rounds=1,
    ),
}


# ----------------------------------------------------------------------------------- scenes

def b1(n: int, phi: float) -> gr.Scene:
    """B1: elastic smooth monodisperse spheres in a periodic cube, T = 1."""
    return gr.Scene.elastic_gas(n, phi, seed=1)


def b2(n: int, phi: float) -> gr.Scene:
    """B2: the white-noise-heated gas at e = 0.5 (seed chapter 5), heated for T = 1."""
    return gr.Scene.heated_gas(n, phi, restitution=0.5, seed=1)


def b3() -> gr.Scene:
    """B3: the seed's quasi-2d layer (section 4.4.1), 200σ × 10σ, 4.45 deep (8 900 grains),
    Γ = 3, f* = 0.3, e0 = 0.7, μ = 0.5, β0 = 0.35."""
    return gr.Scene.vibrated_layer()


def b4(side: float = 100.0) -> gr.Scene:
    """B4: the 3d layer of the seed's figure 4.6, 100σ × 100σ, 6 deep, Γ = 3, f* = 0.27."""
    return gr.Scene.vibrated_layer(lx=side, ly=side, depth=6, gamma=3.0, f_star=0.27)


def b5(length: float = 200.0) -> gr.Scene:
    """B5: the seed's chapter 3 mixture, bronze with 1% glass grains four times larger
    (density ratio 2.5/8.9), 8 deep in 200σ × 12σ, Γ = 5.2, f* = 0.8, with the subharmonic
    A₂ = 0.01 A at Δφ = π/2 that moves kinks (as the criterion bench builds it)."""
    glass = gr.Species(4.0, mass=64.0 * 2.5 / 8.9)
    return gr.Scene.vibrated_layer(lx=length, ly=12, depth=8, gamma=5.2, f_star=0.8,
                                   species=[gr.Species(1.0), glass], composition=[0.99, 0.01],
                                   subharmonic=0.01, phase=math.pi / 2)


def rough_layer(n: int) -> gr.Scene:
    """B4's layer on a square plate sized for about n grains: the rough scene whose memory
    per grain is measured."""
    side = max(3.0, math.sqrt(n / 6.0))
    return gr.Scene.vibrated_layer(lx=side, ly=side, depth=6, gamma=3.0, f_star=0.27)


# ----------------------------------------------------------------------------------- measuring

def say(text: str) -> None:
    print(text, flush=True)


def timed_run(sim: gr.Simulation, pieces: int, *, events: int | None = None,
              cycles: float | None = None) -> dict:
    """Runs ``events`` events or ``cycles`` drive cycles in ``pieces`` stretches, each timed
    with perf_counter around ``sim.run``; reads energies and momentum between stretches, outside
    the timing. Returns the counts, the seconds and the error figures of the stretch; with
    ``cycles``, the standard error of the kinetic energy is that of the per-cycle means."""
    n = sim.n
    before, cycles_before = sim.counters, sim.cycles
    kinetic_before, momentum_before = sum(sim.kinetic_energy()), np.array(sim.momentum())
    seconds, cpu_seconds, kinetic, temperature = 0.0, 0.0, [], []
    for k in range(pieces):
        start, cpu = time.perf_counter(), time.process_time()
        if events is not None:
            sim.run(events=events // pieces + (1 if k < events % pieces else 0))
        else:
            sim.run(cycles=cycles / pieces)
        seconds += time.perf_counter() - start
        cpu_seconds += time.process_time() - cpu
        translational, rotational = sim.kinetic_energy()
        kinetic.append((translational + rotational) / n)
        temperature.append(2.0 * translational / (3.0 * n))
    after = sim.counters
    done = {k: after[k] - before[k] for k in after}
    collisions = done["pair_collisions"]
    result = {
        "seconds": seconds,
        # below 1 when other work took the core for part of the run
        "cpu_share": cpu_seconds / seconds,
        "events": done["events"],
        "pair_collisions": collisions,
        "plate_collisions": done["plate_collisions"],
        "wall_collisions": done["wall_collisions"],
        "cell_crossings": done["cell_crossings"],
        "list_rebuilds": done["list_rebuilds"],
        "protected_collisions": done["protected_collisions"],
        "resting_lifts": done["resting_lifts"],
        "events_per_second": done["events"] / seconds,
        "collisions_per_second": collisions / seconds,
        "seconds_per_collision": seconds / collisions if collisions else math.nan,
        "protected_fraction": done["protected_collisions"] / collisions if collisions else math.nan,
        "energy_drift": (sum(sim.kinetic_energy()) - kinetic_before) / kinetic_before,
        "momentum_change_per_collision":
            float(np.linalg.norm(np.array(sim.momentum()) - momentum_before)) / collisions
            if collisions else math.nan,
        **sim.diagnostics,
    }
    if cycles is not None:
        whole = float(cycles).is_integer() and cycles >= 2
        per_cycle = np.reshape(kinetic, (round(cycles), -1)).mean(axis=1) if whole else []
        result["cycles"] = sim.cycles - cycles_before
        result["cycles_per_hour"] = result["cycles"] / seconds * 3600.0
        result["kinetic_per_grain"] = float(np.mean(kinetic))
        result["kinetic_per_grain_error"] = standard_error(per_cycle)
    else:
        result["temperature"] = float(np.mean(temperature))
        result["temperature_error"] = standard_error(temperature)
    return result


def standard_error(values) -> float:
    """Standard error of the mean of ``values`` (NaN for fewer than two)."""
    return float(np.std(values, ddof=1) / math.sqrt(len(values))) if len(values) > 1 else math.nan


def equilibrate_gas(sim: gr.Simulation, tier: Tier) -> None:
    """Runs until every grain has had ``tier.warmup_collisions`` pair collisions on average
    (``tier.heated_warmup_collisions`` in a heated gas)."""
    per_grain = tier.warmup_collisions if sim.scene.heating is None else tier.heated_warmup_collisions
    target = per_grain * sim.n
    cap = math.inf if tier.warmup_event_cap is None else tier.warmup_event_cap
    while sim.counters["pair_collisions"] < target and sim.counters["events"] < cap:
        sim.run(events=int(min(sim.n, cap - sim.counters["events"])) or 1)


def measure_gas(gas: gr.Scene, tier: Tier, **labels) -> tuple[dict, gr.Simulation]:
    """The gas's rates and error figures after equilibration, and the simulation, which goes on."""
    sim = gr.Simulation(gas)
    equilibrate_gas(sim, tier)
    warmup = sim.counters
    result = timed_run(sim, pieces=10, events=tier.gas_events)
    return {**labels, "n": sim.n, "neighbour_skin": sim.neighbour_skin, "bytes_per_grain": sim.bytes_per_grain,
            "warmup_events": warmup["events"],
            "warmup_collisions_per_grain": warmup["pair_collisions"] / sim.n, **result}, sim


def taking_turns(sides: Sequence, round_: int) -> Sequence:
    """The sides of a timed comparison in round ``round_``'s order: the first goes first in even
    rounds, the last in odd ones, so that a machine whose load drifts favours none of them."""
    return sides if round_ % 2 == 0 else sides[::-1]


def paired_growth(small: gr.Simulation, large: gr.Simulation, tier: Tier, **labels) -> dict:
    """Collisions/s of the large gas over the small one's, from ``tier.growth_rounds`` rounds of
    one timed stretch of each, back to back: a slow moment of the machine slows both sides of a
    round, so the ratios scatter less than ratios of rates measured minutes apart. The two
    sides take turns at going first, so that neither always runs in the other's wake."""
    events = max(1, tier.gas_events // tier.growth_rounds)
    rates = {"small": [], "large": []}
    first_side = []
    for round_ in range(tier.growth_rounds):
        order = taking_turns((("small", small), ("large", large)), round_)
        first_side.append(order[0][0])
        for side, sim in order:
            before = sim.counters["pair_collisions"]
            start = time.perf_counter()
            sim.run(events=events)
            seconds = time.perf_counter() - start
            rates[side].append((sim.counters["pair_collisions"] - before) / seconds)
    ratios = [b / a for a, b in zip(rates["small"], rates["large"])]
    record = {**labels, "small_n": small.n, "large_n": large.n, "events_per_stretch": events,
              "small_collisions_per_second": rates["small"], "large_collisions_per_second": rates["large"],
              "first_side": first_side, "ratios": ratios, "median": float(np.median(ratios)),
              "low": min(ratios), "high": max(ratios)}
    say(f"{record['scene']:<4} {record['variant']:<22} collisions/s at N={large.n} over N={small.n}: "
        f"median {record['median']:.3g} of {len(ratios)} paired stretches ({record['low']:.3g} to "
        f"{record['high']:.3g})")
    return record


def measure_layer(layer: gr.Scene, tier: Tier, **labels) -> dict:
    sim = gr.Simulation(layer)
    if tier.layer_warmup_cycles:
        sim.run(cycles=tier.layer_warmup_cycles)
    pieces = max(1, round(tier.layer_cycles * tier.readings_per_cycle))
    result = timed_run(sim, pieces=pieces, cycles=tier.layer_cycles)
    return {**labels, "n": sim.n, **result}


def show(record: dict) -> dict:
    parts = [f"{record['scene']:<4} {record.get('variant', ''):<22} N={record['n']:<8}",
             f"{record['events_per_second']:.3g} events/s", f"{record['collisions_per_second']:.3g} collisions/s"]
    if "cycles_per_hour" in record:
        parts.append(f"{record['cycles_per_hour']:.3g} cycles/h")
        parts.append(f"protected {record['protected_fraction']:.2e}")
        parts.append(f"plate gap {record['largest_plate_gap']:.1e}")
    else:
        parts.append(f"drift {record['energy_drift']:+.1e}")
        parts.append(f"T {record['temperature']:.4f}")
    parts.append(f"overlap {record['largest_pair_overlap']:.1e}")
    parts.append(f"({record['seconds']:.1f} s, CPU share {record['cpu_share']:.2f})")
    say("  ".join(parts))
    return record


# ----------------------------------------------------------------------------------- sections

def gases(tier: Tier, sizes: tuple[int, ...]) -> tuple[list[dict], list[dict]]:
    """B1 and B2 at every size, and B1 at the reference size of the targets; and, where a series
    has both 10⁴ and 10⁶ grains, their paired cost-growth ratio."""
    series = [("B1", b1, phi, f"φ={phi:.2f}", sorted(set(sizes) | {REFERENCE_N})) for phi in (0.30, 0.45)]
    series += [("B2", b2, phi, f"e=0.5 φ={phi}", sorted(sizes)) for phi in (0.0429, 0.214)]
    records, growth = [], []
    for scene, make, phi, variant, ns in series:
        labels = {"scene": scene, "variant": variant, "packing_fraction": phi}
        kept = {}
        for n in ns:
            record, sim = measure_gas(make(n, phi), tier, **labels)
            records.append(show(record))
            if n in tier.growth_sizes:
                kept[n] = sim
        if len(kept) == 2:
            growth.append(paired_growth(*(kept[n] for n in tier.growth_sizes), tier, **labels))
    return records, growth


def layers(tier: Tier) -> list[dict]:
    side, length = tier.b4_side, tier.b5_length
    return [show(measure_layer(layer, tier, scene=name, variant=variant))
            for name, variant, layer in (("B3", "200σ×10σ Γ=3 f*=0.3", b3()),
                                         ("B4", f"{side:g}σ×{side:g}σ Γ=3 f*=0.27", b4(side)),
                                         ("B5", f"{length:g}σ×12σ 1% d=4 Γ=5.2", b5(length)))]


def knobs(tier: Tier) -> dict[str, list[dict]]:
    """One sweep per knob: collapse protection, the e(v_n) crossover and the root tolerance on
    B3; the cell width (on cells) and the neighbour-list skin on B1 at the reference size."""
    curves: dict[str, list[dict]] = {"contact_time": [], "crossover_velocity": [], "root_tolerance": [],
                                     "cell_width": [], "neighbour_skin": []}
    base = b3()
    for tc in tier.contact_times:
        curves["contact_time"].append(show(measure_layer(
            base.with_collapse(contact_time=tc), tier, scene="B3", variant=f"t_c={tc:g}", knob=tc)))
    for vc in tier.crossover_velocities:
        material = {**base.grain_grain, "crossover_velocity": vc}
        curves["crossover_velocity"].append(show(measure_layer(
            base.with_materials(grain_grain=material, grain_wall=material), tier, scene="B3",
            variant=f"v_c={vc:g}", knob=vc)))
    for tolerance in tier.root_tolerances:
        curves["root_tolerance"].append(show(measure_layer(
            base.with_numerics(root_tolerance=tolerance), tier, scene="B3", variant=f"tol={tolerance:g}",
            knob=tolerance)))
    for key in ("contact_time", "crossover_velocity", "root_tolerance"):
        reference = curves[key][0]["kinetic_per_grain"]
        for r in curves[key]:
            r["kinetic_deviation"] = r["kinetic_per_grain"] / reference - 1.0
    for phi in (0.30, 0.45):
        for width in tier.cell_widths:
            record, _ = measure_gas(b1(REFERENCE_N, phi).with_numerics(cell_width=width, neighbour_skin=0),
                                    tier, scene="B1", variant=f"φ={phi:.2f} width={width:g}",
                                    packing_fraction=phi, knob=width)
            curves["cell_width"].append(show(record))
        for skin in tier.neighbour_skins:
            record, _ = measure_gas(b1(REFERENCE_N, phi).with_numerics(neighbour_skin=skin), tier, scene="B1",
                                    variant=f"φ={phi:.2f} skin={skin:g}", packing_fraction=phi, knob=skin)
            curves["neighbour_skin"].append(show(record))
    return curves


def resident_kib() -> tuple[int, int]:
    """(VmRSS, VmHWM) of this process in KiB, from /proc/self/status."""
    values = {}
    with open("/proc/self/status") as status:
        for line in status:
            key, _, rest = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                values[key] = int(rest.split()[0])
    return values["VmRSS"], values["VmHWM"]


def memory_probe(kind: str, n: int) -> dict:
    """Runs in a fresh process: the resident memory before the scene is built, after it, and
    after the simulation is built and has run two events per grain (every structure touched)."""
    start, _ = resident_kib()
    scene = {"smooth": lambda: b1(n, 0.30), "smooth dense": lambda: b1(n, 0.45),
             "rough": lambda: rough_layer(n)}[kind]()
    with_scene, _ = resident_kib()
    sim = gr.Simulation(scene)
    sim.run(events=2 * sim.n)
    running, peak = resident_kib()
    return {"kind": kind, "n": sim.n, "rough": sim.is_rough, "neighbour_skin": sim.neighbour_skin,
            "scene_bytes_per_grain": (with_scene - start) * 1024 / sim.n,
            "engine_bytes_per_grain": (running - with_scene) * 1024 / sim.n,
            "peak_bytes_per_grain": (peak - start) * 1024 / sim.n,
            "state_bytes_per_grain": sim.bytes_per_grain}


def memory(sizes: tuple[int, ...]) -> list[dict]:
    """Bytes per grain, each size in its own process, smooth (B1 φ = 0.30, on cells), smooth dense
    (B1 φ = 0.45, on neighbour lists by default) and rough (a B4 layer)."""
    records = []
    for kind in ("smooth", "smooth dense", "rough"):
        for n in sorted(sizes):
            out = subprocess.run([sys.executable, __file__, "--memory-probe", kind, str(n)],
                                 check=True, capture_output=True, text=True).stdout
            record = json.loads(out.strip().splitlines()[-1])
            say(f"memory {kind:<6} N={record['n']:<8} engine {record['engine_bytes_per_grain']:.0f} B/grain, "
                f"scene {record['scene_bytes_per_grain']:.0f} B/grain, "
                f"peak {record['peak_bytes_per_grain']:.0f} B/grain")
            records.append(record)
    return records


def rate_example() -> Path:
    """Builds the Rust example once and returns its path."""
    subprocess.run(["cargo", "build", "--quiet", "--release", "-p", "granular-core", "--example", "rate"],
                   cwd=REPOSITORY, check=True)
    metadata = json.loads(subprocess.run(["cargo", "metadata", "--format-version", "1", "--no-deps"],
                                         cwd=REPOSITORY, check=True, capture_output=True, text=True).stdout)
    return Path(metadata["target_directory"]) / "release" / "examples" / "rate"


def python_rate(path: str, warmup: int, events: int, on_signal: bool = False) -> dict:
    """What the Rust example does, from Python: reads the scene's TOML, runs ``warmup`` events
    and then ``events`` events timed by perf_counter around ``sim.run``. With ``on_signal`` it
    prints ``ready`` after the warm-up and starts the timed run when a line comes on its standard
    input, so that several such processes can start their timed runs together."""
    sim = gr.Simulation(gr.Scene.from_toml(Path(path).read_text()))
    sim.run(events=warmup)
    if on_signal:
        print("ready", flush=True)
        sys.stdin.readline()
    before = sim.counters
    start = time.perf_counter()
    sim.run(events=events)
    seconds = time.perf_counter() - start
    after = sim.counters
    return {"seconds": seconds, "events": after["events"] - before["events"],
            "pair_collisions": after["pair_collisions"] - before["pair_collisions"],
            "events_per_second": (after["events"] - before["events"]) / seconds}


def python_overhead(tier: Tier, skip_rust: bool) -> dict:
    """B1 at φ = 0.30 and the reference size: the same warm-up and timed events from the same
    scene text, run by ``sim.run(events=...)`` and by the Rust example, each in a fresh process
    so that both start alike, alternately, the two taking turns at going first, and both on the
    same CPU, so that a CPU the host's other guests slow slows both sides. Other work only
    slows a run, so the fastest run of each side gives the overhead; the mean ratio of the pairs
    and its standard error show the noise."""
    scene = b1(REFERENCE_N, 0.30)
    warmup = 40 * REFERENCE_N  # about 25 collisions per grain at this density
    cpu = one_cpu()
    record = {"scene": "B1", "variant": "φ=0.30", "n": scene.n, "warmup_events": warmup,
              "events": tier.overhead_events, "cpu": cpu, "python_seconds": [], "rust_seconds": []}
    binary = None
    if skip_rust:
        record["rust_skipped"] = "--skip-rust"
    else:
        try:
            binary = rate_example()
        except (OSError, subprocess.CalledProcessError) as error:
            record["rust_skipped"] = f"the Rust example could not be built ({error})"
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scene.toml"
        path.write_text(scene.to_toml())
        runs = [("python", [sys.executable, __file__, "--python-rate"])]
        if binary is not None:
            runs.append(("rust", [str(binary)]))
        with pinned_to(cpu):
            for repeat in range(tier.overhead_repeats):
                for side, command in taking_turns(runs, repeat):
                    out = subprocess.run([*command, str(path), str(warmup), str(tier.overhead_events)],
                                         check=True, capture_output=True, text=True).stdout
                    run = json.loads(out.strip().splitlines()[-1])
                    record[f"{side}_seconds"].append(run["seconds"])
                    record[f"{side}_pair_collisions"] = run["pair_collisions"]
                    if "pair_test_width" in run:
                        record["pair_test_width"] = run["pair_test_width"]
    python = min(record["python_seconds"])
    record["python_events_per_second"] = tier.overhead_events / python
    if record["rust_seconds"]:
        rust = min(record["rust_seconds"])
        record["rust_events_per_second"] = tier.overhead_events / rust
        ratios = np.array(record["python_seconds"]) / np.array(record["rust_seconds"]) - 1.0
        record["overhead"] = float(np.mean(ratios))
        record["overhead_error"] = standard_error(ratios)
        record["overhead_fastest"] = python / rust - 1.0
        record["same_trajectory"] = record["python_pair_collisions"] == record["rust_pair_collisions"]
        say(f"python layer: {record['overhead_fastest']:+.2%} between the fastest runs ({python:.3f} s from "
            f"Python, {rust:.3f} s from Rust, {tier.overhead_events} events), pair mean {record['overhead']:+.2%} "
            f"± {record['overhead_error']:.2%} over {len(ratios)} pairs, same trajectory: "
            f"{record['same_trajectory']}")
    else:
        say(f"python layer: {python:.3f} s from Python; Rust not run ({record['rust_skipped']})")
    return record


def replicas(tier: Tier) -> dict:
    """Replicas: one B1 gas at φ = 0.30 and N = 10 976 per usable core (seeds 1, 2, …), each
    equilibrated and run once on the thread pool untimed, then ``tier.replica_rounds`` rounds of
    ``tier.replica_events`` events each: one after another (``sim.run``) and all at once
    (``gr.run_replicas``), the two taking turns at going first so that a machine whose load
    drifts slows both sides of a round alike. The speed-up is the one-after-another time over
    the all-at-once time; the target uses the median of the rounds' ratios, as the cost growth
    does, and the fastest of each side is shown beside it. Every other round also measures what
    the machine itself gives (``machine_scaling``), on seed 1's equilibrated state, so that both
    are taken in the same minutes."""
    cores = usable_cpus()
    record = {"scene": "B1", "variant": "φ=0.30", "n": REFERENCE_N, "replicas": cores,
              "events": tier.replica_events, "sequential_seconds": [], "parallel_seconds": [],
              "first_side": [], "process_alone_seconds": [], "process_together_seconds": [],
              "process_after_round": []}
    if cores < 2:
        record["skipped"] = "one usable core"
        say("replicas: not measured (one usable core)")
        return record
    sims = [gr.Simulation(gr.Scene.elastic_gas(REFERENCE_N, 0.30, seed=seed)) for seed in range(1, cores + 1)]
    for sim in sims:
        equilibrate_gas(sim, tier)
    # The gases were equilibrated on one core: one untimed stretch on the thread pool first.
    gr.run_replicas(sims, events=max(1, tier.replica_events // 10))

    def one_after_another() -> None:
        start = time.perf_counter()
        for sim in sims:
            sim.run(events=tier.replica_events)
        record["sequential_seconds"].append(time.perf_counter() - start)

    def all_at_once() -> None:
        start = time.perf_counter()
        gr.run_replicas(sims, events=tier.replica_events)
        record["parallel_seconds"].append(time.perf_counter() - start)

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "scene.toml"
        state = sims[0].snapshot()
        path.write_text(sims[0].scene.with_grains(state.positions, state.velocities).to_toml())
        sides = [("one after another", one_after_another), ("all at once", all_at_once)]
        for round_ in range(tier.replica_rounds):
            order = taking_turns(sides, round_)
            record["first_side"].append(order[0][0])
            for _, side in order:
                side()
            if round_ % 2 == 1 or tier.replica_rounds == 1:
                alone, together = machine_scaling(path, sims[0].n, cores, tier)
                record["process_alone_seconds"].append(alone)
                record["process_together_seconds"].append(together)
                record["process_after_round"].append(round_ + 1)
    record["speedup_fastest"] = min(record["sequential_seconds"]) / min(record["parallel_seconds"])
    ratios = np.array(record["sequential_seconds"]) / np.array(record["parallel_seconds"])
    record["speedup"] = float(np.median(ratios))
    record["speedup_low"], record["speedup_high"] = float(ratios.min()), float(ratios.max())
    record["process_speedup"] = float(np.median(cores * np.array(record["process_alone_seconds"])
                                                / np.array(record["process_together_seconds"])))
    say(f"replicas: {cores} B1 gases of {REFERENCE_N} grains, {tier.replica_events} events each: "
        f"{record['speedup']:.2f}× faster all at once than one after another (median of {len(ratios)} rounds, "
        f"{record['speedup_low']:.2f}× to {record['speedup_high']:.2f}×; fastest runs "
        f"{record['speedup_fastest']:.2f}×); "
        f"{cores} separate processes at once: {record['process_speedup']:.2f}×")
    return record


def machine_scaling(path: Path, warmup: int, cores: int, tier: Tier) -> tuple[float, float]:
    """What the machine itself gives to work that shares nothing: the same run (the scene at
    ``path``, ``tier.replica_events`` events after ``warmup``) in one process alone, then in
    ``cores`` processes at once, which warm up first and start their timed runs together. Returns
    the lone run's seconds and the slowest of the simultaneous runs'. Their throughput over the
    lone process's is the most any parallel code can reach here: cores that share a chip's power,
    caches and memory, or a host's, give less than one run's speed each."""
    command = [sys.executable, __file__, "--python-rate", str(path), str(warmup), str(tier.replica_events),
               "--on-signal"]

    def start(count: int) -> list[subprocess.Popen]:
        processes = [subprocess.Popen(command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
                     for _ in range(count)]
        for process in processes:
            if process.stdout.readline().strip() != "ready":
                raise RuntimeError(f"{' '.join(command)}: did not warm up")
        for process in processes:
            process.stdin.write("go\n")
            process.stdin.flush()
        return processes

    def seconds(process: subprocess.Popen) -> float:
        out, _ = process.communicate()
        if process.returncode != 0:
            raise subprocess.CalledProcessError(process.returncode, command)
        return json.loads(out.strip().splitlines()[-1])["seconds"]

    alone = seconds(start(1)[0])
    together = max(seconds(p) for p in start(cores))
    return alone, together


# ----------------------------------------------------------------------------------- machine

def usable_cpus() -> int:
    """The CPUs this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def one_cpu() -> int | None:
    """The last CPU this process may run on, to pin a measurement's processes to, or None where
    the system cannot pin."""
    return max(os.sched_getaffinity(0)) if hasattr(os, "sched_setaffinity") else None


@contextlib.contextmanager
def pinned_to(cpu: int | None):
    """Runs the block with this thread, and so every process it starts, on ``cpu`` alone (on
    every CPU it may use where ``cpu`` is None), then gives the thread back its CPUs."""
    if cpu is None:
        yield
        return
    allowed = os.sched_getaffinity(0)
    os.sched_setaffinity(0, {cpu})
    try:
        yield
    finally:
        os.sched_setaffinity(0, allowed)


def machine() -> dict:
    model = "unknown"
    try:
        with open("/proc/cpuinfo") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass

    def git(*args: str) -> str:
        try:
            return subprocess.run(["git", *args], cwd=REPOSITORY, check=True, capture_output=True,
                                  text=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            return ""

    return {
        "cpu": model,
        "logical_cpus": os.cpu_count(),
        "usable_cpus": usable_cpus(),
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
        "system": platform.platform(),
        "granular": getattr(gr, "__version__", "unknown"),
        "commit": git("rev-parse", "HEAD") or "unknown",
        "uncommitted_changes": bool(git("status", "--porcelain", "--untracked-files=no")),
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
    }


# ----------------------------------------------------------------------------------- figures

def figures(results: dict, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []

    def save(fig, name: str) -> None:
        fig.tight_layout()
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        written.append(name)

    # Rate against N.
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, scene in zip(axes, ("B1", "B2"), strict=True):
        rows = [r for r in results["gases"] if r["scene"] == scene]
        for k, variant in enumerate(dict.fromkeys(r["variant"] for r in rows)):
            series = sorted((r for r in rows if r["variant"] == variant), key=lambda r: r["n"])
            n = [r["n"] for r in series]
            colour = f"C{k}"
            ax.plot(n, [r["collisions_per_second"] for r in series], "o-", color=colour,
                    label=f"{variant}: collisions/s")
            ax.plot(n, [r["events_per_second"] for r in series], "s--", color=colour, alpha=0.6,
                    label=f"{variant}: events/s")
        if scene == "B1":
            for phi, target, colour in ((0.30, 1.0e6, "C0"), (0.45, 1.8e6, "C1")):
                ax.plot([REFERENCE_N], [target], "*", color=colour, markersize=12,
                        label=f"target φ={phi:.2f}")
            for name, rates, marker in (("Smallenburg EDMD", (5.2e5, 9.1e5), "^"),
                                        ("DynamO", (1.3e5, 1.5e5), "v")):
                for rate, colour in zip(rates, ("C0", "C1"), strict=True):
                    ax.plot([REFERENCE_N], [rate], marker, color=colour, mfc="none", markersize=9)
                ax.plot([], [], marker, color="grey", mfc="none", label=f"{name} (φ=0.30, 0.45)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("N (grains)")
        ax.set_ylabel("per second of wall time")
        ax.set_title({"B1": "B1 elastic gas", "B2": "B2 heated gas, e = 0.5"}[scene])
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    save(fig, "rate_vs_n.png")

    curves = results["knobs"]

    def layer_knob(name: str, key: str, label: str, errors: list[tuple[str, str]], title: str,
                   default: float, bound: bool = False) -> None:
        rows = curves[key]
        x = [r["knob"] for r in rows]
        fig, (speed, error) = plt.subplots(1, 2, figsize=(11, 4.2))
        for ax in (speed, error):
            ax.axvline(default, color="grey", lw=0.8, ls=":")
        speed.text(default, 0.02, " default", transform=speed.get_xaxis_transform(), fontsize=8, color="grey")
        speed.plot(x, [r["cycles_per_hour"] for r in rows], "o-", color="C0")
        speed.set_ylabel("drive cycles per hour", color="C0")
        events = speed.twinx()
        events.plot(x, [r["events_per_second"] for r in rows], "s--", color="C1", alpha=0.7)
        events.set_ylabel("events per second", color="C1")
        for ax in (speed, error):
            ax.set_xscale("log")
            ax.set_xlabel(label)
            ax.grid(True, which="both", alpha=0.3)
        speed.set_title(f"{title}: speed")
        for k, (field, legend) in enumerate(errors):
            y = np.array([abs(r[field]) for r in rows], dtype=float)
            shown = y > 0
            if field == "kinetic_deviation":
                # the statistical error of the deviation, from the per-cycle means of both runs
                reference = rows[0]
                spread = np.array([math.hypot(r["kinetic_per_grain_error"],
                                              reference["kinetic_per_grain_error"] * r["kinetic_per_grain"]
                                              / reference["kinetic_per_grain"]) / reference["kinetic_per_grain"]
                                   for r in rows])
                error.plot(np.array(x)[shown], y[shown], "o-", color=f"C{k + 2}", label=legend)
                error.plot(x, spread, "--", color=f"C{k + 2}", alpha=0.5, label="its statistical error")
            else:
                error.plot(np.array(x)[shown], y[shown], "o-", color=f"C{k + 2}", label=legend)
        if bound:
            error.plot(x, x, ":", color="grey", label="the tolerance")
        error.set_yscale("log")
        error.set_title(f"{title}: error")
        error.legend(fontsize=8)
        save(fig, name)

    deviation = "|⟨E_kin⟩ / ⟨E_kin⟩_ref − 1|"
    layer_knob("knob_contact_time.png", "contact_time", "collapse protection t_c (√(σ/g))",
               [("protected_fraction", "protected collisions / pair collisions"),
                ("kinetic_deviation", f"{deviation}, ref. smallest t_c")],
               "B3, collapse protection", default=results["defaults"]["contact_time"])
    layer_knob("knob_crossover_velocity.png", "crossover_velocity", "e(v_n) crossover velocity v_c (√(gσ))",
               [("protected_fraction", "protected collisions / pair collisions"),
                ("kinetic_deviation", f"{deviation}, ref. smallest v_c")],
               "B3, restitution crossover", default=results["defaults"]["crossover_velocity"])
    layer_knob("knob_root_tolerance.png", "root_tolerance", "plate root tolerance (σ)",
               [("largest_plate_gap", "largest plate gap (σ)"), ("largest_wall_overlap", "largest wall overlap (σ)"),
                ("kinetic_deviation", f"{deviation}, ref. smallest tolerance")],
               "B3, plate root tolerance", default=results["defaults"]["root_tolerance"], bound=True)

    def gas_knob(rows: list[dict], name: str, xlabel: str, title: str) -> None:
        """Speed and error of B1 against a knob of the neighbour search, one curve per density."""
        fig, (speed, error) = plt.subplots(1, 2, figsize=(11, 4.2))
        for k, phi in enumerate(dict.fromkeys(r["packing_fraction"] for r in rows)):
            series = [r for r in rows if r["packing_fraction"] == phi]
            x = [r["knob"] for r in series]
            speed.plot(x, [r["collisions_per_second"] for r in series], "o-", color=f"C{k}",
                       label=f"φ={phi:.2f} collisions/s")
            speed.plot(x, [r["events_per_second"] for r in series], "s--", color=f"C{k}", alpha=0.6,
                       label=f"φ={phi:.2f} events/s")
            error.plot(x, [abs(r["energy_drift"]) or np.nan for r in series], "o-", color=f"C{k}",
                       label=f"φ={phi:.2f} |energy drift|")
            error.plot(x, [r["largest_pair_overlap"] or np.nan for r in series], "s--", color=f"C{k}", alpha=0.6,
                       label=f"φ={phi:.2f} largest pair overlap (σ)")
        speed.set_ylabel("per second of wall time")
        speed.set_title(title)
        error.set_yscale("log")
        error.set_title("error (round-off either way)")
        for ax in (speed, error):
            ax.set_xlabel(xlabel)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
        save(fig, name)

    gas_knob(curves["cell_width"], "knob_cell_width.png", "cell width (largest diameters)",
             f"B1, N = {REFERENCE_N}: speed against cell width (cells)")
    gas_knob(curves["neighbour_skin"], "knob_neighbour_skin.png", "neighbour-list skin (largest diameters; 0: cells)",
             f"B1, N = {REFERENCE_N}: speed against neighbour-list skin")
    return written


# ----------------------------------------------------------------------------------- the report

def g(x, digits: int = 3) -> str:
    """A number for a table: significant digits, '—' when there is none."""
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if isinstance(x, float):
        return f"{x:.{digits}g}"
    return str(x)


def table(header: list[str], rows: list[list]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(g(c) if not isinstance(c, str) else c for c in row) + " |" for row in rows]
    return lines + [""]


def search(r: dict) -> str:
    """How a run found neighbours: cells, or lists and their skin."""
    skin = r.get("neighbour_skin", 0.0)
    return f"lists, skin {skin:g}" if skin else "cells"


def verdict(ok: bool | None) -> str:
    return "—" if ok is None else ("met" if ok else "not met")


def targets(results: dict) -> list[list]:
    layers_ = results["layers"]
    rows = []
    for phi, target in ((0.30, 1.0e6), (0.45, 1.8e6)):
        runs = identical_runs(results, f"B1 φ={phi:.2f}")
        r = fastest(runs)
        rows.append([f"B1 φ={phi:.2f}, N = {REFERENCE_N}: collisions/s", f"≥ {target:.1e}",
                     f"{g(r['collisions_per_second'])} (fastest of {len(runs)} identical runs; "
                     f"CPU share {r['cpu_share']:.2f})",
                     verdict(r["collisions_per_second"] >= target)])
    for scene, phi, name in (("B1", 0.30, "0.30"), ("B1", 0.45, "0.45"), ("B2", 0.0429, "0.0429"),
                             ("B2", 0.214, "0.214")):
        what = f"{scene} φ={name}: collisions/s at N = 10⁶ over N = 10⁴"
        paired = [r for r in results["growth"] if r["scene"] == scene and r["packing_fraction"] == phi
                  and (r["small_n"], r["large_n"]) == TARGET_GROWTH_SIZES]
        if paired:
            r = paired[0]
            rows.append([what, "≥ 0.80", f"{g(r['median'])} (median of {len(r['ratios'])} paired stretches, "
                         f"{g(r['low'])} to {g(r['high'])})", verdict(r["median"] >= 0.8)])
        else:
            rows.append([what, "≥ 0.80", "not measured (needs sizes 1e4 and 1e6)", verdict(None)])
    names = {"smooth": "B1 φ=0.30", "smooth dense": "B1 φ=0.45", "rough": "B4 layer"}
    for kind, limit in (("smooth", 150), ("smooth dense", 150), ("rough", 250)):
        rows_ = [m for m in results["memory"] if m["kind"] == kind]
        m = max(rows_, key=lambda m: m["n"])
        rows.append([f"bytes per grain, {kind} ({names[kind]}, {search(m)}), N = {m['n']}",
                     f"≤ {limit}", f"{m['state_bytes_per_grain']:.0f} evolving state "
                     f"({m['engine_bytes_per_grain']:.0f} resident, with the initial scene)",
                     verdict(m["state_bytes_per_grain"] <= limit)])
    reference = fastest(identical_runs(results, "B1 φ=0.30"))
    for scene in ("B3", "B4"):
        runs = identical_runs(results, "B3") if scene == "B3" else [r for r in layers_ if r["scene"] == scene]
        ratio = fastest(runs)["seconds_per_collision"] / reference["seconds_per_collision"]
        rows.append([f"{scene}: time per pair collision over B1's (φ = 0.30, N = {REFERENCE_N})", "≤ 2",
                     f"{g(ratio)} (fastest runs of each)", verdict(ratio <= 2.0)])
    rep = results["replicas"]
    wanted = f"≥ {0.9 * rep['replicas']:.1f}× ({rep['replicas']} cores)"
    if "speedup" in rep:
        rows.append([f"Replicas: {rep['replicas']} B1 gases (φ = 0.30, N = {rep['n']}) in one call, against "
                     "one after another", wanted,
                     f"{rep['speedup']:.2f}× (median of {len(rep['parallel_seconds'])} rounds, "
                     f"{rep['speedup_low']:.2f}× to {rep['speedup_high']:.2f}×; fastest runs "
                     f"{rep['speedup_fastest']:.2f}×; {rep['replicas']} separate processes at once reach "
                     f"{rep['process_speedup']:.2f}× on this machine)",
                     verdict(rep["speedup"] >= 0.9 * rep["replicas"])])
    else:
        rows.append(["Replicas in one call, against one after another", wanted,
                     f"not measured ({rep['skipped']})", verdict(None)])
    o = results["overhead"]
    if "overhead" in o:
        # Interference only ever slows a run, so the fastest runs judge; the pair mean shows the noise.
        noisy = not (2.0 * o["overhead_error"] < 0.02)
        rows.append([f"Python layer on {o['events']} events of B1", "< 2%",
                     f"{o['overhead_fastest']:+.1%} between the fastest runs; pair mean {o['overhead']:+.1%} ± "
                     f"{o['overhead_error']:.1%}",
                     "not judged: the machine's noise exceeds the margin (the instruction count in "
                     "benchmarks/README.md judges it)" if noisy else verdict(o["overhead_fastest"] < 0.02)])
    else:
        rows.append([f"Python layer on {o['events']} events of B1", "< 2%",
                     f"not measured ({o['rust_skipped']})", verdict(None)])
    return rows


def identical_runs(results: dict, label: str) -> list[dict]:
    """Every run of one scene at its defaults, from whichever sections measured it: "B3" (the
    layer section and the default of each B3 knob), or "B1 φ=0.30" and "B1 φ=0.45" at N = 10 976
    (the gas section, and the knob runs that search neighbours as the default does: the default
    cell width on cells, the default's skin on lists)."""
    defaults, curves = results["defaults"], results["knobs"]
    if label == "B3":
        return [r for r in results["layers"] if r["scene"] == "B3"] + [
            r for key in ("contact_time", "crossover_velocity", "root_tolerance") for r in curves[key]
            if r["knob"] == defaults[key]]
    phi = float(label.split("=")[1])
    at_defaults = [r for r in results["gases"] if r["scene"] == "B1" and r["n"] == REFERENCE_N
                   and r.get("packing_fraction") == phi]
    skins = {r["neighbour_skin"] for r in at_defaults}
    widths = [r for r in curves["cell_width"] if r["knob"] == defaults["cell_width"]]
    return at_defaults + [r for r in widths + curves["neighbour_skin"]
                          if r["packing_fraction"] == phi and r["neighbour_skin"] in skins]


def fastest(runs: list[dict]) -> dict:
    """Other work on the machine only ever slows a run, so of identical runs the fastest judges."""
    return min(runs, key=lambda r: r["seconds_per_collision"])


def repeatability(results: dict) -> list[str]:
    """The same scene is measured more than once (B3 at its defaults in each B3 sweep, B1 at
    N = 10 976 with its default cell width): the spread of those rates is this machine's noise."""
    parts = []
    for label in ("B3", "B1 φ=0.30", "B1 φ=0.45"):
        rates = [r["events_per_second"] for r in identical_runs(results, label)]
        if len(rates) > 1:
            shown = label if label == "B3" else f"{label}, N = {REFERENCE_N}"
            parts.append(f"{shown}: {len(rates)} runs, {min(rates):.3g} to {max(rates):.3g} events/s")
    if not parts:
        return []
    return ["Repeatability: identical runs (same scene, same trajectory) in different sections of this "
            "report: " + "; ".join(parts) + ". Differences of this size between single measurements are the "
            "machine's noise, not the engine's; the targets use the fastest of identical runs.", ""]


def write_report(results: dict, out: Path) -> None:
    m, tier = results["machine"], results["tier"]
    lines = [
        "# Speed against error: the standard scenes",
        "",
        f"Tier **{tier['name']}**, {m['date']}, commit `{m['commit'][:12]}`"
        + (" (with uncommitted changes)" if m["uncommitted_changes"] else "") + ".",
        f"Machine: {m['cpu']}, {m['usable_cpus']} usable of {m['logical_cpus']} logical CPUs; "
        f"load average at the start {', '.join(f'{x:.2f}' for x in m['load_average'] or [])} "
        "(other work on the machine lowers the rates: see the CPU share columns); "
        f"Python {m['python']}, {m['system']}"
        + (f"; the engine ran {results['overhead']['pair_test_width']} pair tests at a time"
           if "pair_test_width" in results.get("overhead", {}) else "")
        + f". Wall time of the whole report: {results['seconds']:.0f} s.",
        "",
        f"Every rate is measured after equilibration (B1: {tier['warmup_collisions']} pair collisions per "
        f"grain; B2: {tier['heated_warmup_collisions']}; layers: {g(tier['layer_warmup_cycles'])} drive cycles), "
        "timed with `time.perf_counter()` around `sim.run(...)` (gases: "
        f"{tier['gas_events']} events; layers: {g(tier['layer_cycles'])} cycles), through the public Python API. "
        "The engine runs one trajectory on one core.",
        "",
    ]
    if tier["b4_side"] != 100.0 or tier["b5_length"] != 200.0:
        side = g(tier["b4_side"])
        lines += [f"This tier runs B4 on a {side}σ × {side}σ patch of its 100σ × 100σ "
                  f"plate and B5 in {g(tier['b5_length'])}σ × 12σ of its 200σ × 12σ; the full tier runs both "
                  "whole.", ""]
    if tier["name"] == "smoke":
        lines += ["**Smoke tier: the runs are too short for any of these numbers to mean anything.**", ""]

    lines += repeatability(results)
    lines += ["## Targets", "",
              "The issue's targets are set for the 2-core reference machine; these are measured on the machine above.",
              ""]
    lines += table(["target", "wanted", "measured", ""], targets(results))
    lines += ["Peers for context (elastic monodisperse, N = 10 976, one core of this machine class): "
              "Smallenburg's EDMD 5.2e5 collisions/s at φ = 0.30 and 9.1e5 at φ = 0.45; DynamO 1.3e5 and "
              "1.5e5; DynamO's granular damper 2.3e4 events/s.", ""]

    lines += ["## Standard scenes", "", "Speed:", ""]
    rows = results["gases"] + results["layers"]
    main = [r for r in rows if r["scene"] in ("B3", "B4", "B5")
            or r["n"] in (REFERENCE_N, max(results["sizes"]))]
    lines += table(["scene", "", "N", "neighbours", "events/s", "pair collisions/s", "µs per collision",
                    "cycles/hour", "CPU share"],
                   [[r["scene"], r["variant"], r["n"], search(r), r["events_per_second"], r["collisions_per_second"],
                     r["seconds_per_collision"] * 1e6, r.get("cycles_per_hour"), f"{r['cpu_share']:.2f}"]
                    for r in main])
    lines += ["The error each ran at:", ""]
    lines += table(["scene", "", "N", "energy drift", "\\|Δp\\| per collision", "T − 1", "largest pair overlap",
                    "largest wall overlap", "largest plate gap", "protected fraction"],
                   [[r["scene"], r["variant"], r["n"],
                     r["energy_drift"] if r["scene"] == "B1" else None,
                     r["momentum_change_per_collision"] if r["scene"] in ("B1", "B2") else None,
                     (f"{r['temperature'] - 1:+.4f} ± {r['temperature_error']:.4f}" if r["scene"] == "B2" else "—"),
                     r["largest_pair_overlap"],
                     r["largest_wall_overlap"] if r["scene"] not in ("B1", "B2") else None,
                     r["largest_plate_gap"] if r["scene"] not in ("B1", "B2") else None,
                     r["protected_fraction"] if r["scene"] != "B1" else None] for r in main])

    lines += ["## Rate against N", "", "![rate against N](rate_vs_n.png)", ""]
    if results["growth"]:
        sizes = tier["growth_sizes"]
        lines += [f"Cost growth, paired: each series' {sizes[0]}- and {sizes[1]}-grain gases, kept "
                  "running after their measurements below, take turns at timed stretches of "
                  f"{results['growth'][0]['events_per_stretch']} events, so a slow moment of the machine slows "
                  "both sides of a pair; the larger gas goes first in every other pair, and the targets "
                  "use the median ratio.", ""]
        lines += table(["scene", "", "collisions/s ratio, median", "lowest", "highest", "pairs"],
                       [[r["scene"], r["variant"], g(r["median"]), g(r["low"]), g(r["high"]), len(r["ratios"])]
                        for r in results["growth"]])
    lines += table(["scene", "", "N", "neighbours", "events/s", "pair collisions/s", "µs per collision",
                    "energy drift", "largest pair overlap", "CPU share"],
                   [[r["scene"], r["variant"], r["n"], search(r), r["events_per_second"], r["collisions_per_second"],
                     r["seconds_per_collision"] * 1e6, r["energy_drift"] if r["scene"] == "B1" else None,
                     r["largest_pair_overlap"], f"{r['cpu_share']:.2f}"]
                    for r in sorted(results["gases"], key=lambda r: (r["scene"], r["variant"], r["n"]))])

    lines += ["## Memory", "",
              "Resident memory (VmRSS in /proc/self/status), each size in a fresh Python process: *engine* is the "
              "growth from the built scene to the simulation built and run for two events per grain (every "
              "structure touched; this includes the engine's own copy of the scene), *scene* the growth from "
              "before to after building the scene in Python, *peak* the growth of the high-water mark (VmHWM) over "
              "the resident memory at the start; *state* is the engine's own count of the evolving state it holds "
              "(`sim.bytes_per_grain`: grain arrays, events, queue, cell lists, id maps), which the targets are "
              "set for; the resident growth adds the scene the simulation keeps as it started (`sim.scene`) and "
              "the allocator's rounding. "
              "Smooth is B1 at φ = 0.30 (on cells), smooth dense B1 at φ = 0.45 (on neighbour lists, which add "
              "their rows and centres); rough is B4's layer (Γ = 3, f* = 0.27, 6 deep, grains with angular "
              "velocities) on a square plate sized for N.", ""]
    lines += table(["", "N", "neighbours", "state bytes/grain", "engine bytes/grain", "scene bytes/grain",
                    "peak bytes/grain"],
                   [[mm["kind"], mm["n"], search(mm), f"{mm['state_bytes_per_grain']:.0f}",
                     f"{mm['engine_bytes_per_grain']:.0f}",
                     f"{mm['scene_bytes_per_grain']:.0f}", f"{mm['peak_bytes_per_grain']:.0f}"]
                    for mm in results["memory"]])
    for kind in ("smooth", "smooth dense", "rough"):
        series = sorted((mm for mm in results["memory"] if mm["kind"] == kind), key=lambda mm: mm["n"])
        if len(series) >= 2 and series[-1]["n"] >= 2 * series[-2]["n"]:
            a, b = series[-2], series[-1]
            slope = (b["engine_bytes_per_grain"] * b["n"] - a["engine_bytes_per_grain"] * a["n"]) / (b["n"] - a["n"])
            lines += [f"Marginal cost, {kind}, between N = {a['n']} and {b['n']}: {slope:.0f} bytes per added grain.",
                      ""]

    lines += ["## Speed against error, one knob at a time", ""]
    curves = results["knobs"]
    knob_text = {
        "contact_time": (
            "### Collapse protection t_c (B3)",
            "A collision within t_c of either grain's previous one is made elastic and smooth (the TC model), "
            "and a grain resting on the plate is lifted at ½(g + max|z̈_p|)·t_c. Error: the fraction of pair "
            "collisions made elastic, and the change of the cycle-averaged kinetic energy per grain against "
            "the smallest t_c (± the standard error of per-cycle means).",
            "t_c"),
        "crossover_velocity": (
            "### Restitution crossover v_c (B3)",
            "e(v_n) = max[e0, 1 − (1 − e0)(|v_n|/v_c)^{3/4}] for grain–grain and grain–wall contacts alike: a "
            "larger v_c makes more slow impacts nearly elastic, which keeps the layer from collapse at less cost "
            "but moves the model away from a constant e0. Error: as for t_c, against the smallest v_c.",
            "v_c"),
        "root_tolerance": (
            "### Plate root tolerance (B3)",
            "The gap below which a grain touches the plate: where the first-root solver stops. Error: the "
            "largest gap left at a plate contact (`largest_plate_gap`, bounded by the tolerance), the largest "
            "overlap at a wall contact, and the kinetic energy against the smallest tolerance.",
            "tolerance"),
    }
    for key, (heading, text, name) in knob_text.items():
        lines += [heading, "", text, "", f"![{key}](knob_{key}.png)", ""]
        lines += table([name, "events/s", "cycles/hour", "events per cycle", "protected fraction",
                        "resting lifts", "⟨E_kin⟩ per grain", "⟨E_kin⟩ / ref − 1", "largest plate gap",
                        "largest wall overlap", "CPU share"],
                       [[f"{r['knob']:g}", r["events_per_second"], r["cycles_per_hour"], r["events"] / r["cycles"],
                         r["protected_fraction"], r["resting_lifts"],
                         f"{r['kinetic_per_grain']:.4g} ± {g(r['kinetic_per_grain_error'], 2)}",
                         r["kinetic_deviation"], r["largest_plate_gap"], r["largest_wall_overlap"],
                         f"{r['cpu_share']:.2f}"]
                        for r in curves[key]])
    lines += ["### Cell width (B1)", "",
              f"Cells at least this many diameters wide, on B1 at N = {REFERENCE_N}: wider cells cross less often "
              "and test more pairs. The error is unchanged by construction (the same collisions are found either "
              "way); the energy drift and the largest overlap are shown to confirm it.", "",
              "![cell width](knob_cell_width.png)", ""]
    lines += table(["φ", "cell width", "events/s", "pair collisions/s", "cell crossings per collision",
                    "energy drift", "largest pair overlap", "CPU share"],
                   [[f"{r['packing_fraction']:.2f}", f"{r['knob']:g}", r["events_per_second"],
                     r["collisions_per_second"], r["cell_crossings"] / r["pair_collisions"],
                     r["energy_drift"], r["largest_pair_overlap"], f"{r['cpu_share']:.2f}"]
                    for r in curves["cell_width"]])
    lines += ["### Neighbour-list skin (B1)", "",
              f"Neighbour lists instead of cells (`scene.with_numerics(neighbour_skin=…)`), on B1 at N = {REFERENCE_N}: "
              "each grain is tested only against the grains within a diameter and two skins of where its list was "
              "built, and its list is built again when it has moved a skin; wider skins mean longer lists built "
              "less often. Skin 0 is cells. By default the engine takes 0.3 in a periodic box at φ ≥ 1/3 and cells "
              "below. The trajectory differs from the cells' by round-off only (the same collisions are found); the "
              "energy drift and the largest overlap are shown to confirm it.", "",
              "![neighbour-list skin](knob_neighbour_skin.png)", ""]
    lines += table(["φ", "skin", "events/s", "pair collisions/s", "rebuilds per collision", "energy drift",
                    "largest pair overlap", "bytes per grain", "CPU share"],
                   [[f"{r['packing_fraction']:.2f}", f"{r['knob']:g}", r["events_per_second"],
                     r["collisions_per_second"],
                     (r["list_rebuilds"] if r["knob"] else r["cell_crossings"]) / r["pair_collisions"],
                     r["energy_drift"], r["largest_pair_overlap"], r.get("bytes_per_grain"),
                     f"{r['cpu_share']:.2f}"]
                    for r in curves["neighbour_skin"]])

    o = results["overhead"]
    lines += ["## The Python layer", "",
              f"B1 at φ = 0.30, N = {o['n']}: {o['warmup_events']} warm-up events and then {o['events']} timed "
              "events from the same scene TOML (`scene.to_toml()`), once by `sim.run(events=...)` and once by "
              "the Rust example `crates/granular-core/examples/rate.rs` (`Scene::from_toml`, "
              "`Simulation::advance`), each in a fresh process"
              + ("" if o.get("cpu") is None else f" pinned to CPU {o['cpu']}") + ", in "
              f"{len(o['python_seconds'])} alternating pairs of runs. Other work on the machine only slows a "
              "run, so the fastest run of each side is compared; each pair also gives a ratio of times, whose "
              "mean ± its standard error shows how noisy the machine was. The fastest runs:",
              ""]
    rows = [["Python", g(min(o["python_seconds"]), 4), g(o["python_events_per_second"])]]
    if "overhead" in o:
        rows.append(["Rust", g(min(o["rust_seconds"]), 4), g(o["rust_events_per_second"])])
        lines += table(["run from", "seconds", "events/s"], rows)
        lines += [f"The Python layer adds {o['overhead_fastest']:+.2%} between the fastest runs "
                  f"(pair mean {o['overhead']:+.2%} ± {o['overhead_error']:.2%}; every run: Python "
                  f"{', '.join(f'{s:.3f}' for s in o['python_seconds'])} s; "
                  f"Rust {', '.join(f'{s:.3f}' for s in o['rust_seconds'])} s). Both sides followed the same "
                  "trajectory (equal pair collisions in the timed run): "
                  f"{'yes' if o['same_trajectory'] else 'no'}.", ""]
    else:
        lines += table(["run from", "seconds", "events/s"], rows)
        lines += [f"Rust not run: {o['rust_skipped']}.", ""]

    rep = results["replicas"]
    lines += ["## Replicas", "",
              f"{rep['replicas']} B1 gases at φ = 0.30 of {rep['n']} grains each (seeds 1 to {rep['replicas']}), "
              f"equilibrated and run once on the thread pool untimed, then in each round {rep['events']} events of "
              "each: one after another by "
              "`sim.run(events=...)` and all at once by `gr.run_replicas(sims, events=...)` (the engine's "
              "thread pool, a free thread taking the next chunk of the replica that has waited longest), the "
              "two taking turns at going first. Each replica follows "
              "the same trajectory either way; a round's speed-up is the first time over the second.", ""]
    if "speedup" in rep:
        lines += table(["round", "first", "one after another (s)", "all at once (s)", "speed-up"],
                       [[k + 1, first, g(a, 4), g(b, 4), f"{a / b:.2f}×"]
                        for k, (first, a, b) in enumerate(zip(rep["first_side"], rep["sequential_seconds"],
                                                              rep["parallel_seconds"], strict=True))])
        lines += [f"Median of the rounds: **{rep['speedup']:.2f}×** (the target's figure); fastest of each side: "
                  f"{rep['speedup_fastest']:.2f}×.", ""]
        lines += table(["measured after round", "one process alone (s)", f"{rep['replicas']} processes at once (s)",
                        "their speed-up"],
                       [[after, g(c, 4), g(d, 4), f"{rep['replicas'] * c / d:.2f}×"]
                        for after, c, d in zip(rep["process_after_round"], rep["process_alone_seconds"],
                                               rep["process_together_seconds"], strict=True)])
        lines += [f"What the machine gives to work that shares nothing, measured between the rounds: the same run "
                  f"({rep['events']} events of seed 1's equilibrated state after {rep['n']} warm-up events, from "
                  f"its TOML) in one process alone and in {rep['replicas']} processes at once, which warm up first "
                  "and start their timed runs together (the slowest of them counts); throughput over the lone "
                  f"process's, median of the {len(rep['process_alone_seconds'])} measurements: "
                  f"**{rep['process_speedup']:.2f}×**, the most any parallel code reaches here.", ""]
    else:
        lines += [f"Not measured: {rep['skipped']}.", ""]

    lines += ["## What the columns mean", "",
              "- **events/s**: events of every kind (pair, plate and wall collisions, cell crossings, stale "
              "pair events predicted again, heating kicks) per second of wall time.",
              "- **pair collisions/s**, **µs per collision**: grain–grain collisions only; the time per "
              "collision charges every other event to the collisions.",
              "- **cycles/hour**: drive cycles simulated per hour of wall time.",
              "- **CPU share**: CPU time of this process over wall time in the timed run; below 1 when other "
              "work took the core for a while, and the rate is then low by at least that factor (sharing the "
              "machine also costs cache).",
              "- **energy drift**: relative change of the kinetic energy over the timed run (B1 is elastic, so "
              "anything but round-off is an error; for the others it is not a drift and is not shown).",
              "- **\\|Δp\\| per collision**: \\|P_end − P_start\\| / pair collisions over the timed run, "
              "P = Σ m v from "
              "`sim.momentum()` (in m√(gσ)); conserved in the periodic gases (the heating kicks come in opposite "
              "pairs). \\|ΔL\\| is not shown: in a periodic box angular momentum is not conserved.",
              "- **T − 1**: mean of T = m⟨v²⟩/3 over ten readings in the timed run, minus the temperature 1 the "
              "B2 preset's heating is set for (from van Noije–Ernst's a₂ and Enskog's collision frequency), ± "
              "the standard error of the readings; it measures the kinetic theory the preset uses as much as "
              "the engine.",
              "- **largest pair overlap**, **largest wall overlap**: the deepest overlap at any contact since "
              "t = 0 (warm-up included), in σ (`sim.diagnostics`).",
              "- **largest plate gap**: the largest gap left at a plate contact, the plate solver's residual, in σ.",
              "- **protected fraction**: pair collisions made elastic and smooth by collapse protection, over "
              "pair collisions, in the timed run.",
              "- **⟨E_kin⟩ per grain**: kinetic energy (translational and rotational) per grain, averaged over "
              f"{tier['readings_per_cycle']} readings per timed cycle, in m g σ, ± the standard error of the "
              "per-cycle means; **⟨E_kin⟩ / ref − 1** compares it with the first row of its table (the smallest "
              "knob value).",
              ""]
    (out / "report.md").write_text("\n".join(lines))


# ----------------------------------------------------------------------------------- main

def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=REPOSITORY / "benchmarks" / "report",
                        help="folder for report.md, the PNGs and results.json (default benchmarks/report)")
    parser.add_argument("--quick", action="store_true", help="sizes up to 10⁴ and short runs (a few minutes)")
    parser.add_argument("--smoke", action="store_true",
                        help="the shortest runs that exercise every part (seconds; numbers meaningless)")
    parser.add_argument("--sizes", type=str, default=None,
                        help="grain numbers of the B1 and B2 series, e.g. 1e3,1e4,1e5,1e6 (default by tier)")
    parser.add_argument("--skip-rust", action="store_true",
                        help="do not build and run the Rust example (the Python layer is then not compared)")
    parser.add_argument("--memory-probe", nargs=2, metavar=("KIND", "N"), help=argparse.SUPPRESS)
    parser.add_argument("--python-rate", nargs=3, metavar=("SCENE", "WARMUP", "EVENTS"), help=argparse.SUPPRESS)
    parser.add_argument("--on-signal", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    if args.memory_probe:
        kind, n = args.memory_probe
        print(json.dumps(memory_probe(kind, int(float(n)))))
        return 0
    if args.python_rate:
        path, warmup, events = args.python_rate
        print(json.dumps(python_rate(path, int(warmup), int(events), args.on_signal)))
        return 0

    tier = TIERS["smoke" if args.smoke else "quick" if args.quick else "full"]
    if args.sizes:
        try:
            sizes = tuple(sorted({int(float(s)) for s in args.sizes.split(",") if s.strip()}))
        except ValueError:
            parser.error(f"--sizes {args.sizes!r}: must be numbers separated by commas, e.g. 1e3,1e4")
        if not sizes or min(sizes) < 2:
            parser.error(f"--sizes {args.sizes!r}: each size must be at least 2 grains")
        tier = replace(tier, sizes=sizes)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)

    started = time.perf_counter()
    results = {"tier": asdict(tier), "sizes": list(tier.sizes), "machine": machine()}
    say(f"granular benchmark report, tier {tier.name}, sizes {list(tier.sizes)}, "
        f"on {results['machine']['cpu']} ({results['machine']['usable_cpus']} CPUs)")
    say("-- B1 and B2 against N")
    results["gases"], results["growth"] = gases(tier, tier.sizes)
    say("-- vibrated layers B3, B4, B5")
    results["layers"] = layers(tier)
    say("-- knobs")
    results["knobs"] = knobs(tier)
    base = b3()
    results["defaults"] = {"contact_time": base.collapse["contact_time"],
                           "crossover_velocity": base.grain_grain["crossover_velocity"],
                           "root_tolerance": base.numerics["root_tolerance"],
                           "cell_width": base.numerics["cell_width"]}
    say("-- memory per grain")
    results["memory"] = memory(tier.sizes)
    say("-- the Python layer")
    results["overhead"] = python_overhead(tier, args.skip_rust)
    say("-- replicas")
    results["replicas"] = replicas(tier)
    results["seconds"] = time.perf_counter() - started

    pictures = figures(results, out)
    (out / "results.json").write_text(json.dumps(results, indent=1, default=float))
    write_report(results, out)
    say(f"wrote {out / 'report.md'}, {', '.join(pictures)} and results.json in {results['seconds']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
