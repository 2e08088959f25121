"""Reading Python arguments into the plain forms the native module takes.

These checks are about the form of an argument (a number, an integer, a dict with the right
keys); whether a value is physically allowed is decided by the engine, which names the field
and the value in its message.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from typing import Any

from ._granular import SceneError

#: The keys of a material dict (``smooth``, as the properties give it, is derived and ignored).
MATERIAL_KEYS = ("restitution", "law", "crossover_velocity", "friction", "beta0")


def real(name: str, value: Any) -> float:
    """`value` as a float, or a SceneError naming the parameter (NaN passes: the engine names it)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise SceneError(f"invalid {name} = {value!r}: must be a real number")
    return float(value)


def integer(name: str, value: Any, low: int, high: int) -> int:
    """`value` as an int in [low, high], or a SceneError naming the parameter."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise SceneError(f"invalid {name} = {value!r}: must be an integer")
    value = int(value)
    if not low <= value <= high:
        expected = f"an integer >= {low}" if high >= 2**63 - 1 else f"an integer in [{low}, {high}]"
        raise SceneError(f"invalid {name} = {value}: must be {expected}")
    return value


def flag(name: str, value: Any) -> bool:
    """`value` as a bool, or a SceneError naming the parameter."""
    if not isinstance(value, bool):
        raise SceneError(f"invalid {name} = {value!r}: must be True or False")
    return value


def material(name: str, value: Any) -> dict:
    """A material dict in full: restitution e0 (required), law ("constant" by default, or
    "velocity_dependent"), crossover_velocity (√(gσ); 1 by default for the velocity-dependent
    law, None for the constant one), friction μ (0 by default) and beta0 (required with
    friction; −1, i.e. smooth, without)."""
    if not isinstance(value, Mapping):
        raise SceneError(f"invalid {name} = {value!r}: must be a dict of {', '.join(MATERIAL_KEYS)}")
    unknown = sorted(set(value) - set(MATERIAL_KEYS) - {"smooth"})
    if unknown:
        raise SceneError(
            f"invalid {name}.{unknown[0]} = {value[unknown[0]]!r}: not a material parameter "
            f"(they are {', '.join(MATERIAL_KEYS)})"
        )
    if "restitution" not in value:
        raise SceneError(f"invalid {name} = {dict(value)!r}: needs restitution (e0)")
    restitution = real(f"{name}.restitution", value["restitution"])
    friction = real(f"{name}.friction", value.get("friction", 0.0))
    beta0 = value.get("beta0")
    if beta0 is None:
        if friction > 0.0:
            raise SceneError(
                f"invalid {name}.beta0 = None: a material with friction needs beta0, the largest "
                "tangential restitution in [-1, 1] (the seed's grains: 0.35)"
            )
        beta0 = -1.0
    beta0 = real(f"{name}.beta0", beta0)
    law = value.get("law", "constant")
    if not isinstance(law, str):
        raise SceneError(f'invalid {name}.law = {law!r}: must be "constant" or "velocity_dependent"')
    crossover = value.get("crossover_velocity")
    if law == "velocity_dependent" and crossover is None:
        crossover = 1.0
    if crossover is not None:
        crossover = real(f"{name}.crossover_velocity", crossover)
    return {"restitution": restitution, "law": law, "crossover_velocity": crossover,
            "friction": friction, "beta0": beta0}


def material_args(m: dict) -> tuple:
    """A full material dict as the native module takes it."""
    return (m["restitution"], m["law"], m["crossover_velocity"], m["friction"], m["beta0"])
