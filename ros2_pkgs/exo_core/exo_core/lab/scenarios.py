"""The lab's scenarios: one registry, one request type, one result type.

`simulate(request)` dispatches on the scenario name. A scenario registers a function taking a
`ScenarioRequest` and returning a `LabRecording` (the plain streams and the truth); the CLI
turns the streams into MCAP. `chairless_chair` is built in; `spinal_lift` is reserved for its
own module, which registers itself with `register("spinal_lift", ...)`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Callable

from exo_core.lab.effects import Effects
from exo_core.lab.recording import RecordingStreams
from exo_core.lab.truth import Truth


class ScenarioError(ValueError):
    def __init__(self, scenario: str, problem: str) -> None:
        super().__init__(f"scenario {scenario!r}: {problem}")
        self.scenario, self.problem = scenario, problem


class ScenarioNotImplemented(ScenarioError, NotImplementedError):
    """A known scenario whose simulation is not in this build yet."""


@dataclass(frozen=True)
class ScenarioRequest:
    scenario: str
    condition: str | None  # None: the scenario's default
    subject_id: str | None  # None: the scenario's default subject
    effects: Effects
    seed: int
    duration: float | None  # None: the scenario's default
    exo: bool = True  # spinal_lift: with (True) or without the exoskeleton


@dataclass(frozen=True)
class LabRecording:
    streams: RecordingStreams
    truth: Truth


Simulator = Callable[[ScenarioRequest], LabRecording]

KNOWN: tuple[str, ...] = ("chairless_chair", "spinal_lift")
_REGISTRY: dict[str, Simulator] = {}


def register(name: str, simulator: Simulator) -> None:
    if name not in KNOWN:
        raise ScenarioError(name, f"not a contract scenario ({', '.join(KNOWN)})")
    _REGISTRY[name] = simulator


def _load_builtin() -> None:
    # Imported here, not at module level: each scenario module imports this registry.
    from exo_core.lab import chair_session  # noqa: F401  (registers chairless_chair)

    try:
        importlib.import_module("exo_core.lab.lift_session")  # registers spinal_lift once it exists
    except ModuleNotFoundError as err:
        if err.name != "exo_core.lab.lift_session":
            raise


def simulate(request: ScenarioRequest) -> LabRecording:
    _load_builtin()
    if request.scenario not in KNOWN:
        raise ScenarioError(request.scenario, f"unknown; known: {', '.join(KNOWN)}")
    if request.scenario not in _REGISTRY:
        raise ScenarioNotImplemented(request.scenario, "not implemented yet in the simulated lab")
    return _REGISTRY[request.scenario](request)


# ----------------------------------------------------------------------------- demo recordings

@dataclass(frozen=True)
class DemoRecording:
    """One recording of `exo simulate-demo-bags`: written as `<name>.mcap` (+ truth)."""

    name: str
    request: ScenarioRequest


_DEMOS: dict[str, DemoRecording] = {}


def register_demo(name: str, request: ScenarioRequest) -> None:
    """Add a demo recording (a scenario module does this for its own conditions)."""
    if request.scenario not in KNOWN:
        raise ScenarioError(request.scenario, f"demo {name!r}: not a contract scenario")
    _DEMOS[name] = DemoRecording(name, request)


def demo_recordings() -> list[DemoRecording]:
    """Every registered demo, in registration order (built-in scenarios first)."""
    _load_builtin()
    return list(_DEMOS.values())
