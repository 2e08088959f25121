"""Scenes: everything a run starts from, built from presets and validated before anything runs.

Units everywhere: grain diameter σ = 1, grain mass m = 1, gravity g = 1, so lengths are in σ,
velocities in √(gσ) and times in √(σ/g).
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np

from . import _granular
from ._granular import SceneError

__all__ = ["Scene", "SceneError"]


def _float(name: str, value: Any) -> float:
    """`value` as a float, or a ValueError naming the parameter (NaN passes: the core names it)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise SceneError(f"invalid {name} = {value!r}: must be a real number")
    return float(value)


def _int(name: str, value: Any, low: int, high: int) -> int:
    """`value` as an int in [low, high], or a ValueError naming the parameter."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise SceneError(f"invalid {name} = {value!r}: must be an integer")
    value = int(value)
    if not low <= value <= high:
        expected = f"an integer >= {low}" if high >= 2**63 - 1 else f"an integer in [{low}, {high}]"
        raise SceneError(f"invalid {name} = {value}: must be {expected}")
    return value


def _grain_array(name: str, value: Any, n: int | None = None) -> np.ndarray:
    """`value` as a C-contiguous (n, 3) float64 array of finite numbers, or a ValueError naming it."""
    try:
        array = np.array(value, dtype=np.float64, order="C", copy=True)
    except (TypeError, ValueError) as error:
        raise SceneError(f"invalid {name}: cannot be read as an (n, 3) array of numbers ({error})") from None
    if array.ndim != 2 or array.shape[1] != 3:
        raise SceneError(f"invalid {name} = array of shape {array.shape}: must have shape (n, 3)")
    if array.shape[0] == 0:
        raise SceneError(f"invalid {name} = array of shape {array.shape}: must hold at least one grain")
    if n is not None and array.shape[0] != n:
        raise SceneError(
            f"invalid {name} = array of shape {array.shape}: must have shape ({n}, 3), one row per position"
        )
    bad = ~np.isfinite(array).all(axis=1)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise SceneError(f"invalid {name}[{row}] = {array[row].tolist()}: must be finite")
    return array


def _fmt(x: float) -> str:
    return f"{x:.6g}"


class Scene:
    """A validated, immutable scene: container, gravity, drive, species, materials, collapse
    protection, seed and initial grains.

    Build one with :meth:`elastic_gas` or :meth:`vibrated_layer`, or read one with
    :meth:`from_toml` / :meth:`from_json`. Every builder checks its arguments and raises
    :class:`SceneError` (a ``ValueError``) naming the parameter and the value.
    """

    __slots__ = ("_native", "_parameters")

    def __init__(self, native: _granular.Scene, parameters: dict | None = None):
        if not isinstance(native, _granular.Scene):
            raise TypeError("Scene() wraps a native scene; build one with Scene.elastic_gas, "
                            "Scene.vibrated_layer, Scene.from_toml or Scene.from_json")
        self._native = native
        self._parameters = dict(parameters) if parameters else None

    # ----------------------------------------------------------------------------- presets

    @classmethod
    def elastic_gas(
        cls,
        n: int = 4000,
        packing_fraction: float = 0.3,
        seed: int = 1,
        *,
        positions: Any = None,
        velocities: Any = None,
    ) -> "Scene":
        """Elastic smooth hard spheres (e = 1, no friction) in a periodic cube, no gravity.

        Parameters
        ----------
        n : number of grains (≥ 2), each of diameter σ = 1 and mass m = 1.
        packing_fraction : φ = n·(π/6)σ³ / L³, in (0, 0.74]; the cube side L follows (in σ).
        seed : seed of the initial velocities (Gaussian, temperature m⟨v_x²⟩ = 1, zero momentum).
        positions, velocities : optional (n, 3) arrays in σ and √(gσ) placing grains by hand
            inside the cube [0, L)³ (velocities default to zero).

        Grains start on a face-centred cubic lattice unless ``positions`` is given.
        """
        n = _int("n", n, 0, 2**32 - 1)  # grain ids are 32-bit
        packing_fraction = _float("packing_fraction", packing_fraction)
        seed = _int("seed", seed, 0, 2**64 - 1)
        parameters = {"preset": "elastic_gas", "n": n, "packing_fraction": packing_fraction, "seed": seed}
        pos, vel = cls._hand_grains(positions, velocities)
        native = _granular.Scene.elastic_gas(n, packing_fraction, seed)
        scene = cls(native, parameters)
        return scene if pos is None else scene._placed(pos, vel)

    @classmethod
    def vibrated_layer(
        cls,
        lx: float = 200.0,
        ly: float = 10.0,
        depth: float = 4.45,
        gamma: float = 3.0,
        f_star: float = 0.3,
        restitution: float = 0.7,
        friction: float = 0.5,
        beta0: float = 0.35,
        seed: int = 1,
        *,
        positions: Any = None,
        velocities: Any = None,
    ) -> "Scene":
        """A layer of grains on a plate shaken as A·sin(2πft), both horizontal axes periodic.

        The defaults are the quasi-2d layer of the seed dissertation (section 4.4.1):
        200σ × 10σ, 4.45 grains deep, Γ = 3, f* = 0.3, e0 = 0.7, μ = 0.5, β0 = 0.35.

        Parameters
        ----------
        lx, ly : horizontal periods in σ (each ≥ 3).
        depth : layer depth N in grain diameters (H = Nσ); the layer holds round(N·lx·ly) grains.
        gamma : Γ = A(2πf)²/g ≥ 0 (0 is a still plate).
        f_star : f* = f·√(H/g) > 0, the frequency scaled by the layer depth.
        restitution : e0 ∈ [0, 1] of the velocity-dependent normal restitution
            e(v_n) = max[e0, 1 − (1 − e0)(|v_n|/√(gσ))^{3/4}], grain–grain and grain–plate.
        friction : Coulomb friction μ ≥ 0 (0 gives smooth grains), grain–grain and grain–plate.
        beta0 : largest tangential restitution β0 ∈ [−1, 1].
        seed : seed of the initial jitter and velocities.
        positions, velocities : optional (n, 3) arrays in σ and √(gσ) placing grains by hand
            above the plate (velocities default to zero).
        """
        values = {}
        for name, value in (("lx", lx), ("ly", ly), ("depth", depth), ("gamma", gamma), ("f_star", f_star),
                            ("restitution", restitution), ("friction", friction), ("beta0", beta0)):
            values[name] = _float(name, value)
        values["seed"] = _int("seed", seed, 0, 2**64 - 1)
        pos, vel = cls._hand_grains(positions, velocities)
        native = _granular.Scene.vibrated_layer(**values)
        scene = cls(native, {"preset": "vibrated_layer", **values})
        return scene if pos is None else scene._placed(pos, vel)

    @staticmethod
    def _hand_grains(positions: Any, velocities: Any) -> tuple[np.ndarray | None, np.ndarray | None]:
        if positions is None:
            if velocities is not None:
                raise SceneError("invalid velocities: given without positions; pass positions= too")
            return None, None
        pos = _grain_array("positions", positions)
        vel = None if velocities is None else _grain_array("velocities", velocities, len(pos))
        return pos, vel

    def _placed(self, positions: np.ndarray, velocities: np.ndarray | None) -> "Scene":
        parameters = dict(self._parameters) if self._parameters else {}
        parameters["placed_by_hand"] = True
        return Scene(self._native.with_grains(positions, velocities), parameters)

    def with_grains(self, positions: Any, velocities: Any = None) -> "Scene":
        """The same scene with its grains replaced: positions (n, 3) in σ, velocities (n, 3)
        in √(gσ) (zero when omitted), all of species 0. Checks shapes and finiteness here,
        then overlaps and the container in the engine; raises SceneError naming
        ``positions`` or ``velocities``."""
        pos = _grain_array("positions", positions)
        vel = None if velocities is None else _grain_array("velocities", velocities, len(pos))
        return self._placed(pos, vel)

    # ----------------------------------------------------------------------------- text forms

    def to_toml(self) -> str:
        """The scene as TOML text (every field, every grain); :meth:`from_toml` reads it back."""
        return self._native.to_toml()

    @classmethod
    def from_toml(cls, text: str) -> "Scene":
        """Reads and validates a scene written by :meth:`to_toml`."""
        return cls(_granular.Scene.from_toml(text))

    def to_json(self) -> str:
        """The scene as JSON text (every field, every grain); :meth:`from_json` reads it back."""
        return self._native.to_json()

    @classmethod
    def from_json(cls, text: str) -> "Scene":
        """Reads and validates a scene written by :meth:`to_json`."""
        return cls(_granular.Scene.from_json(text))

    # ----------------------------------------------------------------------------- properties

    @property
    def n(self) -> int:
        """Number of grains."""
        return self._native.n

    @property
    def box_size(self) -> tuple[float, float, float]:
        """Container lengths (Lx, Ly, Lz) in σ; with a plate, Lz is the neighbour grid's height."""
        return self._native.box_size

    @property
    def periodic(self) -> tuple[bool, bool, bool]:
        """Whether x, y and z are periodic."""
        return self._native.periodic

    @property
    def has_plate(self) -> bool:
        """Whether the container has a (possibly still) bottom plate."""
        return self._native.has_plate

    @property
    def lid(self) -> float | None:
        """Lid height above the plate's mean position, in σ (None without a lid)."""
        return self._native.lid

    @property
    def is_rough(self) -> bool:
        """Whether grains carry angular velocities (some contact has friction)."""
        return self._native.is_rough

    @property
    def gravity(self) -> float:
        """Gravitational acceleration along −z, in g (0 for a gas)."""
        return self._native.gravity

    @property
    def amplitude(self) -> float | None:
        """Plate amplitude A in σ (None without a plate)."""
        return self._native.amplitude

    @property
    def frequency(self) -> float | None:
        """Plate frequency f in 1/√(σ/g) (None without a plate)."""
        return self._native.frequency

    @property
    def period(self) -> float | None:
        """Drive period 1/f in √(σ/g) (None without a plate)."""
        f = self.frequency
        return None if f is None else 1.0 / f

    @property
    def gamma(self) -> float | None:
        """Γ = A(2πf)²/g (None without a plate)."""
        return self._native.gamma

    @property
    def depth(self) -> float | None:
        """Layer depth N in σ: as given to :meth:`vibrated_layer`, or else the number of
        grains per unit plate area n/(Lx·Ly) (None without a plate)."""
        if not self.has_plate:
            return None
        if self._parameters and "depth" in self._parameters and not self._parameters.get("placed_by_hand"):
            return self._parameters["depth"]
        lx, ly, _ = self.box_size
        return self.n / (lx * ly)

    @property
    def f_star(self) -> float | None:
        """f* = f·√(H/g) with H = depth·σ (None without a plate)."""
        f, depth = self.frequency, self.depth
        if f is None or depth is None:
            return None
        return f * math.sqrt(depth / self.gravity) if self.gravity > 0 else None

    @property
    def packing_fraction(self) -> float:
        """Volume fraction of grains in the container box, Σ(π/6)σᵢ³ / (Lx·Ly·Lz)."""
        species = self.species
        diameters = np.array([s["diameter"] for s in species])[self._native.grain_species()]
        lx, ly, lz = self.box_size
        return float(np.sum(np.pi / 6.0 * diameters**3) / (lx * ly * lz))

    @property
    def seed(self) -> int:
        """Seed of the scene's random numbers."""
        return self._native.seed

    @property
    def contact_time(self) -> float:
        """Collapse protection t_c in √(σ/g): a collision within t_c of either grain's previous
        one is elastic and smooth (0 switches it off)."""
        return self._native.contact_time

    @property
    def species(self) -> list[dict]:
        """Species as dicts of diameter (σ), mass (m) and inertia_factor K = 4I/(mσ²)."""
        return self._native.species

    @property
    def grain_grain(self) -> dict:
        """Grain–grain material: restitution e0, law, crossover_velocity (√(gσ)), friction μ, beta0."""
        return self._native.grain_grain

    @property
    def grain_wall(self) -> dict:
        """Grain–wall (plate, side walls, lid) material, as :attr:`grain_grain`."""
        return self._native.grain_wall

    @property
    def parameters(self) -> dict | None:
        """The preset arguments this scene was built from (None when read from text)."""
        return dict(self._parameters) if self._parameters else None

    @property
    def positions(self) -> np.ndarray:
        """Initial positions, (n, 3) float64, in σ."""
        return self._native.positions()

    @property
    def velocities(self) -> np.ndarray:
        """Initial velocities, (n, 3) float64, in √(gσ)."""
        return self._native.velocities()

    @property
    def native(self) -> _granular.Scene:
        """The native scene object."""
        return self._native

    # ----------------------------------------------------------------------------- comparison

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Scene):
            return NotImplemented
        return self._native == other._native

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        lx, ly, lz = self.box_size
        per = "".join(a for a, p in zip("xyz", self.periodic) if p) or "none"
        parts = [f"n={self.n}", f"box=({_fmt(lx)}, {_fmt(ly)}, {_fmt(lz)})", f"periodic={per}"]
        if self.has_plate:
            drive = f"Γ={_fmt(self.gamma)}"
            if self.f_star is not None:
                drive += f", f*={_fmt(self.f_star)}"
            drive += f" (A={_fmt(self.amplitude)}σ, f={_fmt(self.frequency)})"
            parts.append(drive)
            if self.lid is not None:
                parts.append(f"lid={_fmt(self.lid)}")
        else:
            parts.append(f"φ={_fmt(self.packing_fraction)}")
        parts.append(f"g={_fmt(self.gravity)}")

        def material(m: dict) -> str:
            law = "e(v_n)" if m["law"] == "velocity_dependent" else "const"
            text = f"e0={_fmt(m['restitution'])} {law}"
            if not m["smooth"]:
                text += f", μ={_fmt(m['friction'])}, β0={_fmt(m['beta0'])}"
            else:
                text += ", smooth"
            return text

        gg, gw = self.grain_grain, self.grain_wall
        if gg == gw:
            parts.append(f"materials: {material(gg)}")
        else:
            parts.append(f"grain–grain: {material(gg)}; grain–wall: {material(gw)}")
        if len(self.species) > 1:
            parts.append(f"species={len(self.species)}")
        parts.append(f"seed={self.seed}")
        return "Scene(" + ", ".join(parts) + ")"
