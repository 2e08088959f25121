"""A small vibrated layer, end to end: ``python -m granular demo`` or ``granular demo``.

Builds a 40σ × 6σ layer, 4 grains deep (960 grains), on a plate shaken at Γ = 3, f* = 0.3,
with e0 = 0.7, μ = 0.5, β0 = 0.35; runs it for 10 drive cycles; prints counters, speed,
energy and the largest overlap; writes ``side_view.png`` (x–z view of the grains and the
plate) and ``snapshot.parquet`` into the output folder. Units: σ = m = g = 1.
"""

from __future__ import annotations

import time as _time
from pathlib import Path

from ._files import atomic_file
from .scene import Scene
from .simulation import Simulation
from .snapshot import Snapshot

#: The demo layer (keyword arguments of Scene.vibrated_layer).
LAYER = dict(lx=40.0, ly=6.0, depth=4.0, gamma=3.0, f_star=0.3, restitution=0.7, friction=0.5, beta0=0.35, seed=1)
#: Drive cycles the demo runs.
CYCLES = 10.0


def side_view(snap: Snapshot, path: str | Path, title: str | None = None) -> Path:
    """Writes an x–z view of ``snap`` to ``path`` (PNG): each grain a circle of its diameter
    (σ), coloured by y, and the plate as a line at its height; equal aspect."""
    from matplotlib.collections import EllipseCollection
    from matplotlib.figure import Figure

    lx, ly, _ = snap.box_size
    x, y, z = snap.positions.T
    top = max(float(z.max() + snap.diameters.max()), snap.plate_height + 2.0)
    bottom = min(snap.plate_height, 0.0) - 1.0
    width = 12.0
    height = max(2.0, min(8.0, width * (top - bottom) / lx + 1.0))
    # A bare Figure draws with Agg whatever pyplot backend the caller has.
    fig = Figure(figsize=(width, height), dpi=120)
    ax = fig.add_subplot()
    circles = EllipseCollection(
        snap.diameters, snap.diameters, 0.0, units="xy", offsets=snap.positions[:, [0, 2]],
        offset_transform=ax.transData, cmap="viridis", edgecolors="k", linewidths=0.2,
    )
    circles.set_array(y)
    circles.set_clim(0.0, ly)
    ax.add_collection(circles)
    ax.axhline(snap.plate_height, color="firebrick", linewidth=2.0, label="plate")
    ax.set_xlim(0.0, lx)
    ax.set_ylim(bottom, top)
    ax.set_aspect("equal")
    ax.set_xlabel("x / σ")
    ax.set_ylabel("z / σ")
    cycles = "" if snap.cycles is None else f", {snap.cycles:.2f} cycles"
    ax.set_title(title or f"side view at t = {snap.time:.2f} √(σ/g){cycles}")
    fig.colorbar(circles, ax=ax, label="y / σ", fraction=0.03, pad=0.01)
    fig.tight_layout()
    path = Path(path)
    with atomic_file(path, binary=True) as handle:
        fig.savefig(handle, format=path.suffix.lstrip(".") or "png")
    return path


def main(out: str | Path = "out", cycles: float = CYCLES, gamma: float = LAYER["gamma"],
         f_star: float = LAYER["f_star"], seed: int = LAYER["seed"], progress: bool = True) -> dict:
    """Runs the demo layer for ``cycles`` drive cycles and writes ``out/side_view.png`` and
    ``out/snapshot.parquet``. Returns a summary dict (counters, events_per_second,
    kinetic_energy in m g σ, largest_overlap in σ, and the paths written)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scene = Scene.vibrated_layer(**{**LAYER, "gamma": gamma, "f_star": f_star, "seed": seed})
    print(scene)
    sim = Simulation(scene)
    start = _time.perf_counter()
    sim.run(cycles=cycles, progress=progress)
    elapsed = _time.perf_counter() - start
    counters = sim.counters
    rate = counters["events"] / elapsed if elapsed > 0 else float("inf")
    translational, rotational = sim.kinetic_energy()
    overlap, i, j = sim.largest_overlap()
    print(f"ran {sim.cycles:.2f} cycles (t = {sim.time:.3f} √(σ/g)) in {elapsed:.2f} s")
    for name, value in counters.items():
        print(f"  {name:22s} {value:>12,d}")
    print(f"  {'events per second':22s} {rate:>12,.0f}")
    print(f"kinetic energy per grain: translational {translational / sim.n:.4g}, "
          f"rotational {rotational / sim.n:.4g} (m g σ)")
    now = f"{overlap:.3e} σ (grains {i}, {j})" if overlap > 0 else "none"
    print(f"largest overlap now: {now}; largest at contact: {sim.diagnostics['largest_pair_overlap']:.3e} σ")
    snap = sim.snapshot()
    png = side_view(snap, out / "side_view.png")
    parquet = out / "snapshot.parquet"
    snap.to_parquet(parquet)
    print(f"wrote {png} and {parquet}")
    return {
        "counters": counters,
        "events_per_second": rate,
        "kinetic_energy": (translational, rotational),
        "largest_overlap": overlap,
        "side_view": png,
        "snapshot": parquet,
    }


if __name__ == "__main__":
    main()
