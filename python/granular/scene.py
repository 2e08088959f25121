"""Scenes: everything a run starts from, built from presets and validated before anything runs.

Units everywhere: grain diameter σ = 1, grain mass m = 1, gravity g = 1, so lengths are in σ,
velocities in √(gσ) and times in √(σ/g).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from . import _granular
from ._args import flag as _flag, integer as _int, material as _material, material_args as _material_args
from ._args import real as _float
from ._granular import SceneError
from .schedule import Change, change as _change

__all__ = ["Scene", "Species", "SceneError"]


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


class Species:
    """One kind of grain: a uniform-density sphere unless ``inertia_factor`` says otherwise.

    Parameters
    ----------
    diameter : σ_k in σ, the reference grain's diameter.
    mass : m_k in the reference grain's mass; or give
    density : ρ_k relative to the reference grain's, so that m_k = ρ_k σ_k³ (by default 1: the
        reference grain's material). Give mass or density, not both.
    inertia_factor : K = 4I/(m_k σ_k²) in [0, 1]; 2/5 for a uniform sphere, needed > 0 when
        grains have friction.

    The engine checks the numbers when a scene is built, naming ``species[k]`` and the value.
    """

    __slots__ = ("_diameter", "_mass", "_inertia_factor")

    def __init__(self, diameter: float, mass: float | None = None, density: float | None = None,
                 inertia_factor: float = 0.4):
        self._read("", diameter, mass, density, inertia_factor)

    def _read(self, prefix: str, diameter: Any, mass: Any, density: Any, inertia_factor: Any) -> None:
        """Checks the form of the arguments, naming them as ``{prefix}diameter`` etc."""
        diameter = _float(f"{prefix}diameter", diameter)
        if mass is not None and density is not None:
            raise SceneError(f"invalid {prefix}density = {density!r}: give mass or density, not both "
                             f"(mass = {mass!r})")
        if mass is None:
            density = 1.0 if density is None else _float(f"{prefix}density", density)
            if not (math.isfinite(density) and density > 0.0):
                raise SceneError(f"invalid {prefix}density = {density}: must be a finite number greater than 0")
            try:
                mass = density * diameter**3
            except OverflowError:
                raise SceneError(f"invalid {prefix}diameter = {diameter}: too large, its mass "
                                 "density·σ³ overflows") from None
        self._diameter = diameter
        self._mass = _float(f"{prefix}mass", mass)
        self._inertia_factor = _float(f"{prefix}inertia_factor", inertia_factor)

    @property
    def diameter(self) -> float:
        """Diameter in σ."""
        return self._diameter

    @property
    def mass(self) -> float:
        """Mass in the reference grain's mass."""
        return self._mass

    @property
    def density(self) -> float:
        """Density relative to the reference grain's, m/σ³ (NaN for a zero diameter)."""
        return self._mass / self._diameter**3 if self._diameter else math.nan

    @property
    def inertia_factor(self) -> float:
        """K = 4I/(mσ²)."""
        return self._inertia_factor

    def as_dict(self) -> dict:
        """``{"diameter", "mass", "inertia_factor"}``, as :attr:`Scene.species` lists them."""
        return {"diameter": self._diameter, "mass": self._mass, "inertia_factor": self._inertia_factor}

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Species):
            return NotImplemented
        return self.as_dict() == other.as_dict()

    def __hash__(self) -> int:
        return hash((self._diameter, self._mass, self._inertia_factor))

    def __repr__(self) -> str:
        return f"Species(diameter={self._diameter!r}, mass={self._mass!r}, inertia_factor={self._inertia_factor!r})"


#: The keys of a species dict.
SPECIES_KEYS = ("diameter", "mass", "density", "inertia_factor")


