"""Units: from SI to the internal units (σ = 1, m = 1, g = 1) and back, and the plate drive
in its three parametrizations.

Internal units: lengths in the grain diameter σ, masses in the grain mass m, accelerations
in g, so times are in √(σ/g), velocities in √(gσ), frequencies in 1/√(σ/g) and energies in
m g σ. For the seed's 165 µm bronze spheres, √(σ/g) ≈ 4.1 ms and √(gσ) ≈ 4.0 cm/s.

    >>> u = Units(diameter=165e-6)            # bronze, g = 9.81 m/s²
    >>> u.to_si(1.0, "time")                  # 0.0041 s
    >>> f = u.from_si(30.0, "frequency")      # 30 Hz in 1/√(σ/g)

A vibrated layer's drive z_p(t) = A·sin(2πft) is set by any of (Γ, f*, N), (A, f) or
(a_max, V_max, f): Γ = A(2πf)²/g, f* = f·√(H/g) with H = Nσ the layer depth, a_max = A(2πf)²
and V_max = 2πAf. :class:`Drive` stores (A, f, N) and derives the rest;
:func:`drive_from_gamma`, :func:`drive_from_amplitude` and :func:`drive_from_vmax` build it
in internal units, :meth:`Units.drive_from_si` from SI values.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Units", "Drive", "drive_from_gamma", "drive_from_amplitude", "drive_from_vmax", "QUANTITIES"]

#: The quantities :meth:`Units.to_si` and :meth:`Units.from_si` convert, with their SI unit.
QUANTITIES = {
    "length": "m",
    "time": "s",
    "velocity": "m/s",
    "acceleration": "m/s²",
    "frequency": "Hz",
    "angular_velocity": "rad/s",
    "mass": "kg",
    "energy": "J",
}

#: Mass density of bronze, kg/m³ (the default material).
BRONZE_DENSITY = 8.9e3


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"invalid {name} = {value!r}: must be a finite number > 0")
    return float(value)


def _non_negative(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value >= 0):
        raise ValueError(f"invalid {name} = {value!r}: must be a finite number >= 0")
    return float(value)


class Units:
    """The SI values of the internal units, for grains of diameter ``diameter`` (m) and either
    mass density ``density`` (kg/m³; bronze, 8.9·10³, when neither is given) or ``mass``
    (kg), under gravity ``g`` (m/s²).

    The seed quotes 5.5 g/cm³ for its bronze spheres (chapter 3): pass ``density=5.5e3`` to
    match its masses and energies; lengths, times and velocities do not depend on it.
    """

    __slots__ = ("diameter", "mass", "g")

    def __init__(self, diameter: float = 165e-6, density: float | None = None, g: float = 9.81, *,
                 mass: float | None = None):
        self.diameter = _positive("diameter", diameter)
        self.g = _positive("g", g)
        if density is not None and mass is not None:
            raise ValueError("give density= or mass=, not both")
        if mass is not None:
            self.mass = _positive("mass", mass)
        else:
            rho = BRONZE_DENSITY if density is None else _positive("density", density)
            self.mass = rho * math.pi / 6.0 * self.diameter**3

    @property
    def density(self) -> float:
        """Mass density of a grain, kg/m³."""
        return self.mass / (math.pi / 6.0 * self.diameter**3)

    def scale(self, quantity: str) -> float:
        """The SI value of one internal unit of ``quantity`` (one of :data:`QUANTITIES`):
        σ in m, √(σ/g) in s, √(gσ) in m/s, g in m/s², 1/√(σ/g) in Hz (and rad/s), m in kg,
        m g σ in J."""
        time = math.sqrt(self.diameter / self.g)
        scales = {
            "length": self.diameter,
            "time": time,
            "velocity": math.sqrt(self.g * self.diameter),
            "acceleration": self.g,
            "frequency": 1.0 / time,
            "angular_velocity": 1.0 / time,
            "mass": self.mass,
            "energy": self.mass * self.g * self.diameter,
        }
        try:
            return scales[quantity]
        except KeyError:
            raise ValueError(f"invalid quantity = {quantity!r}: must be one of {list(QUANTITIES)}") from None

    def to_si(self, value: Any, quantity: str) -> Any:
        """``value`` (a number or an array) of ``quantity`` in internal units, in SI."""
        return _times(value, self.scale(quantity))

    def from_si(self, value: Any, quantity: str) -> Any:
        """``value`` (a number or an array) of ``quantity`` in SI, in internal units."""
        return _times(value, 1.0 / self.scale(quantity))

    def drive_to_si(self, drive: "Drive") -> dict:
        """The drive in SI: amplitude (m), frequency (Hz), v_max (m/s), a_max (m/s²), and the
        dimensionless gamma, f_star and depth (None where the depth is unknown)."""
        return {
            "amplitude": self.to_si(drive.amplitude, "length"),
            "frequency": self.to_si(drive.frequency, "frequency"),
            "v_max": self.to_si(drive.v_max, "velocity"),
            "a_max": self.to_si(drive.a_max, "acceleration"),
            "gamma": drive.gamma,
            "f_star": drive.f_star,
            "depth": drive.depth,
        }

    def drive_from_si(self, *, frequency: float | None = None, amplitude: float | None = None,
                      gamma: float | None = None, v_max: float | None = None, a_max: float | None = None,
                      depth: float | None = None) -> "Drive":
        """The drive from SI values: ``frequency`` (Hz) with one of ``amplitude`` (m),
        ``gamma``, ``v_max`` (m/s) or ``a_max`` (m/s²); or, without a frequency, both
        ``a_max`` and ``v_max``. ``depth`` is the layer depth N in grain diameters."""
        given = {k: v for k, v in (("amplitude", amplitude), ("gamma", gamma), ("v_max", v_max),
                                   ("a_max", a_max)) if v is not None}
        if frequency is None:
            if set(given) != {"a_max", "v_max"}:
                raise ValueError(f"drive_from_si() takes frequency= with one of amplitude=, gamma=, v_max= "
                                 f"or a_max=, or else a_max= and v_max=; got {sorted(given) or 'none of them'}")
            return drive_from_vmax(self.from_si(v_max, "velocity"), depth=depth,
                                   a_max=self.from_si(a_max, "acceleration"))
        if len(given) != 1:
            raise ValueError(f"drive_from_si() takes frequency= with exactly one of amplitude=, gamma=, v_max= "
                             f"or a_max=; got {sorted(given) or 'none of them'}")
        f = self.from_si(frequency, "frequency")
        if amplitude is not None:
            return drive_from_amplitude(self.from_si(amplitude, "length"), f, depth)
        if v_max is not None:
            return drive_from_vmax(self.from_si(v_max, "velocity"), f, depth)
        gamma = gamma if gamma is not None else self.from_si(a_max, "acceleration")
        return drive_from_gamma(gamma, depth=depth, frequency=f)

    def __repr__(self) -> str:
        return (f"Units(diameter={self.diameter!r} m, density={self.density:.6g} kg/m³, "
                f"mass={self.mass:.6g} kg, g={self.g!r} m/s²)")


def _times(value: Any, factor: float) -> Any:
    if isinstance(value, numbers.Real) and not isinstance(value, bool):
        return float(value) * factor
    return np.asarray(value, dtype=np.float64) * factor


@dataclass(frozen=True)
class Drive:
    """A sinusoidal plate drive z_p(t) = A·sin(2πft) in internal units (g = 1).

    Attributes
    ----------
    amplitude : A, in σ.
    frequency : f, in 1/√(σ/g).
    depth : layer depth N, in σ (H = Nσ), or None where unknown; needed for f* only.
    """

    amplitude: float
    frequency: float
    depth: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", _non_negative("amplitude", self.amplitude))
        object.__setattr__(self, "frequency", _positive("frequency", self.frequency))
        if self.depth is not None:
            object.__setattr__(self, "depth", _positive("depth", self.depth))

    @property
    def omega(self) -> float:
        """Angular frequency 2πf, in 1/√(σ/g)."""
        return 2.0 * math.pi * self.frequency

    @property
    def gamma(self) -> float:
        """Γ = A(2πf)²/g."""
        return self.amplitude * self.omega**2

    @property
    def a_max(self) -> float:
        """Largest plate acceleration A(2πf)², in g (equal to Γ)."""
        return self.amplitude * self.omega**2

    @property
    def v_max(self) -> float:
        """Largest plate velocity 2πAf, in √(gσ)."""
        return self.amplitude * self.omega

    @property
    def f_star(self) -> float | None:
        """f* = f·√(H/g) with H = Nσ (None where the depth is unknown)."""
        return None if self.depth is None else self.frequency * math.sqrt(self.depth)

    @property
    def period(self) -> float:
        """1/f, in √(σ/g)."""
        return 1.0 / self.frequency

    def as_dict(self) -> dict:
        """Every parametrization at once: amplitude, frequency, depth, gamma, f_star, v_max, a_max."""
        return {"amplitude": self.amplitude, "frequency": self.frequency, "depth": self.depth,
                "gamma": self.gamma, "f_star": self.f_star, "v_max": self.v_max, "a_max": self.a_max}

    def layer_arguments(self) -> dict:
        """``gamma``, ``f_star`` and ``depth`` for :meth:`granular.Scene.vibrated_layer`."""
        if self.depth is None:
            raise ValueError("this drive has no depth; build it with depth= to get f* for a layer")
        return {"gamma": self.gamma, "f_star": self.f_star, "depth": self.depth}


def drive_from_gamma(gamma: float, f_star: float | None = None, depth: float | None = None, *,
                     frequency: float | None = None) -> Drive:
    """The drive of acceleration Γ and either scaled frequency f* of a layer ``depth`` grains
    deep (f = f*/√N) or ``frequency`` f in 1/√(σ/g) (``depth`` then optional)."""
    gamma = _non_negative("gamma", gamma)
    if (f_star is None) == (frequency is None):
        raise ValueError("drive_from_gamma() takes exactly one of f_star= (with depth=) or frequency=")
    if f_star is not None:
        if depth is None:
            raise ValueError("drive_from_gamma(): f_star= needs depth= (f* = f·√(Nσ/g))")
        frequency = _positive("f_star", f_star) / math.sqrt(_positive("depth", depth))
    f = _positive("frequency", frequency)
    return Drive(gamma / (2.0 * math.pi * f) ** 2, f, depth)


def drive_from_amplitude(amplitude: float, frequency: float, depth: float | None = None) -> Drive:
    """The drive of amplitude A (σ) and frequency f (1/√(σ/g)), for a layer ``depth`` deep."""
    return Drive(amplitude, frequency, depth)


def drive_from_vmax(v_max: float, frequency: float | None = None, depth: float | None = None, *,
                    a_max: float | None = None) -> Drive:
    """The drive of largest plate velocity V_max = 2πAf (√(gσ)) and either ``frequency`` f
    (1/√(σ/g)) or largest acceleration ``a_max`` = A(2πf)² (g), so that f = a_max/(2πV_max).
    ``depth``, the layer depth N in grain diameters, is needed only for the drive's f*."""
    v_max = _non_negative("v_max", v_max)
    if (frequency is None) == (a_max is None):
        raise ValueError("drive_from_vmax() takes exactly one of frequency= or a_max=")
    if a_max is not None:
        frequency = _positive("a_max", a_max) / (2.0 * math.pi * _positive("v_max", v_max))
    f = _positive("frequency", frequency)
    return Drive(v_max / (2.0 * math.pi * f), f, depth)
