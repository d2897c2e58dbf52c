"""The lab's scenarios: one table of simulators, one of demo recordings.

`simulate(request)` dispatches on the scenario name to the scenario module's simulator; each
scenario module (chair_session, lift_session) defines its simulator and its `DEMOS` and
imports only the shared types of request.py, so the registry imports them without a circle.
"""

from __future__ import annotations

from typing import Callable

from exo_core.lab import chair_session, lift_session
from exo_core.lab.request import (DemoRecording, LabRecording, ScenarioError, ScenarioRequest)

Simulator = Callable[[ScenarioRequest], LabRecording]

_SIMULATORS: dict[str, Simulator] = {
    "chairless_chair": chair_session.simulate_chair,
    "spinal_lift": lift_session.simulate_lift,
}
KNOWN: tuple[str, ...] = tuple(_SIMULATORS)


def simulate(request: ScenarioRequest) -> LabRecording:
    if request.scenario not in KNOWN:
        raise ScenarioError(request.scenario, f"unknown; known: {', '.join(KNOWN)}")
    return _SIMULATORS[request.scenario](request)


def demo_recordings() -> list[DemoRecording]:
    """Every demo recording of `exo simulate-demo-bags`, chair seat heights first."""
    return [*chair_session.DEMOS, *lift_session.DEMOS]


__all__ = ["DemoRecording", "LabRecording", "ScenarioError", "ScenarioRequest",
           "KNOWN", "simulate", "demo_recordings"]