def _species(k: int, value: Any) -> Species:
    """Entry ``k`` of a species list: a Species, or a dict of its arguments (errors name
    ``species[k].diameter`` and so on)."""
    if isinstance(value, Species):
        return value
    prefix = f"species[{k}]"
    if not isinstance(value, Mapping):
        raise SceneError(f"invalid {prefix} = {value!r}: must be a Species or a dict of {', '.join(SPECIES_KEYS)}")
    unknown = [key for key in value if key not in SPECIES_KEYS]
    if unknown:
        raise SceneError(f"invalid {prefix}.{unknown[0]} = {value[unknown[0]]!r}: not a species parameter "
                         f"(they are {', '.join(SPECIES_KEYS)})")
    if "diameter" not in value:
        raise SceneError(f"invalid {prefix} = {dict(value)!r}: needs its diameter")
    species = Species.__new__(Species)
    species._read(f"{prefix}.", value["diameter"], value.get("mass"), value.get("density"),
                  value.get("inertia_factor", 0.4))
    return species


def _list(name: str, value: Any) -> list:
    """`value` as a list, or a SceneError naming the parameter (a string or a number is not one)."""
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
        raise SceneError(f"invalid {name} = {value!r}: must be a list")
    return list(value)


def _materials(name: str, value: Any, key) -> list[tuple]:
    """A mapping of per-species materials (species key → material) in the native form."""
    if not isinstance(value, Mapping):
        raise SceneError(f"invalid {name} = {value!r}: must be a dict of species → material")
    return [(key(k), _material_args(_material(f"{name}[{k!r}]", m))) for k, m in value.items()]


