"""The lab's request and result types, shared by the scenario modules and the registry.

Kept apart from scenarios.py so that a scenario module (chair_session, lift_session) imports
these types and the registry imports the scenario modules: one direction, no import circle.
"""

from __future__ import annotations

from dataclasses import dataclass

from exo_core.lab.effects import Effects
from exo_core.lab.recording import RecordingStreams
from exo_core.lab.truth import Truth


class ScenarioError(ValueError):
    def __init__(self, scenario: str, problem: str) -> None:
        super().__init__(f"scenario {scenario!r}: {problem}")
        self.scenario, self.problem = scenario, problem


@dataclass(frozen=True)
class ScenarioRequest:
    scenario: str
    condition: str | None  # None: the scenario's default
    subject_id: str | None  # None: the scenario's default subject
    effects: Effects
    seed: int
    duration: float | None  # None: the scenario's default
    exo: bool = True  # spinal_lift: with (True) or without the exoskeleton
    lab: str | None = None  # a lab variant (exo_core.lab.variants); None: the project's lab

    def lab_settings(self):
        """The LabSettings this request is recorded with."""
        from exo_core.lab.variants import lab_or_variant

        return lab_or_variant(self.lab)


@dataclass(frozen=True)
class LabRecording:
    streams: RecordingStreams
    truth: Truth



@dataclass(frozen=True)
class DemoRecording:
    """One recording of `exo simulate-demo-bags`: written as `<name>.mcap` (+ truth)."""

    name: str
    request: ScenarioRequest
