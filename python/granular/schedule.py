"""Schedules: changes of the drive or the materials at given drive cycles during a run.

A change comes at phase ``phase`` ∈ [0, 1) of drive cycle ``cycle`` (cycles counted from
t = 0) and sets one thing. A change of the plate's motion takes effect at the first instant
from then at which the plate's position is the same under the old and the new motion, so the
plate never jumps (``Simulation.diagnostics["largest_plate_jump"]`` reports any jump).

    >>> ramp = gr.gamma_ramp(2.0, 4.0, 0.5, every_cycles=20)       # up and back down
    >>> scene = gr.Scene.vibrated_layer(gamma=2.0).with_schedule(ramp)
    >>> scene = scene.with_schedule([gr.Change(0, modulation=(0.5, 0.01)),
    ...                              {"cycle": 100, "phase": 0.25, "friction": 0.0}])

Units: lengths in σ, frequencies in 1/√(σ/g), angles in radians.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from . import _args, _granular
from ._granular import SceneError

__all__ = ["Change", "gamma_ramp", "SETTINGS"]

#: What a change can set, in the order :class:`Change` takes them.
SETTINGS = ("gamma", "frequency", "subharmonic_amplitude", "phase_shift", "modulation",
            "friction", "restitution", "grain_grain", "grain_wall")


class Change:
    """One scheduled change: at phase ``phase`` of drive cycle ``cycle``, set exactly one of

    gamma : Γ = A(2πf)²/g at the present frequency (the amplitude A follows).
    frequency : f in 1/√(σ/g), keeping the amplitude (so Γ follows) and the phase.
    subharmonic_amplitude : A₂ in σ, the amplitude of the term A₂ sin(πft + Δφ).
    phase_shift : Δφ₀ in radians: a step in the subharmonic's phase.
    modulation : Δφ's slow modulation D·sin(2πf_m t), as (D, f_m) or {"depth": D (rad),
        "frequency": f_m (1/√(σ/g))}; it starts from zero at the change (D = 0 stops it).
    friction : μ of every grain–grain and grain–wall material.
    restitution : e0 of every grain–grain and grain–wall material.
    grain_grain, grain_wall : a whole material (a dict as :attr:`Scene.grain_grain` gives
        it) for every grain–grain or grain–wall contact, per-species overrides included.

    ``cycle`` is an integer ≥ 0 and ``phase`` lies in [0, 1); a schedule's changes must come
    in time order. The engine checks the values when the schedule is given to a scene
    (:meth:`Scene.with_schedule`), naming ``schedule[k]`` and the value.
    """

    __slots__ = ("_cycle", "_phase", "_setting", "_value")

    def __init__(
        self,
        cycle: int,
        phase: float = 0.0,
        *,
        gamma: float | None = None,
        frequency: float | None = None,
        subharmonic_amplitude: float | None = None,
        phase_shift: float | None = None,
        modulation: Any = None,
        friction: float | None = None,
        restitution: float | None = None,
        grain_grain: Mapping | None = None,
        grain_wall: Mapping | None = None,
    ):
        values = (gamma, frequency, subharmonic_amplitude, phase_shift, modulation, friction, restitution,
                  grain_grain, grain_wall)
        self._read("", cycle, phase, {name: value for name, value in zip(SETTINGS, values) if value is not None})

    def _read(self, prefix: str, cycle: Any, phase: Any, given: dict) -> None:
        """Checks the form of the arguments, naming them as ``{prefix}cycle`` etc."""
        if len(given) != 1:
            what = ", ".join(given) if given else "nothing"
            raise SceneError(f"invalid {prefix.rstrip('.') or 'Change'} = sets {what}: must set exactly one of "
                             f"{', '.join(SETTINGS)}")
        (setting, value), = given.items()
        self._cycle = _args.integer(f"{prefix}cycle", cycle, 0, 2**64 - 1)
        self._phase = _args.real(f"{prefix}phase", phase)
        self._setting = setting
        if setting == "modulation":
            self._value = _modulation(f"{prefix}modulation", value)
        elif setting in ("grain_grain", "grain_wall"):
            self._value = _args.material(f"{prefix}{setting}", value)
        else:
            self._value = _args.real(f"{prefix}{setting}", value)

    @property
    def cycle(self) -> int:
        """The drive cycle the change comes in (counted from t = 0)."""
        return self._cycle

    @property
    def phase(self) -> float:
        """The phase within that cycle, in [0, 1)."""
        return self._phase

    @property
    def setting(self) -> str:
        """What the change sets: one of :data:`SETTINGS`."""
        return self._setting

    @property
    def value(self) -> Any:
        """The new value: a float, a modulation dict {depth, frequency} or a material dict."""
        value = self._value
        return dict(value) if isinstance(value, dict) else value

    def as_dict(self) -> dict:
        """``{"cycle": …, "phase": …, setting: value}``, the form :meth:`Scene.with_schedule`
        also takes."""
        return {"cycle": self._cycle, "phase": self._phase, self._setting: self.value}

    def _native(self) -> tuple:
        value = self._value
        if self._setting == "modulation":
            value = (value["depth"], value["frequency"])
        elif self._setting in ("grain_grain", "grain_wall"):
            value = _args.material_args(value)
        return (self._cycle, self._phase, self._setting, value)

    @classmethod
    def _from_native(cls, entry: tuple) -> "Change":
        cycle, phase, setting, value = entry
        return cls(cycle, phase, **{setting: value})

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Change):
            return NotImplemented
        return self.as_dict() == other.as_dict()

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"Change({self._cycle}, {self._phase!r}, {self._setting}={self._value!r})"


def _modulation(name: str, value: Any) -> dict:
    if isinstance(value, Mapping):
        if set(value) != {"depth", "frequency"}:
            raise SceneError(f"invalid {name} = {dict(value)!r}: must be {{'depth': D, 'frequency': f_m}}")
        depth, frequency = value["depth"], value["frequency"]
    elif isinstance(value, Sequence) and not isinstance(value, str) and len(value) == 2:
        depth, frequency = value
    else:
        raise SceneError(f"invalid {name} = {value!r}: must be (depth, frequency) or a dict of them")
    return {"depth": _args.real(f"{name}.depth", depth), "frequency": _args.real(f"{name}.frequency", frequency)}


def change(k: int, entry: Any) -> Change:
    """Entry ``k`` of a schedule as a :class:`Change`: one already, or a dict of its arguments
    (errors name ``schedule[k].cycle`` and so on)."""
    if isinstance(entry, Change):
        return entry
    prefix = f"schedule[{k}]"
    if not isinstance(entry, Mapping):
        raise SceneError(f"invalid {prefix} = {entry!r}: must be a Change or a dict "
                         "{'cycle': …, 'phase': …, setting: value}")
    unknown = [key for key in entry if key not in ("cycle", "phase", *SETTINGS)]
    if unknown:
        raise SceneError(f"invalid {prefix}.{unknown[0]} = {entry[unknown[0]]!r}: not something a change sets "
                         f"(one of {', '.join(SETTINGS)})")
    if "cycle" not in entry:
        raise SceneError(f"invalid {prefix} = {dict(entry)!r}: needs its cycle")
    c = Change.__new__(Change)
    given = {name: value for name, value in entry.items() if name in SETTINGS and value is not None}
    c._read(f"{prefix}.", entry["cycle"], entry.get("phase", 0.0), given)
    return c


def gamma_ramp(from_: float, to: float, step: float, every_cycles: int, back: bool = True) -> list[Change]:
    """The seed's quasi-static ramp (section 4.4.1): Γ goes from ``from_`` to ``to`` in steps
    of ``step``, one step every ``every_cycles`` drive cycles, each at phase 0 (where the plate
    is at its rest height whatever Γ, so the change is immediate); with ``back`` it then
    returns to ``from_`` the same way. The scene's own Γ should be ``from_``.

    Returns the changes, for :meth:`Scene.with_schedule`; raises SceneError when a value is
    out of range (the message names ``from``, ``to``, ``step`` or ``every_cycles``).
    """
    entries = _granular.gamma_ramp(
        _args.real("from_", from_),
        _args.real("to", to),
        _args.real("step", step),
        _args.integer("every_cycles", every_cycles, 0, 2**64 - 1),
        _args.flag("back", back),
    )
    return [Change._from_native(entry) for entry in entries]
