"""Observables of a run, computed in the engine: fields by height (:class:`SlabFields`), fields
on a horizontal grid (:class:`HorizontalFields`), histograms of a velocity component scaled by
the local temperature (:class:`VelocityHistogram`), pair statistics by separation
(:class:`PairCorrelation`) and collision rates by height and drive phase
(:class:`CollisionRates`, from the collision record).

Each is an accumulator: build it with its bins, ``add`` frames one at a time — a
:class:`granular.Simulation` (its state now), a :class:`granular.Snapshot`, or the dict of
arrays a native snapshot is — and read the averages over every frame added, as often as
wanted, as numpy arrays or as a ``pyarrow.Table`` (:meth:`to_table`). No Python loop runs
over grains: the engine sums in parallel, without the GIL, and its results do not depend on
the number of threads.

    >>> slabs = gr.observables.SlabFields(dz=0.5, z_max=20.0, phase_bins=8)
    >>> for _ in range(100):
    ...     sim.run(cycles=0.125)
    ...     slabs.add(sim)
    >>> slabs.temperature            # (8, 40): by drive phase, then by height

or, the same numbers without a Python call per sample, strobed by the engine:

    >>> sim.sample(slabs, cycles=100, phases=[k / 8 for k in range(8)])

A frame's periodic axes (minimum images, wrapping) and the grains' inertia factors
K = 4I/(mσ²) come from its scene: a simulation's, or the one a snapshot carries. A snapshot
without its scene needs ``add(snapshot, periodic=(x, y, z))`` and takes its grains for
uniform spheres (K = 2/5).

Every accumulator travels whole: pickling, :func:`copy.deepcopy` and checkpoints
(``sim.save(path, observe={"slabs": slabs})``, restored as ``sim.observers``) carry its exact
sums, so that a copy, or a run resumed from a checkpoint, goes on averaging bit for bit as if
it had never stopped.

Heights are measured from the plate (``height="above_plate"``, the default, which follows
the plate through the drive cycle; without a plate it is z itself) or as stored
(``height="absolute"``). A bad bin or argument raises :class:`granular.SceneError` (a
``ValueError``) naming the argument and the value.

Units: σ = 1, m = 1 (the reference grain's diameter and mass), g = 1: lengths in σ,
velocities in √(gσ), angular velocities in √(g/σ), times in √(σ/g), masses in m, momenta in
m√(gσ), temperatures (energies) in m g σ.
"""

from __future__ import annotations

import base64
import json
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import fields as _dataclass_fields
from typing import Any

import numpy as np

from . import _granular
from ._args import flag as _flag, integer as _int, real as _float
from ._granular import SceneError
from .simulation import Simulation
from .snapshot import Snapshot

__all__ = ["SlabFields", "HorizontalFields", "VelocityHistogram", "PairCorrelation", "CollisionRates"]

#: The height scales.
HEIGHTS = ("above_plate", "absolute")

#: The components a velocity histogram takes.
COMPONENTS = ("x", "y", "z", "horizontal")

_SNAPSHOT_KEYS = tuple(f.name for f in _dataclass_fields(Snapshot))
_REQUIRED_KEYS = tuple(k for k in _SNAPSHOT_KEYS if k not in ("angular_velocities", "scene_json"))

#: The last scene read from a snapshot's JSON, (text, native scene): snapshots of one run
#: share it, and reading it again for every frame would cost as much as the frame.
_scene_cache: tuple[str, _granular.Scene] | None = None


def _native_scene(text: str) -> _granular.Scene:
    global _scene_cache
    if _scene_cache is None or not (_scene_cache[0] is text or _scene_cache[0] == text):
        _scene_cache = (text, _granular.Scene.from_json(text))
    return _scene_cache[1]


def _periodic(value: Any) -> tuple[bool, bool, bool]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 3:
        raise SceneError(f"invalid periodic = {value!r}: must be (x, y, z), each True or False")
    return tuple(_flag(f"periodic[{k}]", p) for k, p in enumerate(value))


def _snapshot(value: Mapping) -> Snapshot:
    """A snapshot from the dict of arrays a native snapshot is (scene_json optional)."""
    missing = [k for k in _REQUIRED_KEYS if k not in value]
    if missing:
        raise SceneError(f"invalid snapshot: the dict lacks {', '.join(missing)}")
    return Snapshot(**{k: value[k] for k in _SNAPSHOT_KEYS if k in value})


