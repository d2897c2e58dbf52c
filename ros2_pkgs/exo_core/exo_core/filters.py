"""Low-pass filtering and differentiation of fitted joint trajectories.

Two filters, one design (second-order Butterworth low-pass):

- offline: the seed's filter (seed 001 section 2.1: "bidirectional second-order Butterworth
  filter with a cut-off frequency of 5 Hz"), run forward and backward with
  `scipy.signal.sosfiltfilt`, so zero phase lag. As in the seed the 5 Hz is the design cut-off
  of each pass; run twice, the -3 dB point of the pair falls to ~0.8 of it (not corrected,
  because the seed does not say it was).
- live: the same second-order Butterworth run causally (`sosfilt` with kept state), then
  backward differences of the filtered signal for velocity and acceleration. Causal means a
  lag: the group delay of a 2nd-order Butterworth at low frequency is sqrt(2)/(2 pi fc), 37 ms at
  the default 6 Hz live cut-off. The live filter assumes the nominal sample rate; a gap in the
  stamps longer than `max_gap_s` restarts it from the new sample, so a pause does not create
  a spike of velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal


class FilterError(ValueError):
    """Bad filter settings or input; says which and why."""

    def __init__(self, what: str, problem: str) -> None:
        super().__init__(f"{what}: {problem}")
        self.what = what
        self.problem = problem


@dataclass(frozen=True)
class FilterSettings:
    sample_rate_hz: float = 100.0
    offline_cutoff_hz: float = 5.0  # seed 001 section 2.1
    live_cutoff_hz: float = 6.0
    order: int = 2  # seed 001 section 2.1
    max_gap_s: float = 0.1

    def __post_init__(self) -> None:
        nyquist = 0.5 * self.sample_rate_hz
        for name in ("offline_cutoff_hz", "live_cutoff_hz"):
            value = getattr(self, name)
            if not 0.0 < value < nyquist:
                raise FilterError(name, f"{value} Hz is not inside (0, {nyquist}) Hz")


@dataclass(frozen=True)
class Derivatives:
    """Filtered position, velocity and acceleration; arrays shaped like the input."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


def butterworth_sos(cutoff_hz: float, sample_rate_hz: float, order: int = 2) -> np.ndarray:
    return signal.butter(order, cutoff_hz, btype="low", fs=sample_rate_hz, output="sos")


def zero_lag_lowpass(x: np.ndarray, settings: FilterSettings = FilterSettings()) -> np.ndarray:
    """The seed's bidirectional Butterworth along axis 0 (time); NaN-free input required."""
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        raise FilterError("zero_lag_lowpass", "input holds NaN or inf; fill gaps first")
    sos = butterworth_sos(settings.offline_cutoff_hz, settings.sample_rate_hz, settings.order)
    # sosfiltfilt pads by reflecting; it needs more samples than its pad length.
    padlen = min(3 * (2 * len(sos) + 1), x.shape[0] - 1)
    return signal.sosfiltfilt(sos, x, axis=0, padlen=padlen)


def offline_derivatives(
    x: np.ndarray, time_s: np.ndarray, settings: FilterSettings = FilterSettings()
) -> Derivatives:
    """Zero-lag filtered trajectory and its central-difference velocity and acceleration."""
    position = zero_lag_lowpass(x, settings)
    velocity = np.gradient(position, time_s, axis=0)
    acceleration = np.gradient(velocity, time_s, axis=0)
    return Derivatives(position, velocity, acceleration)


class CausalDifferentiator:
    """Live filter: causal Butterworth per channel, then backward differences.

    `update(t, x)` takes one sample (all channels) and returns the filtered position and the
    velocity and acceleration at that sample. The first samples after a (re)start give zero
    velocity/acceleration rather than a guess.
    """

    def __init__(self, n_channels: int, settings: FilterSettings = FilterSettings()) -> None:
        self._settings = settings
        self._sos = butterworth_sos(settings.live_cutoff_hz, settings.sample_rate_hz, settings.order)
        self._zi_unit = signal.sosfilt_zi(self._sos)  # steady state for a unit step
        self._n = n_channels
        self._dt = 1.0 / settings.sample_rate_hz
        self.reset()

    def reset(self) -> None:
        self._zi: np.ndarray | None = None
        self._last_t: float | None = None
        self._last_pos: np.ndarray | None = None
        self._last_vel: np.ndarray | None = None

    def update(self, t_s: float, x: np.ndarray) -> Derivatives:
        x = np.asarray(x, dtype=float)
        if x.shape != (self._n,):
            raise FilterError("CausalDifferentiator.update", f"expected {self._n} channels, got {x.shape}")
        gap = None if self._last_t is None else t_s - self._last_t
        if gap is None or gap > self._settings.max_gap_s or gap < 0.0:
            self._start(x)
        position, self._zi = signal.sosfilt(self._sos, x[None, :], axis=0, zi=self._zi)
        position = position[0]
        velocity = np.zeros(self._n) if self._last_pos is None else (position - self._last_pos) / self._dt
        acceleration = np.zeros(self._n) if self._last_vel is None else (velocity - self._last_vel) / self._dt
        self._last_t, self._last_vel = t_s, (None if self._last_pos is None else velocity)
        self._last_pos = position
        return Derivatives(position, velocity, acceleration)

    def _start(self, x: np.ndarray) -> None:
        # Start at rest on the first sample, so the filter does not ring up from zero.
        self._zi = self._zi_unit[:, :, None] * x[None, None, :]
        self._last_pos = None
        self._last_vel = None
