"""Dense scenes: grains grown to a high packing fraction without overlap, as a dense gas in a
periodic cube or as a layer resting on a plate (the engine of :meth:`Scene.dense_packing`).

Random placement stalls near φ ≈ 0.38; here grains placed at a low φ swell in an
event-driven run of elastic hard spheres (Lubachevsky–Stillinger growth) until they reach
their diameters, staying a thermal gas throughout so that they find room for one another.

Units: σ = 1 (the reference grain's diameter), m = 1, g = 1.
"""

from __future__ import annotations

from typing import Any

from . import _granular
from ._args import integer as _int, material as _material, material_args as _material_args
from ._args import real as _float
from ._granular import SceneError

__all__ = ["dense_packing", "CONTAINERS"]

#: The regions a packing fills.
CONTAINERS = ("periodic", "layer")


def dense_packing(n: Any, packing_fraction: Any, *, species: Any = None, composition: Any = None,
                  container: Any = "periodic", lx: Any = None, ly: Any = None, temperature: Any = 1.0,
                  restitution: Any = None, friction: Any = None, beta0: Any = None,
                  grain_grain: Any = None, grain_wall: Any = None, seed: Any = 1):
    """See :meth:`granular.Scene.dense_packing`."""
    from .scene import Scene, Species, _list, _species

    values = {
        "n": _int("n", n, 0, 2**32 - 1),  # grain ids are 32-bit
        "packing_fraction": _float("packing_fraction", packing_fraction),
    }
    kinds = [_species(k, s) for k, s in enumerate(_list("species", species))] if species is not None else None
    if composition is None:
        fractions = [1.0] if kinds is None or len(kinds) == 1 else []
    else:
        fractions = [_float(f"composition[{k}]", c) for k, c in enumerate(_list("composition", composition))]
    if kinds is None:
        kinds = [Species(1.0)]
    if not isinstance(container, str):
        raise SceneError(f"invalid container = {container!r}: must be one of {', '.join(CONTAINERS)}")
    values["container"] = container
    values["lx"] = None if lx is None else _float("lx", lx)
    values["ly"] = None if ly is None else _float("ly", ly)
    values["temperature"] = _float("temperature", temperature)

    contacts = {"grain_grain": grain_grain, "grain_wall": grain_wall}
    full = {name: None if m is None else _material(name, m) for name, m in contacts.items()}
    materials = {name: None if m is None else _material_args(m) for name, m in full.items()}
    shorthand = {"restitution": restitution, "friction": friction, "beta0": beta0}
    if all(m is not None for m in materials.values()):
        given = [(k, v) for k, v in shorthand.items() if v is not None]
        if given:
            raise SceneError(f"invalid {given[0][0]} = {given[0][1]!r}: grain_grain and grain_wall set every "
                             "contact's material; give the shorthand or both materials, not both")
    e = 1.0 if restitution is None else _float("restitution", restitution)
    mu = 0.0 if friction is None else _float("friction", friction)
    if beta0 is None:
        if mu > 0.0 and not all(m is not None for m in materials.values()):
            raise SceneError("invalid beta0 = None: grains with friction need beta0, the largest tangential "
                             "restitution in [-1, 1] (the seed's grains: 0.35)")
        beta0 = -1.0
    values.update(restitution=e, friction=mu, beta0=_float("beta0", beta0))
    values["seed"] = _int("seed", seed, 0, 2**64 - 1)

    native = _granular.dense_packing(
        **values,
        species=[(s.diameter, s.mass, s.inertia_factor) for s in kinds],
        composition=fractions,
        **materials,
    )
    parameters = {"preset": "dense_packing", **values, "species": [s.as_dict() for s in kinds],
                  "composition": fractions, **full}
    return Scene(native, parameters)
