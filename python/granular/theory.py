"""Kinetic-theory references for granular gases of reference grains (σ = 1, m = 1, d = 3),
the values the presets are built on and runs are compared against.

Each function takes a number or an array (it is applied elementwise) and returns the same.

    >>> from granular import theory
    >>> theory.sonine_a2_heated(0.9)          # a₂ of the heated gas at e = 0.9
    >>> theory.enskog_collision_frequency(0.0429, temperature=1.0)

Units: temperature T = m⟨v_x²⟩ in m g σ, frequencies in 1/√(σ/g).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _granular

__all__ = ["sonine_a2_heated", "sonine_a2_cooling", "contact_value", "enskog_collision_frequency"]


def _elementwise(function, *arguments: Any) -> Any:
    """`function` of scalars applied to numbers or arrays, a float for numbers."""
    arrays = [np.asarray(a, dtype=np.float64) for a in arguments]
    if all(a.ndim == 0 for a in arrays):
        return function(*(float(a) for a in arrays))
    return np.vectorize(function, otypes=[np.float64])(*arrays)


def _check(name: str, value: Any, ok, expected: str) -> None:
    array = np.asarray(value, dtype=np.float64)
    bad = ~ok(array)
    if np.any(bad):
        shown = array if array.ndim == 0 else array[bad].ravel()[0]
        raise ValueError(f"invalid {name} = {float(shown)}: {expected}")


def _restitution(e: Any) -> None:
    _check("restitution", e, lambda a: (a >= 0.0) & (a <= 1.0), "must be in [0, 1]")


def _packing_fraction(phi: Any) -> None:
    _check("packing_fraction", phi, lambda a: (a >= 0.0) & (a < 1.0), "must be in [0, 1)")


def sonine_a2_heated(restitution: Any) -> Any:
    """Sonine coefficient a₂ of white-noise-heated inelastic hard spheres (van Noije and
    Ernst; the seed's eq. 5.12): the velocity distribution's first departure from a Gaussian,
    ⟨|v|⁴⟩/⟨|v|²⟩² = (5/3)(1 + a₂) in three dimensions. ``restitution`` e ∈ [0, 1].

    It describes a dilute, homogeneous gas, to first order in Sonine polynomials. Simulated
    dilute gases (φ = 0.005) give a₂ = 0.0261 at e = 0.5 and −0.0127 at e = 0.9, against
    0.0256 and −0.0118; denser ones lie above it, as in the seed's fig. 5.7: at e = 0.5,
    a₂ ≈ 0.029 at φ = 0.0429 and 0.039 at 0.214."""
    _restitution(restitution)
    return _elementwise(_granular.sonine_a2_heated, restitution)


def sonine_a2_cooling(restitution: Any) -> Any:
    """Sonine coefficient a₂ of the homogeneous cooling state of inelastic hard spheres (van
    Noije and Ernst). ``restitution`` e ∈ [0, 1]."""
    _restitution(restitution)
    return _elementwise(_granular.sonine_a2_cooling, restitution)


def contact_value(packing_fraction: Any) -> Any:
    """Carnahan–Starling pair correlation at contact, g(σ) = (1 − φ/2)/(1 − φ)³, at packing
    fraction φ ∈ [0, 1): how much denser than average the gas is at a grain's surface."""
    _packing_fraction(packing_fraction)
    return _elementwise(_granular.contact_value, packing_fraction)


def enskog_collision_frequency(packing_fraction: Any, temperature: Any = 1.0) -> Any:
    """Enskog collision frequency per grain, ν_E = 4nσ²g(σ)√(πT/m), in 1/√(σ/g), at packing
    fraction φ ∈ [0, 1) (number density n = 6φ/π) and temperature T = m⟨v_x²⟩ ≥ 0 (in m g σ).
    Each collision involves two grains, so a gas of N grains has Nν_E/2 collisions per unit
    time."""
    _packing_fraction(packing_fraction)
    _check("temperature", temperature, lambda a: a >= 0.0, "must be >= 0")
    return _elementwise(_granular.enskog_collision_frequency, packing_fraction, temperature)