class Scene:
    """A validated, immutable scene: container, gravity, drive, species, materials, collapse
    protection, schedule, heating, seed and initial grains.

    Build one with a preset (:meth:`elastic_gas`, :meth:`free_cooling`, :meth:`heated_gas`,
    :meth:`vibrated_layer`, :meth:`dense_packing`) or read one with :meth:`from_toml` / :meth:`from_json`, then vary
    it with the ``with_*`` builders, each of which returns a new scene. Every builder checks
    its arguments in the engine before anything runs and raises :class:`SceneError` (a
    ``ValueError``) naming the parameter and the value.
    """

    __slots__ = ("_native", "_parameters")

    def __init__(self, native: _granular.Scene, parameters: dict | None = None):
        if not isinstance(native, _granular.Scene):
            raise TypeError("Scene() wraps a native scene; build one with a preset such as "
                            "Scene.vibrated_layer, or with Scene.from_toml or Scene.from_json")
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
        return cls._gas("elastic_gas", n, packing_fraction, None, seed, positions, velocities)

    @classmethod
    def free_cooling(
        cls,
        n: int,
        packing_fraction: float = 0.0429,
        restitution: float = 0.9,
        seed: int = 1,
        *,
        positions: Any = None,
        velocities: Any = None,
    ) -> "Scene":
        """A freely cooling granular gas (the homogeneous cooling state, seed chapter 5):
        smooth grains colliding with a constant restitution e in a periodic cube, no gravity.

        Parameters
        ----------
        n : number of grains (≥ 2), each of diameter σ = 1 and mass m = 1 (no default: the
            statistics a run needs set it).
        packing_fraction : φ = n·(π/6)σ³ / L³, in (0, 0.74]; the cube side L follows (in σ).
            The default 0.0429 is a dilute gas (g(σ) ≈ 1.12), where Enskog theory
            (:mod:`granular.theory`) describes it well.
        restitution : the constant normal restitution e ∈ [0, 1] (default 0.9).
        seed : seed of the initial velocities (Gaussian, temperature m⟨v_x²⟩ = 1, zero momentum).
        positions, velocities : optional (n, 3) arrays in σ and √(gσ) placing grains by hand.

        Grains start on a face-centred cubic lattice at temperature 1 and cool from there.
        Collapse protection is the TC model at the default t_c = 1e-5 √(σ/g)
        (:meth:`with_collapse` changes it).
        """
        return cls._gas("free_cooling", n, packing_fraction, restitution, seed, positions, velocities)

    @classmethod
    def heated_gas(
        cls,
        n: int,
        packing_fraction: float = 0.0429,
        restitution: float = 0.9,
        seed: int = 1,
        *,
        positions: Any = None,
        velocities: Any = None,
    ) -> "Scene":
        """A white-noise-heated granular gas (seed section 5.2): :meth:`free_cooling`'s grains
        (e < 1) whose velocities get random kicks in opposite pairs, so that momentum stays
        zero, with the strength F = (1 − e²)(1 + 3a₂/16)/3 · ν_E(1) that balances the
        collisional loss at temperature 1 (a₂ of van Noije and Ernst, ν_E the Enskog collision
        frequency; see :mod:`granular.theory`). The gas settles near temperature 1: at e = 0.9,
        φ = 0.0429 at T = 1.001 ± 0.001; denser or more inelastic gases lose less than Enskog's
        estimate and settle warmer: 2000 grains at e = 0.5 settle at T = 1.020 at φ = 0.0429 and
        1.12 at φ = 0.214.

        Parameters are those of :meth:`free_cooling` (restitution must be < 1: an elastic gas
        has no loss to balance). :attr:`heating` gives F (in g^{3/2}σ^{1/2}, velocity² per
        time); :meth:`with_heating` changes it or the kick interval.
        """
        return cls._gas("heated_gas", n, packing_fraction, restitution, seed, positions, velocities)

    @classmethod
    def _gas(cls, preset: str, n: Any, packing_fraction: Any, restitution: Any, seed: Any,
             positions: Any, velocities: Any) -> "Scene":
        parameters = {
            "preset": preset,
            "n": _int("n", n, 0, 2**32 - 1),  # grain ids are 32-bit
            "packing_fraction": _float("packing_fraction", packing_fraction),
        }
        if preset != "elastic_gas":
            parameters["restitution"] = _float("restitution", restitution)
        parameters["seed"] = _int("seed", seed, 0, 2**64 - 1)
        pos, vel = cls._hand_grains(positions, velocities)
        arguments = {k: v for k, v in parameters.items() if k != "preset"}
        native = getattr(_granular.Scene, preset)(**arguments)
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
        container: str = "box",
        diameter: float | None = None,
        periodic: tuple[bool, bool] | None = None,
        walls_shake: bool = True,
        subharmonic: float = 0.0,
        phase: float = 0.0,
        species: Any = None,
        composition: Any = None,
        positions: Any = None,
        velocities: Any = None,
    ) -> "Scene":
        """A layer of grains on a plate shaken as z_p = A·sin(2πft) + A₂·sin(πft + Δφ), in a
        box or a cylinder, under gravity g.

        The defaults are the quasi-2d layer of the seed dissertation (section 4.4.1):
        200σ × 10σ, both sides periodic, 4.45 grains deep, Γ = 3, f* = 0.3, e0 = 0.7,
        μ = 0.5, β0 = 0.35.

        Units: lengths in σ (the reference grain's diameter), times in √(σ/g), frequencies in
        1/√(σ/g), masses in the reference grain's mass m; Γ, f*, e0, μ, β0 are dimensionless.

        Parameters
        ----------
        lx, ly : horizontal extent of a box in σ (a periodic side must be ≥ 3); not used by a
            cylinder.
        depth : layer depth N in grain diameters (H = Nσ): the layer holds round(N·area/⟨σ³⟩)
            grains, ⟨σ³⟩ the mean cubed diameter of the mixture (1 for reference grains).
        gamma : Γ = A(2πf)²/g ≥ 0 of the main term (0 is a still plate).
        f_star : f* = f·√(H/g) > 0, the frequency scaled by the layer depth.
        restitution : e0 ∈ [0, 1] of the velocity-dependent normal restitution
            e(v_n) = max[e0, 1 − (1 − e0)(|v_n|/√(gσ))^{3/4}], grain–grain and grain–wall.
        friction : Coulomb friction μ ≥ 0 (0 gives smooth grains), grain–grain and grain–wall.
        beta0 : largest tangential restitution β0 ∈ [−1, 1].
        seed : seed of the initial positions and velocities.
        container : "box" (lx × ly, sides as ``periodic`` says) or "cylinder" (a vertical
            cylinder of ``diameter``, walled all round, like the seed's circular containers).
        diameter : the cylinder's diameter in σ (≥ 3), required with container="cylinder" and
            only there. The scene's box is the cylinder's bounding square: :attr:`box_size`
            and snapshots' ``box_size`` are (diameter, diameter, Lz) and the cylinder's axis
            stands at (diameter/2, diameter/2).
        periodic : (x, y) for a box: whether each side wraps (True) or has flat walls (False);
            default (True, True). A cylinder takes None or (False, False).
        walls_shake : side walls move up and down with the plate (as a shaken container's
            do), so their velocity enters the friction of grain–wall collisions; only felt
            where there are walls.
        subharmonic : A₂/A ≥ 0, the subharmonic amplitude relative to A (the seed's ≈ 0.01).
        phase : Δφ in radians, the subharmonic's phase.
        species : the kinds of grain, as :class:`Species` or dicts of their arguments
            (diameter in σ, mass in m or density relative to the reference grain's,
            inertia_factor); default one species of reference grains (σ = 1, m = 1, K = 2/5).
        composition : number fractions of the species, one per species, summing to 1
            (optional for a single species).
        positions, velocities : optional (n, 3) arrays in σ and √(gσ) placing grains by hand
            above the plate (velocities default to zero; all grains of species 0). The drive's
            frequency still comes from ``f_star`` and ``depth``; the scene's :attr:`depth`
            and :attr:`f_star` then describe the grains placed (Σσᵢ³/area), not ``depth``.

        Reference grains start on a jittered lattice just above the plate; a mixture starts
        from random non-overlapping positions (largest grains first). All fall onto the plate
        as the run starts.
        """
        values = {}
        for name, value in (("lx", lx), ("ly", ly), ("depth", depth), ("gamma", gamma), ("f_star", f_star),
                            ("restitution", restitution), ("friction", friction), ("beta0", beta0)):
            values[name] = _float(name, value)
        values["seed"] = _int("seed", seed, 0, 2**64 - 1)
        if not isinstance(container, str):
            raise SceneError(f'invalid container = {container!r}: must be "box" or "cylinder"')
        values["container"] = container
        values["diameter"] = None if diameter is None else _float("diameter", diameter)
        if periodic is not None:
            if isinstance(periodic, (str, bytes)) or not hasattr(periodic, "__len__") or len(periodic) != 2:
                raise SceneError(f"invalid periodic = {periodic!r}: must be (x, y), each True or False")
            periodic = (_flag("periodic[0]", periodic[0]), _flag("periodic[1]", periodic[1]))
        values["periodic"] = periodic
        values["walls_shake"] = _flag("walls_shake", walls_shake)
        values["subharmonic"] = _float("subharmonic", subharmonic)
        values["phase"] = _float("phase", phase)
        kinds = [] if species is None else [_species(k, s) for k, s in enumerate(_list("species", species))]
        fractions = [] if composition is None else [
            _float(f"composition[{k}]", c) for k, c in enumerate(_list("composition", composition))]
        pos, vel = cls._hand_grains(positions, velocities)
        native = _granular.Scene.vibrated_layer(
            **values,
            species=[(s.diameter, s.mass, s.inertia_factor) for s in kinds],
            composition=fractions,
        )
        parameters = {"preset": "vibrated_layer", **values, "species": [s.as_dict() for s in kinds],
                      "composition": fractions}
        scene = cls(native, parameters)
        return scene if pos is None else scene._placed(pos, vel)

    @classmethod
    def dense_packing(
        cls,
        n: int,
        packing_fraction: float,
        *,
        species: Any = None,
        composition: Any = None,
        container: str = "periodic",
        lx: float | None = None,
        ly: float | None = None,
        temperature: float = 1.0,
        restitution: float | None = None,
        friction: float | None = None,
        beta0: float | None = None,
        grain_grain: Mapping | None = None,
        grain_wall: Mapping | None = None,
        seed: int = 1,
    ) -> "Scene":
        """A dense packing without overlap: a dense gas in a periodic cube, or a layer resting
        on a still plate. Random placement stalls near φ ≈ 0.38, so grains placed at random
        at a low φ are grown to their diameters in an elastic hard-sphere run
        (Lubachevsky–Stillinger), which reaches φ above 0.6 (see :mod:`granular.packing`).

        Parameters
        ----------
        n : number of grains.
        packing_fraction : φ, the grains' volume over the container's, in (0, 0.70]; reached
            up to round-off, the container being sized to it. Random packings jam at about
            0.64 for one size, 0.645 for two sizes of ratio 1.4 half and half, 0.70 for ratio 4
            with 1% large grains; a target beyond the jamming point is refused with a
            SceneError naming ``packing_fraction`` (after at most a few thousand events per
            grain). Walls jam grains lower: a layer 9σ thick near 0.62.
        species, composition : the kinds of grain (:class:`Species` or dicts of their
            arguments; default one species of reference grains, σ = 1, m = 1) and their
            number fractions, summing to 1 (optional for one species).
        container : "periodic", a periodic cube of side (n·⟨(π/6)σ³⟩/φ)^{1/3} without
            gravity; or "layer", periodic across ``lx`` × ``ly`` (σ, each at least 3 largest
            diameters) on a still plate at z = 0 under gravity g = 1, without a lid, grown
            between the plate and a ceiling at the height φ fixes, which is then removed.
        temperature : T = m⟨v_x²⟩ of the initial Maxwellian velocities (total momentum zero),
            in m g σ; 0 starts every grain at rest, as a layer about to be shaken usually
            wants.
        restitution, friction, beta0 : one material for every contact, with a constant
            restitution e ∈ [0, 1] (default 1), Coulomb friction μ ≥ 0 (default 0) and
            tangential restitution β0 ∈ [−1, 1] (required with friction). The default is
            elastic smooth hard spheres.
        grain_grain, grain_wall : material dicts, as :meth:`with_materials` takes them, for
            grain–grain and grain–wall (plate) contacts in full, in place of the shorthand.
        seed : seed of the random start and of the velocities; the same seed gives the same
            positions bit for bit.

        The plate of a layer is still (Γ = 0, f = 1): shake it from the start with
        ``scene.with_schedule([Change(0, frequency=f), Change(0, gamma=Γ)])``. Raises
        SceneError naming the argument and the value.
        """
        from .packing import dense_packing

        return dense_packing(n, packing_fraction, species=species, composition=composition,
                             container=container, lx=lx, ly=ly, temperature=temperature,
                             restitution=restitution, friction=friction, beta0=beta0,
                             grain_grain=grain_grain, grain_wall=grain_wall, seed=seed)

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

    def _derived(self, native: _granular.Scene) -> "Scene":
        return Scene(native, self._parameters)

    def with_schedule(self, changes: Any) -> "Scene":
        """The same scene with this schedule, replacing any it had (``[]`` removes it).

        ``changes`` is a list of :class:`Change` (e.g. from :func:`gamma_ramp`) or dicts of
        their arguments, ``{"cycle": 40, "phase": 0.25, "gamma": 3.5}``, in time order; a
        scene needs a driven plate to have a schedule. To start a modulation of Δφ with the
        run, schedule it at cycle 0: ``Change(0, modulation=(D, f_m))``. Raises SceneError
        naming ``schedule[k]`` and the value (a phase outside [0, 1), changes out of order).
        """
        entries = [_change(k, c) for k, c in enumerate(_list("schedule", changes))]
        return self._derived(self._native.with_schedule([c._native() for c in entries]))

    def with_materials(self, grain_grain: Mapping | None = None, grain_wall: Mapping | None = None, *,
                       pairs: Mapping | None = None, walls: Mapping | None = None) -> "Scene":
        """The same scene with other materials; what is not given stays as it is.

        A material is a dict: restitution e0 ∈ [0, 1] (required); law "constant" (default)
        or "velocity_dependent", e(v_n) = max[e0, 1 − (1 − e0)(|v_n|/v_c)^{3/4}];
        crossover_velocity v_c in √(gσ) (default 1, only for that law); friction μ ≥ 0
        (default 0: smooth); beta0 β0 ∈ [−1, 1] (required with friction). The dicts that
        :attr:`grain_grain` and :meth:`material` return are accepted as they are.

        Parameters
        ----------
        grain_grain, grain_wall : the materials of every grain–grain and grain–wall (plate,
            side walls, lid) contact that no override covers.
        pairs : {(a, b): material} for grains of species a and b (either order), replacing
            every pair override ({} removes them).
        walls : {a: material} for grains of species a against the container, replacing every
            wall override ({} removes them).

        Materials with friction on a scene built smooth make it rough (grains then carry
        angular velocities). Raises SceneError naming the material and the value.
        """
        def one(name: str, m: Any) -> tuple | None:
            return None if m is None else _material_args(_material(name, m))

        def pair(key: Any) -> tuple[int, int]:
            if not (isinstance(key, tuple) and len(key) == 2):
                raise SceneError(f"invalid pairs key = {key!r}: must be a pair of species (a, b)")
            return (_int(f"pairs[{key!r}]", key[0], 0, 2**32 - 1), _int(f"pairs[{key!r}]", key[1], 0, 2**32 - 1))

        native = self._native.with_materials(
            one("grain_grain", grain_grain),
            one("grain_wall", grain_wall),
            None if pairs is None else _materials("pairs", pairs, pair),
            None if walls is None else _materials("walls", walls, lambda a: _int(f"walls[{a!r}]", a, 0, 2**32 - 1)),
        )
        return self._derived(native)

    def with_heating(self, strength: float | None, kick_interval: float | None = None, pairs: int = 1) -> "Scene":
        """The same scene under white-noise heating (seed section 5.2), or without it when
        ``strength`` is None.

        At random times, ``pairs`` randomly chosen pairs of grains get opposite velocity kicks
        (momentum is conserved), each grain kicked on average every ``kick_interval`` with
        Δv = √(F·kick_interval)·G(0, 1) per component, so that every velocity component
        diffuses at d⟨v²⟩/dt = F whatever the interval. In a mixture a pair gets the impulses
        ±ξ·√(mᵢmⱼ) (ξ with variance F·kick_interval per component), so that the gas gains
        (3/2)·F·M of kinetic energy per unit time, M being its total mass.

        Parameters
        ----------
        strength : F > 0 in g^{3/2}σ^{1/2} (velocity² per time).
        kick_interval : mean time between kicks of one grain, in √(σ/g); by default a tenth of
            the Enskog mean free time at the initial temperature, as in the seed.
        pairs : pairs kicked together at each kick time (1 to n/2).

        Heating needs a gas without gravity; raises SceneError naming the field and the value.
        """
        strength = None if strength is None else _float("strength", strength)
        kick_interval = None if kick_interval is None else _float("kick_interval", kick_interval)
        return self._derived(self._native.with_heating(strength, kick_interval, _int("pairs", pairs, 0, 2**32 - 1)))

    def with_collapse(self, contact_time: float | None = None, tc_model: bool | None = None,
                      resting_lift: bool | None = None) -> "Scene":
        """The same scene with collapse protection changed where given.

        Parameters
        ----------
        contact_time : t_c in √(σ/g) (default 1e-5, about 40 ns for the seed's 165 µm grains);
            > 0 under gravity, ≥ 0 in a gas (0 switches both rules off).
        tc_model : the TC model of Luding and McNamara: a collision within t_c of either
            grain's previous one is elastic and smooth, which stops inelastic collapse.
        resting_lift : a grain that would stay on the plate leaves it at ½(g + max|z̈_p|)·t_c,
            so that its next contact comes no sooner than t_c.
        """
        return self._derived(self._native.with_collapse(
            None if contact_time is None else _float("contact_time", contact_time),
            None if tc_model is None else _flag("tc_model", tc_model),
            None if resting_lift is None else _flag("resting_lift", resting_lift),
        ))

    def with_numerics(self, cell_width: float | None = None, root_tolerance: float | None = None,
                      sort_interval: float | None = None,
                      neighbour_skin: float | str | None = None) -> "Scene":
        """The same scene with the numerical settings that trade speed against error changed
        where given (the benchmark report shows the trade for each).

        Parameters
        ----------
        cell_width : cells are at least this many largest diameters (of their size class) wide,
            from 1 (the default) to 100; wider cells cross less often and test more pairs.
            The trajectory is the same physics either way.
        root_tolerance : gap in σ below which a grain touches the plate or a shaking lid
            (default 1e-12, up to 1e-3): where the plate solver stops, and so, with what the
            clock resolves (4·|speed|·ε·t), the largest gap it leaves at a contact.
        sort_interval : grains are sorted in memory by cell every this many events per grain
            (default 20; 0 never), which keeps runs of 10⁵ grains and more from waiting on
            memory. It changes the speed only: the trajectory is the same bit for bit.
        neighbour_skin : ``"auto"`` (the default), 0 for cells, or a skin from 0 to 1 in
            largest diameters for neighbour lists: each grain then tests only the grains whose
            list centres were within a diameter and two skins when its list was built, and the
            list is built again when the grain has moved a skin. Lists need a box periodic
            along x, y and z, diameters within a factor 2 and sides of at least three list
            reaches, σ(1 + 2·skin). ``"auto"`` takes 0.3 where lists fit and φ ≥ 1/3 (where
            they are faster, by half at φ = 0.45) and cells otherwise;
            :attr:`Simulation.neighbour_skin` says which a run uses. The physics is the same
            either way; the trajectory differs by round-off.
        """
        if neighbour_skin is not None and not isinstance(neighbour_skin, str):
            neighbour_skin = _float("neighbour_skin", neighbour_skin)
        return self._derived(self._native.with_numerics(
            None if cell_width is None else _float("cell_width", cell_width),
            None if root_tolerance is None else _float("root_tolerance", root_tolerance),
            None if sort_interval is None else _float("sort_interval", sort_interval),
            neighbour_skin,
        ))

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
        """Γ = max|z̈_p|/g: A(2πf)²/g, plus the subharmonic's share when A₂ > 0 (None without
        a plate)."""
        return self._native.gamma

    @property
    def depth(self) -> float | None:
        """Layer depth N in σ: as given to :meth:`vibrated_layer`, or else (grains placed by
        hand with ``positions=`` or :meth:`with_grains`, or another preset) the grain volume
        per unit plate area in units of the reference grain's, Σσᵢ³/area (n/area for
        reference grains; None without a plate)."""
        if not self.has_plate:
            return None
        if self._parameters and "depth" in self._parameters and not self._parameters.get("placed_by_hand"):
            return self._parameters["depth"]
        return float(np.sum(self._diameters() ** 3)) / self._plate_area()

    @property
    def f_star(self) -> float | None:
        """f* = f·√(H/g) with H = depth·σ (None without a plate)."""
        f, depth = self.frequency, self.depth
        if f is None or depth is None:
            return None
        return f * math.sqrt(depth / self.gravity) if self.gravity > 0 else None

    @property
    def packing_fraction(self) -> float:
        """Volume fraction of grains in the container, Σ(π/6)σᵢ³ / V with V = Lx·Ly·Lz for a
        box and (π/4)D²·Lz for a cylinder."""
        return float(np.sum(np.pi / 6.0 * self._diameters() ** 3)) / (self._plate_area() * self.box_size[2])

    def _diameters(self) -> np.ndarray:
        return np.array([s["diameter"] for s in self.species])[self._native.grain_species()]

    def _plate_area(self) -> float:
        lx, ly, _ = self.box_size
        return math.pi / 4.0 * lx * lx if self.container == "cylinder" else lx * ly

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
    def container(self) -> str:
        """The container's outline: "box" or "cylinder" (a vertical cylinder inscribed in the
        square of :attr:`box_size`, its axis at (Lx/2, Ly/2))."""
        return self._native.container

    @property
    def walls_shake(self) -> bool:
        """Whether the side walls move up and down with the plate."""
        return self._native.walls_shake

    @property
    def drive(self) -> dict | None:
        """The plate's motion at t = 0 (None without a plate): amplitude A (σ), frequency f
        (1/√(σ/g)), gamma Γ = max|z̈_p|/g, subharmonic_amplitude A₂ (σ), phase_shift Δφ₀ (rad) and
        modulation, {depth D (rad), frequency f_m (1/√(σ/g))} or None, of
        z_p = A sin 2πft + A₂ sin(πft + Δφ₀ + D sin 2πf_m t)."""
        return self._native.drive

    @property
    def subharmonic(self) -> float | None:
        """A₂/A, the subharmonic amplitude relative to the main one (None without a plate;
        inf for a subharmonic on a plate otherwise still)."""
        d = self.drive
        if d is None:
            return None
        if d["amplitude"] == 0.0:
            return 0.0 if d["subharmonic_amplitude"] == 0.0 else math.inf
        return d["subharmonic_amplitude"] / d["amplitude"]

    @property
    def subharmonic_amplitude(self) -> float | None:
        """A₂ in σ (None without a plate)."""
        d = self.drive
        return None if d is None else d["subharmonic_amplitude"]

    @property
    def phase_shift(self) -> float | None:
        """Δφ₀ in radians, the subharmonic's phase at t = 0 (None without a plate)."""
        d = self.drive
        return None if d is None else d["phase_shift"]

    @property
    def schedule(self) -> list[Change]:
        """The scheduled changes, in time order (empty without a schedule)."""
        return [Change._from_native(entry) for entry in self._native.schedule]

    @property
    def heating(self) -> dict | None:
        """White-noise heating, {strength F (g^{3/2}σ^{1/2}), kick_interval (√(σ/g), None for
        the default), pairs}, or None without heating."""
        return self._native.heating

    @property
    def collapse(self) -> dict:
        """Collapse protection: {contact_time t_c (√(σ/g)), tc_model, resting_lift}."""
        return self._native.collapse

    @property
    def numerics(self) -> dict:
        """Numerical settings: {cell_width (largest diameters), root_tolerance (σ),
        sort_interval (events per grain), neighbour_skin (largest diameters, 0 for cells,
        ``"auto"`` for the engine's choice)}."""
        return self._native.numerics

    @property
    def pair_materials(self) -> dict[tuple[int, int], dict]:
        """Per species-pair overrides of :attr:`grain_grain`, {(a, b): material}."""
        return dict(self._native.pair_materials)

    @property
    def wall_materials(self) -> dict[int, dict]:
        """Per species overrides of :attr:`grain_wall`, {a: material}."""
        return dict(self._native.wall_materials)

    def material(self, a: int, b: int) -> dict:
        """The grain–grain material of species a with b, overrides included."""
        return self._native.material(_int("a", a, 0, 2**32 - 1), _int("b", b, 0, 2**32 - 1))

    def wall_material(self, a: int) -> dict:
        """The grain–wall material of species a, overrides included."""
        return self._native.wall_material(_int("a", a, 0, 2**32 - 1))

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
        parts = [f"n={self.n}"]
        if self.container == "cylinder":
            parts.append(f"cylinder D={_fmt(lx)} (box ({_fmt(lx)}, {_fmt(ly)}, {_fmt(lz)}))")
        else:
            parts.append(f"box=({_fmt(lx)}, {_fmt(ly)}, {_fmt(lz)})")
        parts.append(f"periodic={per}")
        if self.has_plate:
            drive = f"Γ={_fmt(self.gamma)}"
            if self.f_star is not None:
                drive += f", f*={_fmt(self.f_star)}"
            drive += f" (A={_fmt(self.amplitude)}σ, f={_fmt(self.frequency)})"
            if self.subharmonic_amplitude:
                drive += f", A₂/A={_fmt(self.subharmonic)}, Δφ={_fmt(self.phase_shift)}"
            parts.append(drive)
            if self.walls_shake:
                parts.append("walls shake")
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
        if self.pair_materials or self.wall_materials:
            parts.append(f"overrides={len(self.pair_materials) + len(self.wall_materials)}")
        if len(self.species) > 1:
            parts.append(f"species={len(self.species)}")
        schedule = self._native.schedule
        if schedule:
            parts.append(f"schedule={len(schedule)} changes")
        if self.heating is not None:
            parts.append(f"heating F={_fmt(self.heating['strength'])}")
        parts.append(f"seed={self.seed}")
        return "Scene(" + ", ".join(parts) + ")"
