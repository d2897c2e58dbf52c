"""Hidden effects: the registry of what a simulated recording may hide from the estimator.

Each effect is off by default and is set from the command line as NAME=VALUE. This module only
names them, checks their values and holds them; the physics that each one changes lives where
that physics is computed (the scenario's dynamics, the contact model, the sensors), so an effect
is never an edit of the simulator's output.

| name | value | what it changes inside the simulation |
|---|---|---|
| payload | kg | an unmodelled mass on the upper trunk: dynamics, plates, seat load, pressure, tau |
| friction | mu | the real seat friction coefficient (default = the estimator's 0.5); shear above mu N slips |
| misalignment | m/rad | the pad's place along the thigh drifts with the hip angle |
| compliance | factor | soft tissue (and seat foam) this many times more compliant: deeper sinking, wider contact |
| exo_friction | N m | Coulomb torque of the exo knees (+ viscous part): load path and encoder lag |
| inertia | factor | sway frequencies scaled: faster motion, larger inertial forces |
| mat_gain | factor | pressure-mat gain error: mat readings only |
| mat_creep | 1/decade | mat reading creeps up with loading time: mat readings only |
| marker_plate_offset | m | one exo marker plate sits this far along its part's x axis from its drawing (VALUE@PLATE, PLATE = r_seat, r_upper, r_lower, l_...; default r_upper): marker readings only |
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields, replace
from typing import Iterable


class EffectError(ValueError):
    """An --effect argument names no effect or has an unusable value."""

    def __init__(self, argument: str, problem: str) -> None:
        super().__init__(f"--effect {argument!r}: {problem}")
        self.argument, self.problem = argument, problem


@dataclass(frozen=True)
class EffectSpec:
    name: str
    unit: str
    lower: float  # allowed range of the value
    upper: float
    help: str


REGISTRY: dict[str, EffectSpec] = {
    spec.name: spec
    for spec in (
        EffectSpec("payload", "kg", 0.0, 40.0, "unmodelled payload mass on the upper trunk"),
        EffectSpec("friction", "-", 0.05, 2.0, "seat friction coefficient (estimator default 0.5)"),
        EffectSpec("misalignment", "m/rad", -0.2, 0.2, "pad offset along the thigh per rad of hip angle"),
        EffectSpec("compliance", "x", 0.2, 5.0, "soft tissue / seat compliance factor"),
        EffectSpec("exo_friction", "N m", 0.0, 20.0, "exo knee Coulomb friction torque"),
        EffectSpec("inertia", "x", 0.2, 10.0, "sway frequency factor"),
        EffectSpec("mat_gain", "x", 0.2, 5.0, "pressure-mat gain factor"),
        EffectSpec("mat_creep", "1/decade", 0.0, 0.5, "mat creep per decade of loading time"),
        EffectSpec("marker_plate_offset", "m", -0.05, 0.05, "exo marker plate displaced along its part (VALUE@PLATE)"),
    )
}


@dataclass(frozen=True)
class Effects:
    """Values of every effect; the defaults are the 'off' state."""

    payload: float = 0.0
    friction: float = 0.5
    misalignment: float = 0.0
    compliance: float = 1.0
    exo_friction: float = 0.0
    inertia: float = 1.0
    mat_gain: float = 1.0
    mat_creep: float = 0.0
    marker_plate_offset: float = 0.0
    marker_plate: str = "r_upper"  # which plate the offset moves (exo_<plate>_1..3)

    def active(self) -> dict[str, float]:
        """Only the effects that differ from off (the offset's plate is a qualifier, not an effect)."""
        off = Effects()
        return {f.name: getattr(self, f.name) for f in fields(self)
                if f.name in REGISTRY and getattr(self, f.name) != getattr(off, f.name)}

    def to_json(self) -> str:
        """All values plus which ones are active, as the truth file stores them."""
        values = {k: v for k, v in asdict(self).items() if k in REGISTRY}
        if self.marker_plate_offset != 0.0:
            values["marker_plate"] = self.marker_plate
        return json.dumps({"values": values, "active": self.active()}, sort_keys=True)


PLATES: tuple[str, ...] = tuple(f"{s}_{part}" for s in ("r", "l") for part in ("seat", "upper", "lower"))


def parse_effect(argument: str) -> tuple[str, float]:
    """'NAME=VALUE' -> (name, value), checked against the registry."""
    name, sep, text = argument.partition("=")
    name = name.strip()
    if not sep:
        raise EffectError(argument, "expected NAME=VALUE")
    if name not in REGISTRY:
        raise EffectError(argument, f"unknown effect; known: {', '.join(REGISTRY)}")
    text = text.partition("@")[0] if name == "marker_plate_offset" else text
    try:
        value = float(text)
    except ValueError:
        raise EffectError(argument, f"value {text!r} is not a number") from None
    spec = REGISTRY[name]
    if not spec.lower <= value <= spec.upper:
        raise EffectError(argument, f"value outside [{spec.lower}, {spec.upper}] {spec.unit}")
    return name, value


def parse_effects(arguments: Iterable[str]) -> Effects:
    values: dict[str, object] = {}
    for argument in arguments:
        name, value = parse_effect(argument)
        if name in values:
            raise EffectError(argument, "given twice")
        values[name] = value
        if name == "marker_plate_offset" and "@" in argument:
            plate = argument.partition("@")[2].strip()
            if plate not in PLATES:
                raise EffectError(argument, f"unknown plate {plate!r}; known: {', '.join(PLATES)}")
            values["marker_plate"] = plate
    return replace(Effects(), **values)
