"""When things happen in a simulated trial, as smooth functions of time.

A trial is a sequence of phases (the chair's: calibration standing, settle, sit down, quiet
sitting). Transitions use the minimum-jerk profile (C2: positions, velocities and
accelerations stay continuous, so the inverse dynamics and the plates see no steps).
Physiological sway is a seeded sum of sinusoids in the 0.1-0.5 Hz band with a smooth onset;
every value is a plain function of time, vectorised over a time array, so each sensor can be
sampled at its own acquisition instants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class TimelineError(ValueError):
    """A phase schedule that cannot be played (overlapping or too short phases)."""

    def __init__(self, what: str, problem: str) -> None:
        super().__init__(f"{what}: {problem}")
        self.what, self.problem = what, problem


def min_jerk(t: np.ndarray, start: float, end: float) -> np.ndarray:
    """0 before `start`, 1 after `end`, the quintic 10s^3 - 15s^4 + 6s^5 in between."""
    s = np.clip((np.asarray(t, float) - start) / (end - start), 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


@dataclass(frozen=True)
class Phase:
    name: str
    start: float
    end: float


@dataclass(frozen=True)
class Timeline:
    """Ordered, contiguous phases covering [0, duration]."""

    phases: tuple[Phase, ...]

    def __post_init__(self) -> None:
        previous_end = 0.0
        for phase in self.phases:
            if abs(phase.start - previous_end) > 1e-12 or phase.end <= phase.start:
                raise TimelineError(f"phase {phase.name}", f"[{phase.start}, {phase.end}] does not follow {previous_end}")
            previous_end = phase.end

    @property
    def duration(self) -> float:
        return self.phases[-1].end

    def phase(self, name: str) -> Phase:
        for phase in self.phases:
            if phase.name == name:
                return phase
        raise TimelineError(name, f"no such phase; have {[p.name for p in self.phases]}")

    def names_at(self, t: np.ndarray) -> np.ndarray:
        """The phase name at each time (for the truth file)."""
        ends = np.array([p.end for p in self.phases])
        index = np.minimum(np.searchsorted(ends, np.asarray(t, float), side="right"), len(self.phases) - 1)
        return np.array([p.name for p in self.phases])[index]


def sequential(durations: dict[str, float]) -> Timeline:
    """Phases back to back in the given order."""
    phases, t = [], 0.0
    for name, length in durations.items():
        if length <= 0.0:
            raise TimelineError(f"phase {name}", f"duration {length} s is not positive")
        phases.append(Phase(name, t, t + length))
        t += length
    return Timeline(tuple(phases))


@dataclass(frozen=True)
class Sway:
    """Seeded multi-sine sway of several channels, switched on smoothly at `onset`.

    Each channel is a sum of `components` sinusoids with frequencies drawn uniformly in the
    band, random phases and amplitudes normalised so that channel c has RMS `rms[c]`.
    `speed` scales every frequency (the inertia effect: faster motion, same excursions).
    """

    frequencies: np.ndarray  # (C, K) Hz
    phases: np.ndarray  # (C, K) rad
    weights: np.ndarray  # (C, K), amplitude of each sinusoid
    onset: tuple[float, float]  # sway ramps in over [start, end]

    @staticmethod
    def seeded(rng: np.random.Generator, rms: np.ndarray, band_hz: tuple[float, float], components: int,
               onset: tuple[float, float], speed: float = 1.0) -> "Sway":
        rms = np.asarray(rms, float)
        freqs = rng.uniform(band_hz[0], band_hz[1], size=(rms.size, components)) * speed
        phases = rng.uniform(0.0, 2.0 * np.pi, size=freqs.shape)
        raw = rng.uniform(0.5, 1.0, size=freqs.shape)
        # A sum of sinusoids of amplitudes a_k has RMS sqrt(sum a_k^2 / 2).
        weights = raw * (rms / np.sqrt(0.5 * np.sum(raw**2, axis=1)))[:, None]
        return Sway(freqs, phases, weights, onset)

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """(T, C) sway values at times t."""
        t = np.asarray(t, float)
        arg = 2.0 * np.pi * self.frequencies[None, :, :] * t[:, None, None] + self.phases[None, :, :]
        # Subtract the value at onset so the sway starts from zero, then ramp it in.
        t0 = self.onset[0]
        arg0 = 2.0 * np.pi * self.frequencies * t0 + self.phases
        wave = np.sum(self.weights[None] * (np.sin(arg) - np.sin(arg0)[None]), axis=2)
        return wave * min_jerk(t, *self.onset)[:, None]