def frame(source: Any, periodic: Any = None) -> _granular.Frame:
    """One configuration copied into the engine, ready to be added to several observables: a
    simulation's state now, a :class:`Snapshot` or a snapshot dict. ``periodic`` (x, y, z)
    overrides a snapshot's scene, and is needed without one."""
    if isinstance(source, _granular.Frame):
        if periodic is not None:
            raise SceneError(f"invalid periodic = {periodic!r}: a frame's periodic axes are fixed")
        return source
    if isinstance(source, Simulation):
        source = source._native
    if isinstance(source, _granular.Simulation):
        if periodic is not None:
            raise SceneError(f"invalid periodic = {periodic!r}: a simulation's periodic axes are "
                             "those of its scene")
        return _granular.Frame.of_simulation(source)
    if isinstance(source, Mapping):
        source = _snapshot(source)
    if not isinstance(source, Snapshot):
        raise TypeError(f"add() takes a granular.Simulation, a granular.Snapshot or a snapshot dict, "
                        f"not {type(source).__name__}")
    scene = None if source.scene_json is None else _native_scene(source.scene_json)
    return _granular.Frame.of_snapshot(
        time=source.time, cycles=source.cycles, phase=source.phase, plate_height=source.plate_height,
        plate_velocity=source.plate_velocity, box_size=source.box_size, ids=source.ids,
        species=source.species, diameters=source.diameters, masses=source.masses,
        positions=source.positions, velocities=source.velocities,
        angular_velocities=source.angular_velocities, scene=scene,
        periodic=None if periodic is None else _periodic(periodic),
    )


def _height(value: Any) -> str:
    if not isinstance(value, str):
        raise SceneError(f"invalid height = {value!r}: must be one of {', '.join(HEIGHTS)}")
    return value


def _vector(name: str, value: Any) -> tuple[float, float, float]:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 3:
        raise SceneError(f"invalid {name} = {value!r}: must be (x, y, z), three numbers")
    return tuple(_float(f"{name}[{k}]", x) for k, x in enumerate(value))


