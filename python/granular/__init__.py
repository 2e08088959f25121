"""granular: event-driven simulation of frictional, inelastic hard spheres.

Vibrated layers, granular gases and shaken mixtures, simulated exactly between collisions by
a Rust engine. Units everywhere: grain diameter σ = 1, grain mass m = 1, gravity g = 1, so
lengths are in σ, velocities in √(gσ) and times in √(σ/g).

    >>> import granular as gr
    >>> scene = gr.Scene.vibrated_layer(lx=40, ly=6, depth=4, gamma=3.0, f_star=0.3)
    >>> sim = gr.Simulation(scene)
    >>> sim.run(cycles=2)
    >>> snap = sim.snapshot()

Scenes vary by builders that return new scenes: schedules (:class:`Change`,
:func:`gamma_ramp`), per-species materials, white-noise heating and collapse protection;
``granular.theory`` holds the kinetic-theory values the gas presets are built on.

    >>> mixture = gr.Scene.vibrated_layer(container="cylinder", diameter=30, depth=2,
    ...                                   species=[gr.Species(1.0), gr.Species(1.5, density=0.5)],
    ...                                   composition=[0.8, 0.2])
    >>> ramped = mixture.with_schedule(gr.gamma_ramp(3.0, 4.0, 0.25, every_cycles=50))

Measuring: ``granular.observables`` (fields by height and on a horizontal grid, scaled
velocity histograms, pair correlations, all computed in the engine) and
:meth:`Scene.dense_packing` (dense gases and layers grown without overlap).

Data: ``granular.dataset`` (the Parquet dataset a run writes: :class:`DatasetWriter`,
:func:`read_dataset`), ``granular.export`` (LAMMPS dumps for OVITO, VTK files for
ParaView) and ``granular.units`` (SI and back, the drive's parametrizations).

Many runs: :func:`run_replicas` advances several simulations in parallel in one call, and
:func:`sweep` runs a grid of parameter points into one resumable Parquet dataset, here or
on any ``concurrent.futures`` executor (a Dask cluster's included).
"""

from importlib.metadata import PackageNotFoundError, version as _version

from . import dataset, export, observables, packing, replicas, schedule, sweeps, theory, units
from ._files import WriteError
from ._granular import CheckpointError, RunError, SceneError
from .dataset import DatasetWriter, read_dataset
from .scene import Scene, Species
from .schedule import Change, gamma_ramp
from .replicas import run_replicas
from .simulation import Simulation
from .snapshot import Snapshot
from .sweeps import SweepError, SweepResult, read_sweep, sweep
from .units import Units

try:
    __version__ = _version("granular")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0+unknown"

__all__ = [
    "Scene", "Species", "Change", "gamma_ramp", "Simulation", "Snapshot", "SceneError", "RunError",
    "CheckpointError", "WriteError", "DatasetWriter", "read_dataset", "Units", "dataset", "export",
    "observables", "packing", "schedule", "theory", "units", "__version__", "run_replicas", "replicas",
    "sweep", "read_sweep", "SweepResult", "SweepError", "sweeps",
]