def _centres(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return 0.5 * (lo + hi)


def _edges(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.append(lo, hi[-1:])


def _table(columns: dict[str, Any], metadata: dict[str, Any]):
    import pyarrow as pa

    table = pa.table({name: pa.array(np.ravel(values)) for name, values in columns.items()})
    return table.replace_schema_metadata(
        {k: v if isinstance(v, str) else json.dumps(v) for k, v in metadata.items()})


class _Saved:
    """What every accumulator shares: it travels whole. Pickling, :func:`copy.copy` and
    :func:`copy.deepcopy` (both give an independent accumulator) and checkpoints
    (:meth:`granular.Simulation.save`) carry the engine's state as bytes, every sum exact, so
    that the copy reads the same averages, bit for bit, and goes on adding frames exactly as
    the original would have: a run resumed from a checkpoint averages as if it had never
    stopped. Bytes that are not such a state raise :class:`granular.SceneError` naming what
    is wrong, before anything is replaced."""

    __slots__ = ()

    #: The native class whose ``from_bytes`` reads the state back.
    _NATIVE: Any = None

    def __getstate__(self) -> dict:
        return {"state": self._native.to_bytes()}

    def __setstate__(self, state: dict) -> None:
        self._restore(self._NATIVE.from_bytes(state["state"]), state)

    @property
    def _spec(self) -> dict:
        """The bins as the constructor's arguments, as the engine holds them."""
        return self._native.spec


class _Accumulator(_Saved):
    """What every observable of frames shares: adding frames, and read-outs cached until the
    next add."""

    __slots__ = ("_native", "_cache")

    def __init__(self, native: Any):
        self._native = native
        self._cache: dict | None = None

    def _restore(self, native: Any, state: dict) -> None:
        self._native = native
        self._cache = None

    def add(self, source: Any, *, periodic: Any = None) -> None:
        """Adds one frame: a :class:`granular.Simulation` (its state now), a
        :class:`granular.Snapshot`, a snapshot dict or a :func:`frame`. ``periodic`` = (x, y, z) gives which
        axes wrap for a snapshot (by default those of its scene; required without one).
        Raises :class:`granular.SceneError` naming a bad entry (``positions[12, 2]``, ``phase``)."""
        self._native.add(frame(source, periodic))
        self._cache = None

    def _fields(self) -> dict:
        if self._cache is None:
            cache = self._native.fields()
            for array in cache.values():
                array.flags.writeable = False
            self._cache = cache
        return self._cache

    def _get(self, name: str) -> np.ndarray:
        return self._fields()[name]


class SlabFields(_Accumulator):
    """Fields by height in horizontal slabs, resolved by drive phase, averaged over frames
    (the seed's eqs. 6.1–6.4).

    Parameters
    ----------
    dz : slab thickness, σ (> 0).
    z_max, z_min : the heights [z_min, z_max) covered, σ; the last slab ends at or above
        z_max when the range is not a whole number of slabs.
    phase_bins : equal bins of the drive phase in [0, 1); 1 averages over the whole cycle.
    height : "above_plate" (the default) or "absolute".

    Read-outs are arrays shaped (phase_bins, n_z), by phase bin then height (NaN where no
    sample fell): :attr:`volume_fraction` ν, the volume of grains in the slab (each sphere cut
    exactly by the slab's faces) over the slab's volume A·dz, A = Lx·Ly; :attr:`number` of
    grain centres per frame; :attr:`velocity` u = Σmv/Σm, shaped (phase_bins, n_z, 3);
    :attr:`temperature` T = Σm|v − u|²/(3N), :attr:`temperature_horizontal`
    Σm[(vx − ux)² + (vy − uy)²]/(2N), :attr:`temperature_vertical` Σm(vz − uz)²/N and
    :attr:`temperature_rotational` ΣI|ω|²/(3N) (NaN for smooth grains), over the N grain
    samples whose centre is in the slab: mean fluctuation energies per grain, in m g σ.
    """

    __slots__ = ()
    _NATIVE = _granular.SlabFields

    def __init__(self, *, dz: float, z_max: float, z_min: float = 0.0, phase_bins: int = 1,
                 height: str = "above_plate"):
        super().__init__(_granular.SlabFields(
            dz=_float("dz", dz), z_min=_float("z_min", z_min), z_max=_float("z_max", z_max),
            phase_bins=_int("phase_bins", phase_bins, 0, 2**63 - 1), height=_height(height)))

    @property
    def n_z(self) -> int:
        """Number of height bins."""
        return self._native.n_z

    @property
    def phase_bins(self) -> int:
        """Number of phase bins."""
        return self._native.phase_bins

    @property
    def z(self) -> np.ndarray:
        """Centres of the height bins, (n_z,), σ."""
        return _centres(self._get("z_lo"), self._get("z_hi"))

    @property
    def z_edges(self) -> np.ndarray:
        """Edges of the height bins, (n_z + 1,), σ."""
        return _edges(self._get("z_lo"), self._get("z_hi"))

    @property
    def phase(self) -> np.ndarray:
        """Centres of the phase bins, (phase_bins,), in drive cycles."""
        return _centres(self._get("phase_lo"), self._get("phase_hi"))

    @property
    def phase_edges(self) -> np.ndarray:
        """Edges of the phase bins, (phase_bins + 1,)."""
        return _edges(self._get("phase_lo"), self._get("phase_hi"))

    @property
    def frames(self) -> np.ndarray:
        """Frames added to each phase bin, (phase_bins,) uint64."""
        return self._get("frames")

    @property
    def grain_samples(self) -> np.ndarray:
        """Grain centres counted in each bin over all frames, (phase_bins, n_z) uint64."""
        return self._get("grain_samples")

    @property
    def number(self) -> np.ndarray:
        """Mean number of grain centres in each bin per frame, (phase_bins, n_z)."""
        return self._get("number")

    @property
    def volume_fraction(self) -> np.ndarray:
        """ν, grain volume over slab volume, mean per frame, (phase_bins, n_z)."""
        return self._get("volume_fraction")

    @property
    def velocity(self) -> np.ndarray:
        """Mass-weighted mean velocity u, (phase_bins, n_z, 3), √(gσ)."""
        return self._get("velocity")

    @property
    def temperature(self) -> np.ndarray:
        """T = m⟨|v − u|²⟩/3, (phase_bins, n_z), m g σ."""
        return self._get("temperature")

    @property
    def temperature_horizontal(self) -> np.ndarray:
        """T_x = m⟨(vx − ux)² + (vy − uy)²⟩/2, (phase_bins, n_z), m g σ."""
        return self._get("temperature_horizontal")

    @property
    def temperature_vertical(self) -> np.ndarray:
        """T_z = m⟨(vz − uz)²⟩, (phase_bins, n_z), m g σ."""
        return self._get("temperature_vertical")

    @property
    def temperature_rotational(self) -> np.ndarray:
        """T_rot = I⟨|ω|²⟩/3, (phase_bins, n_z), m g σ; NaN for smooth grains."""
        return self._get("temperature_rotational")

    def to_table(self):
        """A ``pyarrow.Table`` with one row per (phase, height) bin, phase-major: phase_lo,
        phase_hi, z_lo, z_hi (float64), frames, grain_samples (uint64), number,
        volume_fraction, ux, uy, uz, temperature, temperature_horizontal,
        temperature_vertical, temperature_rotational (float64). The metadata holds the bins
        (JSON) and the units."""
        f = self._fields()
        shape = (self.phase_bins, self.n_z)
        u = f["velocity"]
        columns = {
            "phase_lo": np.broadcast_to(f["phase_lo"][:, None], shape),
            "phase_hi": np.broadcast_to(f["phase_hi"][:, None], shape),
            "z_lo": np.broadcast_to(f["z_lo"], shape),
            "z_hi": np.broadcast_to(f["z_hi"], shape),
            "frames": np.broadcast_to(f["frames"][:, None], shape),
            "grain_samples": f["grain_samples"],
            "number": f["number"],
            "volume_fraction": f["volume_fraction"],
            "ux": u[..., 0], "uy": u[..., 1], "uz": u[..., 2],
        }
        for name in ("temperature", "temperature_horizontal", "temperature_vertical", "temperature_rotational"):
            columns[name] = f[name]
        return _table(columns, {"observable": "slab_fields", "bins": self._spec,
                                "units": "lengths σ, velocities √(gσ), temperatures m g σ"})

    def __repr__(self) -> str:
        s = self._spec
        return (f"SlabFields(dz={s['dz']!r}, z=[{s['z_min']!r}, {s['z_max']!r}), n_z={self.n_z}, "
                f"phase_bins={self.phase_bins}, height={s['height']!r}, frames={int(self.frames.sum())})")


class HorizontalFields(_Accumulator):
    """Fields on an nx × ny grid over the horizontal box, integrated over height, averaged over
    frames (the seed's figs. 2.4 and 2.9): ny = 1 for a quasi-2d layer.

    Parameters
    ----------
    nx, ny : cells along x and y, each spanning the box: cell (ix, iy) covers
        [ix·Lx/nx, (ix + 1)·Lx/nx) × [iy·Ly/ny, (iy + 1)·Ly/ny).
    quantile : q in [0, 0.5]: the layer's bottom and top in a cell are the q- and
        (1 − q)-quantiles of the centre heights there in one frame (q = 0: the lowest and
        highest centre; q > 0 ignores a few grains thrown high).
    height : "above_plate" (the default) or "absolute".

    Read-outs are arrays shaped (ny, nx), y by rows and x by columns as an image
    (``plt.imshow(h.top, origin="lower")``): :attr:`number` of grains per frame,
    :attr:`mean_height` of their centres, :attr:`bottom` and :attr:`top` (σ, averaged over
    the frames in which the cell held a grain), :attr:`momentum` Σmv per frame,
    (ny, nx, 3) in m√(gσ). All frames must share the horizontal box lengths.
    """

    __slots__ = ()
    _NATIVE = _granular.HorizontalFields

    def __init__(self, nx: int, ny: int = 1, *, quantile: float = 0.0, height: str = "above_plate"):
        super().__init__(_granular.HorizontalFields(
            nx=_int("nx", nx, 0, 2**63 - 1), ny=_int("ny", ny, 0, 2**63 - 1),
            quantile=_float("quantile", quantile), height=_height(height)))

    @property
    def frames(self) -> int:
        """Frames added."""
        return self._native.frames

    @property
    def x(self) -> np.ndarray:
        """Centres of the cells along x, (nx,), σ (NaN before the first frame gives the box)."""
        return _centres(self._get("x_lo"), self._get("x_hi"))

    @property
    def y(self) -> np.ndarray:
        """Centres of the cells along y, (ny,), σ."""
        return _centres(self._get("y_lo"), self._get("y_hi"))

    @property
    def x_edges(self) -> np.ndarray:
        """Cell edges along x, (nx + 1,), σ."""
        return _edges(self._get("x_lo"), self._get("x_hi"))

    @property
    def y_edges(self) -> np.ndarray:
        """Cell edges along y, (ny + 1,), σ."""
        return _edges(self._get("y_lo"), self._get("y_hi"))

    @property
    def occupied(self) -> np.ndarray:
        """Frames in which each cell held at least one grain, (ny, nx) uint64."""
        return self._get("occupied")

    @property
    def number(self) -> np.ndarray:
        """Mean number of grains above each cell per frame, (ny, nx)."""
        return self._get("number")

    @property
    def mean_height(self) -> np.ndarray:
        """Mean height of the grain centres above each cell, (ny, nx), σ."""
        return self._get("mean_height")

    @property
    def bottom(self) -> np.ndarray:
        """The layer's bottom, the q-quantile of the centre heights, (ny, nx), σ."""
        return self._get("bottom")

    @property
    def top(self) -> np.ndarray:
        """The layer's top, the (1 − q)-quantile of the centre heights, (ny, nx), σ."""
        return self._get("top")

    @property
    def momentum(self) -> np.ndarray:
        """Total momentum Σmv of each cell's grains per frame, (ny, nx, 3), m√(gσ)."""
        return self._get("momentum")

    def to_table(self):
        """A ``pyarrow.Table`` with one row per cell, x fastest: x_lo, x_hi, y_lo, y_hi
        (float64), occupied (uint64), number, mean_height, bottom, top, px, py, pz (float64);
        the metadata holds the grid (JSON), the frames and the units."""
        f = self._fields()
        shape = (self._spec["ny"], self._spec["nx"])
        p = f["momentum"]
        columns = {
            "x_lo": np.broadcast_to(f["x_lo"], shape),
            "x_hi": np.broadcast_to(f["x_hi"], shape),
            "y_lo": np.broadcast_to(f["y_lo"][:, None], shape),
            "y_hi": np.broadcast_to(f["y_hi"][:, None], shape),
            "occupied": f["occupied"],
            "number": f["number"],
            "mean_height": f["mean_height"],
            "bottom": f["bottom"],
            "top": f["top"],
            "px": p[..., 0], "py": p[..., 1], "pz": p[..., 2],
        }
        return _table(columns, {"observable": "horizontal_fields", "bins": self._spec, "frames": self.frames,
                                "units": "lengths σ, momenta m√(gσ)"})

    def __repr__(self) -> str:
        s = self._spec
        return (f"HorizontalFields(nx={s['nx']}, ny={s['ny']}, quantile={s['quantile']!r}, "
                f"height={s['height']!r}, frames={self.frames})")


class VelocityHistogram(_Accumulator):
    """The histogram of one velocity component of the grains in a slab, scaled so that a
    Maxwellian is the unit normal (the seed's fig. 4.5), and the moments of the same sample.

    A grain's velocity is taken relative to the mean u and scaled by its own √(T/m):
    w = (v − u)·√(m/T), with T the component temperature Σm(v_a − u_a)²/N; for
    ``component="horizontal"`` w is the scaled magnitude √(wx² + wy²), T = Σm|c_h|²/(2N), and
    a Maxwellian gives the Rayleigh density w·exp(−w²/2).

    Parameters
    ----------
    component : "x", "y", "z" or "horizontal".
    z0, z1 : the slab [z0, z1) holding the grain centres sampled, σ.
    edges : increasing bin edges of w; by default 51 edges over [−5, 5] (26 over [0, 5] for
        the horizontal magnitude).
    height : "above_plate" (the default) or "absolute".
    velocity, temperature : a fixed reference u (√(gσ), default zero) and T (m g σ), for
        instance averages from :class:`SlabFields`; without ``temperature`` each frame's
        slab gives its own u and T (frames with no grain or no temperature there are
        skipped). Per-frame references bias the higher moments by O(1/N).
    """

    __slots__ = ()
    _NATIVE = _granular.VelocityHistogram

    def __init__(self, component: str = "z", *, z0: float, z1: float, edges: Any = None,
                 height: str = "above_plate", velocity: Any = None, temperature: float | None = None):
        if not isinstance(component, str):
            raise SceneError(f"invalid component = {component!r}: must be one of {', '.join(COMPONENTS)}")
        if edges is None:
            edges = np.linspace(0.0, 5.0, 26) if component == "horizontal" else np.linspace(-5.0, 5.0, 51)
        try:
            edges = np.asarray(edges, dtype=np.float64).ravel().tolist()
        except (TypeError, ValueError) as error:
            raise SceneError(f"invalid edges = {edges!r}: must be increasing numbers ({error})") from None
        velocity = None if velocity is None else _vector("velocity", velocity)
        temperature = None if temperature is None else _float("temperature", temperature)
        super().__init__(_granular.VelocityHistogram(
            component=component, z0=_float("z0", z0), z1=_float("z1", z1), edges=edges,
            height=_height(height), velocity=velocity, temperature=temperature))

    @property
    def component(self) -> str:
        """The component histogrammed: "x", "y", "z" or "horizontal"."""
        return self._native.component

    @property
    def edges(self) -> np.ndarray:
        """Bin edges of the scaled velocity w, (n_bins + 1,), dimensionless."""
        return self._native.edges

    @property
    def w(self) -> np.ndarray:
        """Bin centres of w, (n_bins,)."""
        e = self.edges
        return 0.5 * (e[1:] + e[:-1])

    @property
    def counts(self) -> np.ndarray:
        """Samples per bin, (n_bins,) uint64."""
        return self._native.counts

    @property
    def density(self) -> np.ndarray:
        """Probability density per bin, count/(total·width), normalised over every sample
        (those outside the edges included), so that it compares directly with the unit
        normal (or Rayleigh) density; raises SceneError naming the slab before any sample."""
        return self._native.density()

    @property
    def below(self) -> int:
        """Samples below the first edge."""
        return self._native.below

    @property
    def above(self) -> int:
        """Samples at or above the last edge."""
        return self._native.above

    @property
    def total(self) -> int:
        """Every sample, inside the edges or not."""
        return self._native.total

    @property
    def frames(self) -> int:
        """Frames added (skipped ones included)."""
        return self._native.frames

    @property
    def skipped(self) -> int:
        """Frames skipped for want of grains or of a temperature in the slab."""
        return self._native.skipped

    def moments(self) -> dict[str, float]:
        """Moments of every sample of w: count, mean, variance (1/N), skewness μ₃/μ₂^{3/2},
        excess_kurtosis μ₄/μ₂² − 3, each with its standard error (``mean_error`` etc.) for
        independent samples, from the sample's own moments up to the eighth. A Maxwellian
        gives 0, 1, 0, 0; the Sonine coefficient a₂ of a granular gas is excess_kurtosis/3.
        Raises SceneError naming the slab before any sample."""
        return self._native.moments()

    def _fields(self) -> dict:
        if self._cache is None:
            e = self.edges
            self._cache = {"w_lo": e[:-1], "w_hi": e[1:], "count": self.counts}
        return self._cache

    def to_table(self):
        """A ``pyarrow.Table`` with one row per bin: w_lo, w_hi (float64), count (uint64) and
        density (float64, NaN before any sample); the metadata holds the slab and reference
        (JSON), the samples outside the edges and the moments (when there are samples)."""
        f = self._fields()
        total = self.total
        columns = {**f, "density": self.density if total else np.full(len(f["count"]), np.nan)}
        metadata = {"observable": "velocity_histogram", "bins": self._spec, "below": self.below,
                    "above": self.above, "frames": self.frames, "skipped": self.skipped,
                    "units": "w is (v − u)·√(m/T), dimensionless"}
        if total:
            metadata["moments"] = self.moments()
        return _table(columns, metadata)

    def __repr__(self) -> str:
        s = self._spec
        return (f"VelocityHistogram(component={s['component']!r}, z=[{s['z0']!r}, {s['z1']!r}), "
                f"bins={len(self.counts)}, height={s['height']!r}, samples={self.total}, frames={self.frames})")


class PairCorrelation(_Accumulator):
    """Pair statistics by separation r, up to r_max: the radial distribution g(r) and the
    correlations of two grains' fluctuation velocities c = v − u along and across the line
    joining them (the seed's eq. 5.24), averaged over the pairs in each bin and over frames.

    With n the unit vector from grain 1 to grain 2 (the minimum image on periodic axes),
    :attr:`parallel` is ⟨(c₁·n)(c₂·n)⟩ and :attr:`perpendicular` ½⟨c₁·c₂ − (c₁·n)(c₂·n)⟩,
    in gσ (velocity squared): both vanish for independent velocities, and equal T/m for grains
    moving together. g(r) counts the pairs in a bin over those that as many uniformly spread
    points would give in the region sampled (walls accounted for exactly): 1 for an ideal gas.

    Parameters
    ----------
    r_max : largest separation counted, σ: at most half a periodic box length, at most a
        bounded length (or the slab's thickness).
    dr : bin width, σ; the bins are [k·dr, (k + 1)·dr), the last one cut at r_max.
    slab : (z0, z1) in σ: only grains whose centre height is in [z0, z1), vertical
        separations not wrapped; None takes every grain and the whole box.
    height : the scale of ``slab``: "above_plate" (the default) or "absolute".
    mean : a fixed u (√(gσ)); None takes the sampled grains' mass-weighted mean in each frame.
    """

    __slots__ = ()
    _NATIVE = _granular.PairCorrelation

    def __init__(self, r_max: float, dr: float, *, slab: Any = None, height: str = "above_plate",
                 mean: Any = None):
        if slab is not None:
            if isinstance(slab, (str, bytes)) or not hasattr(slab, "__len__") or len(slab) != 2:
                raise SceneError(f"invalid slab = {slab!r}: must be (z0, z1), two heights in σ")
            slab = (_float("slab[0]", slab[0]), _float("slab[1]", slab[1]))
        mean = None if mean is None else _vector("mean", mean)
        super().__init__(_granular.PairCorrelation(
            r_max=_float("r_max", r_max), dr=_float("dr", dr), slab=slab, height=_height(height), mean=mean))

    @property
    def frames(self) -> int:
        """Frames added."""
        return self._native.frames

    @property
    def r(self) -> np.ndarray:
        """Bin centres, (n_bins,), σ."""
        return _centres(self._get("r_lo"), self._get("r_hi"))

    @property
    def r_edges(self) -> np.ndarray:
        """Bin edges 0, dr, 2dr, …, r_max, (n_bins + 1,), σ."""
        return _edges(self._get("r_lo"), self._get("r_hi"))

    @property
    def pairs(self) -> np.ndarray:
        """Pairs counted in each bin over all frames, (n_bins,) uint64."""
        return self._get("pairs")

    @property
    def ideal_pairs(self) -> np.ndarray:
        """Pairs that uniformly spread points would give in each bin, summed over frames."""
        return self._get("ideal_pairs")

    @property
    def radial_distribution(self) -> np.ndarray:
        """g(r) = pairs / ideal_pairs, (n_bins,)."""
        return self._get("radial_distribution")

    @property
    def radial_distribution_error(self) -> np.ndarray:
        """Poisson error of g(r), √pairs / ideal_pairs."""
        return self._get("radial_distribution_error")

    @property
    def parallel(self) -> np.ndarray:
        """⟨c₁∥c₂∥⟩(r), (n_bins,), gσ; NaN in a bin without pairs."""
        return self._get("parallel")

    @property
    def parallel_error(self) -> np.ndarray:
        """Standard error of :attr:`parallel` were the pair products independent (pairs that
        share a grain covary, so it is a lower bound)."""
        return self._get("parallel_error")

    @property
    def perpendicular(self) -> np.ndarray:
        """½⟨c₁⊥·c₂⊥⟩(r), per perpendicular direction, (n_bins,), gσ."""
        return self._get("perpendicular")

    @property
    def perpendicular_error(self) -> np.ndarray:
        """Standard error of :attr:`perpendicular`, as :attr:`parallel_error`."""
        return self._get("perpendicular_error")

    def to_table(self):
        """A ``pyarrow.Table`` with one row per distance bin: r_lo, r_hi (float64), pairs
        (uint64), ideal_pairs, radial_distribution, radial_distribution_error, parallel,
        parallel_error, perpendicular, perpendicular_error (float64); the metadata holds the
        bins (JSON), the frames and the units."""
        f = self._fields()
        names = ("r_lo", "r_hi", "pairs", "ideal_pairs", "radial_distribution", "radial_distribution_error",
                 "parallel", "parallel_error", "perpendicular", "perpendicular_error")
        return _table({name: f[name] for name in names},
                      {"observable": "pair_correlation", "bins": self._spec, "frames": self.frames,
                       "units": "lengths σ, velocity products gσ"})

    def __repr__(self) -> str:
        s = self._spec
        return (f"PairCorrelation(r_max={s['r_max']!r}, dr={s['dr']!r}, slab={s['slab']!r}, "
                f"height={s['height']!r}, frames={self.frames})")


class CollisionRates(_Saved):
    """Grain–grain collisions per grain per cycle by height and drive phase (the seed's eq. 6.4
    and fig. 6.4), from the collision record of a window and the slab fields of the same
    window.

    Each collision counts once for each of its two grains, in the bin of that grain's centre
    at contact (its height above the plate as it stood then, for ``height="above_plate"``)
    and of the drive phase then. Dividing a bin's count by the mean number of grains in it,
    :attr:`SlabFields.number`, and by the window's length gives the rate per grain:

        >>> slabs = obs.SlabFields(dz=0.5, z_max=20, phase_bins=8)
        >>> rates = obs.CollisionRates(dz=0.5, z_max=20, phase_bins=8)
        >>> t0 = sim.time
        >>> sim.record_collisions(t0, sim.time_after_cycles(50))
        >>> sim.sample(slabs, cycles=50, phases=[(k + 0.5) / 8 for k in range(8)])
        >>> rates.add(sim)                            # takes the record
        >>> rates.per_grain_per_cycle(slabs, 50)      # (8, 40)

    Parameters are those of :class:`SlabFields`, and the two must be binned alike.
    """

    __slots__ = ("_native", "_dropped", "_edges")
    _NATIVE = _granular.CollisionRates

    def __init__(self, *, dz: float, z_max: float, z_min: float = 0.0, phase_bins: int = 1,
                 height: str = "above_plate"):
        self._restore(_granular.CollisionRates(
            dz=_float("dz", dz), z_min=_float("z_min", z_min), z_max=_float("z_max", z_max),
            phase_bins=_int("phase_bins", phase_bins, 0, 2**63 - 1), height=_height(height)), {"dropped": 0})

    def __getstate__(self) -> dict:
        return {"state": self._native.to_bytes(), "dropped": self._dropped}

    def _restore(self, native: Any, state: dict) -> None:
        dropped = _int("dropped", state.get("dropped"), 0, 2**64 - 1)
        edges = native.edges()
        for array in edges.values():
            array.flags.writeable = False
        self._native, self._dropped, self._edges = native, dropped, edges

    def add(self, source: Any, *, z_period: float | None = None) -> None:
        """Counts collisions: a :class:`granular.Simulation`'s record (taken from it, as
        :meth:`Simulation.collision_records` would) or the table that method returns (also
        read back from Parquet). ``z_period`` is the box height when z is periodic, so that
        heights wrap; by default that of the simulation, or the table's metadata. Warns if
        the record dropped collisions for want of room: the rates then undercount."""
        if isinstance(source, Simulation):
            if z_period is not None:
                raise SceneError(f"invalid z_period = {z_period!r}: a simulation's is that of its scene")
            dropped = self._native.add_simulation(source._native)
        elif hasattr(source, "column_names") and hasattr(source, "schema"):
            metadata = source.schema.metadata or {}
            if z_period is None and b"z_period" in metadata:
                z_period = json.loads(metadata[b"z_period"])
            z_period = None if z_period is None else _float("z_period", z_period)
            columns = {name: source.column(name).to_numpy() for name in source.column_names}
            self._native.add_records(columns, z_period)
            dropped = int(metadata.get(b"dropped", 0))
        else:
            hint = " (pass the table, the first item it returns)" if isinstance(source, tuple) else ""
            raise TypeError(f"add() takes a granular.Simulation or the pyarrow.Table of "
                            f"Simulation.collision_records(){hint}, not {type(source).__name__}")
        if dropped:
            warnings.warn(f"{dropped} collisions of the window were not recorded (the limit of "
                          "record_collisions was reached): the rates undercount", RuntimeWarning, stacklevel=2)
        self._dropped += dropped

    @property
    def n_z(self) -> int:
        """Number of height bins."""
        return self._native.n_z

    @property
    def phase_bins(self) -> int:
        """Number of phase bins."""
        return self._native.phase_bins

    @property
    def z(self) -> np.ndarray:
        """Centres of the height bins, (n_z,), σ."""
        return _centres(self._edges["z_lo"], self._edges["z_hi"])

    @property
    def z_edges(self) -> np.ndarray:
        """Edges of the height bins, (n_z + 1,), σ."""
        return _edges(self._edges["z_lo"], self._edges["z_hi"])

    @property
    def phase(self) -> np.ndarray:
        """Centres of the phase bins, (phase_bins,), in drive cycles."""
        return _centres(self._edges["phase_lo"], self._edges["phase_hi"])

    @property
    def phase_edges(self) -> np.ndarray:
        """Edges of the phase bins, (phase_bins + 1,)."""
        return _edges(self._edges["phase_lo"], self._edges["phase_hi"])

    @property
    def collisions(self) -> int:
        """Collisions counted so far (each once, wherever its grains were)."""
        return self._native.collisions

    @property
    def dropped(self) -> int:
        """Collisions the records added had dropped for want of room (not counted)."""
        return self._dropped

    @property
    def counts(self) -> np.ndarray:
        """Grain participations in each bin, (phase_bins, n_z) uint64: twice the collisions
        when every grain centre falls in some bin."""
        return self._native.counts()

    def per_grain_per_cycle(self, slab_fields: SlabFields, cycles: float) -> np.ndarray:
        """Collisions per grain per cycle in each bin, (phase_bins, n_z): the count over the
        mean number of grains in the bin (from ``slab_fields``, sampled over the same window
        with the same bins) and over the window's length ``cycles`` in drive cycles (in
        √(σ/g) for a gas without a plate: then a rate per unit time). Summing a height's
        phase bins gives its rate per cycle; NaN where no grain was seen. For an unbiased
        occupancy, sample the fields evenly over the window (e.g. at the phase-bin centres,
        or at a short interval)."""
        if not isinstance(slab_fields, SlabFields):
            raise TypeError(f"per_grain_per_cycle() takes the granular.observables.SlabFields of the "
                            f"same window, not {type(slab_fields).__name__}")
        return self._native.per_grain_per_cycle(slab_fields._native, _float("cycles", cycles))

    def to_table(self):
        """A ``pyarrow.Table`` with one row per (phase, height) bin, phase-major: phase_lo,
        phase_hi, z_lo, z_hi (float64) and count (uint64); the metadata holds the bins (JSON),
        the collisions counted and dropped, and the units."""
        e = self._edges
        shape = (self.phase_bins, self.n_z)
        columns = {
            "phase_lo": np.broadcast_to(e["phase_lo"][:, None], shape),
            "phase_hi": np.broadcast_to(e["phase_hi"][:, None], shape),
            "z_lo": np.broadcast_to(e["z_lo"], shape),
            "z_hi": np.broadcast_to(e["z_hi"], shape),
            "count": self.counts,
        }
        return _table(columns, {"observable": "collision_rates", "bins": self._spec,
                                "collisions": self.collisions, "dropped": self.dropped,
                                "units": "lengths σ, phases in drive cycles"})

    def __repr__(self) -> str:
        s = self._spec
        return (f"CollisionRates(dz={s['dz']!r}, z=[{s['z_min']!r}, {s['z_max']!r}), n_z={self.n_z}, "
                f"phase_bins={self.phase_bins}, height={s['height']!r}, collisions={self.collisions})")


#: The accumulators a checkpoint holds, by the class name it stores each under.
KINDS = {kind.__name__: kind for kind in (SlabFields, HorizontalFields, VelocityHistogram, PairCorrelation,
                                          CollisionRates)}


def _to_entry(accumulator: _Saved) -> dict:
    """An accumulator as a checkpoint stores it in its note: ``kind``, the class name, and its
    pickled state, bytes as base64 text."""
    kind = next(c.__name__ for c in type(accumulator).__mro__ if KINDS.get(c.__name__) is c)
    entry = {"kind": kind}
    for key, value in accumulator.__getstate__().items():
        entry[key] = base64.b64encode(value).decode("ascii") if isinstance(value, bytes) else value
    return entry


def _from_entry(entry: Any) -> _Saved:
    """The accumulator :func:`_to_entry` stored; a ValueError says what is wrong with an entry
    that is not one."""
    if not isinstance(entry, dict):
        raise ValueError(f"the entry is {type(entry).__name__}, not a dict with a kind and a state")
    kind = KINDS.get(entry.get("kind")) if isinstance(entry.get("kind"), str) else None
    if kind is None:
        raise ValueError(f"kind {entry.get('kind')!r} is none of {', '.join(KINDS)}")
    text = entry.get("state")
    if not isinstance(text, str):
        raise ValueError(f"the entry holds no state (base64 text), but {text!r}")
    try:
        state = {**entry, "state": base64.b64decode(text, validate=True)}
    except ValueError as error:
        raise ValueError(f"the state is not base64 text ({error})") from None
    accumulator = kind.__new__(kind)
    accumulator.__setstate__(state)
    return accumulator
