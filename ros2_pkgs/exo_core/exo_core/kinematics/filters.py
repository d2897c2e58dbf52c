"""Low-pass filtering and differentiation of fitted trajectories.

One design, the seed's: a second-order Butterworth low-pass.

- offline: seed 001 section 2.1, "bidirectional second-order Butterworth filter with a cut-off
  frequency of 5 Hz", run forward and backward with `scipy.signal.sosfiltfilt`: zero lag. As
  in the seed the 5 Hz is the design cut-off of each pass (the pair's -3 dB point falls to
  ~0.8 of it; not corrected, because the seed does not say it was).
- live: the same filter run causally (`sosfilt` with kept state). Causal means lag: the group
  delay of a 2nd-order Butterworth at low frequency is sqrt(2)/(2 pi fc), 37 ms at the default
  6 Hz live cut-off. A gap in the stamps longer than `max_gap_s` (or a stamp going back)
  restarts it at rest on the new sample, so a pause does not become a velocity spike. A change
  of the measurement itself (the fitter's marker layout refined) is no motion: `rebase` moves
  the held configuration by the change of the fit, so the filters see none of it.

Configurations live on a Lie group (the free-flyer base), so velocities are taken as
`pin.difference(q_prev, q) / dt` (exact body velocity between two samples) and it is that
velocity which is filtered; the acceleration is the finite difference of the filtered velocity.
For plain joint angles this equals filtering the angle and differencing (the filter is linear).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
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
    live_position_gain: float = 0.25  # LivePositions' alpha; 1 publishes each frame's own fit

    def continues(self, last_s: float | None, t_s: float) -> bool:
        """Whether a sample at t_s carries on a stream last sampled at last_s: it comes after
        it, by at most `max_gap_s`. Otherwise a live filter restarts (and a fit cold-starts)."""
        return last_s is not None and 0.0 < t_s - last_s <= self.max_gap_s

    @property
    def live_velocity_gain(self) -> float:
        """LivePositions' beta, from alpha by Benedict & Bordner (1962, IRE Trans. Automatic
        Control 7:27): beta = alpha^2 / (2 - alpha), the pair that best trades noise against
        the transient of a step in velocity."""
        a = self.live_position_gain
        return a * a / (2.0 - a)

    def __post_init__(self) -> None:
        nyquist = 0.5 * self.sample_rate_hz
        if not 0.0 < self.live_position_gain <= 1.0:
            raise FilterError("live_position_gain", f"{self.live_position_gain} is not inside (0, 1]")
        for name in ("offline_cutoff_hz", "live_cutoff_hz"):
            value = getattr(self, name)
            if not 0.0 < value < nyquist:
                raise FilterError(name, f"{value} Hz is not inside (0, {nyquist}) Hz")


@dataclass(frozen=True)
class Derivatives:
    """Velocity and acceleration, (T, nv) offline or (nv,) live."""

    velocity: np.ndarray
    acceleration: np.ndarray


def butterworth_sos(cutoff_hz: float, sample_rate_hz: float, order: int = 2) -> np.ndarray:
    return signal.butter(order, cutoff_hz, btype="low", fs=sample_rate_hz, output="sos")


def zero_lag_lowpass(x: np.ndarray, settings: FilterSettings = FilterSettings()) -> np.ndarray:
    """The seed's bidirectional Butterworth along axis 0 (time); NaN-free input required."""
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        raise FilterError("zero_lag_lowpass", "input holds NaN or inf; fill gaps first")
    if x.shape[0] < 2:
        raise FilterError("zero_lag_lowpass", f"needs at least 2 samples, got {x.shape[0]}")
    sos = butterworth_sos(settings.offline_cutoff_hz, settings.sample_rate_hz, settings.order)
    # One cut-off period of samples: the filter's memory, and the span of each edge's line fit.
    period = max(2, int(round(settings.sample_rate_hz / settings.offline_cutoff_hz)))
    padlen = min(3 * period, x.shape[0] - 1)
    padded = np.concatenate([_edge_pad(x, padlen, period), x, _edge_pad(x[::-1], padlen, period)[::-1]])
    return signal.sosfiltfilt(sos, padded, axis=0, padtype=None)[padlen:padlen + x.shape[0]]


def _edge_pad(x: np.ndarray, padlen: int, window: int) -> np.ndarray:
    """padlen samples to put before x: x reflected through the value at x[0] of a straight line
    fitted to its first `window` samples. Scipy's odd reflection goes through x[0] itself, which
    pins the filtered edge to that one noisy sample (raw noise over the first ~10 frames, ~3 deg
    on the lab's lumbar angle); the line keeps the edge's slope without its noise."""
    n = min(window, x.shape[0])
    if n < 2 or padlen < 1:
        return np.repeat(x[:1], padlen, axis=0)
    k = np.arange(n, dtype=float)
    anchor = np.polyfit(k, x[:n].reshape(n, -1), 1)[1].reshape(x.shape[1:])
    return 2.0 * anchor - x[padlen:0:-1]


def at_recorded_rate(time_s: np.ndarray, settings: FilterSettings) -> FilterSettings:
    """`settings` at the rate the stamps were taken at (1 / their median step), so the cut-off
    is in Hz whatever the system recorded at: seed 001's second study ran at 50 Hz, and a
    100 Hz filter on it would cut at half the frequency asked for."""
    steps = np.diff(np.asarray(time_s, dtype=float))
    steps = steps[steps > 0]
    if steps.size == 0:
        return settings
    return replace(settings, sample_rate_hz=float(1.0 / np.median(steps)))


def tangent_velocities(model: pin.Model, time_s: np.ndarray, q: np.ndarray) -> np.ndarray:
    """(T, nv) central-difference velocities of a configuration trajectory (T, nq)."""
    time_s = np.asarray(time_s, dtype=float)
    forward = np.array([pin.difference(model, q[k], q[k + 1]) for k in range(len(q) - 1)])
    dt = np.diff(time_s)[:, None]
    step = forward / dt  # velocity over each interval, assigned to its midpoint
    v = np.empty((len(q), model.nv))
    v[0], v[-1] = step[0], step[-1]
    v[1:-1] = 0.5 * (step[:-1] + step[1:])
    return v


def zero_lag_configurations(
    model: pin.Model, q: np.ndarray, settings: FilterSettings = FilterSettings()
) -> np.ndarray:
    """The seed's filter on a configuration trajectory (T, nq): applied to the tangent
    coordinates about the first sample (pin.difference), so a free-flyer base stays a pose."""
    origin = q[0]
    tangent = np.array([pin.difference(model, origin, qk) for qk in q])
    smooth = zero_lag_lowpass(tangent, settings)
    return np.array([pin.integrate(model, origin, x) for x in smooth])


@dataclass(frozen=True)
class OfflineTrajectory:
    position: np.ndarray  # (T, nq) zero-lag filtered configurations
    velocity: np.ndarray  # (T, nv)
    acceleration: np.ndarray  # (T, nv)


def offline_derivatives(
    model: pin.Model, time_s: np.ndarray, q: np.ndarray, settings: FilterSettings = FilterSettings()
) -> OfflineTrajectory:
    """Zero-lag filtered configurations, and their central-difference velocities and
    accelerations."""
    time_s = np.asarray(time_s, dtype=float)
    settings = at_recorded_rate(time_s, settings)
    position = zero_lag_configurations(model, np.asarray(q, dtype=float), settings)
    velocity = tangent_velocities(model, time_s, position)
    return OfflineTrajectory(position, velocity, np.gradient(velocity, time_s, axis=0))


class CausalLowpass:
    """The live Butterworth over n channels, one sample at a time; `restart` sets it at rest."""

    def __init__(self, n_channels: int, cutoff_hz: float, settings: FilterSettings = FilterSettings()) -> None:
        self._sos = butterworth_sos(cutoff_hz, settings.sample_rate_hz, settings.order)
        self._zi_unit = signal.sosfilt_zi(self._sos)  # state of a filter at rest at 1
        self._n = n_channels
        self._zi: np.ndarray | None = None

    def restart(self, x: np.ndarray) -> None:
        self._zi = self._zi_unit[:, :, None] * np.asarray(x, dtype=float)[None, None, :]

    def update(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self._n,):
            raise FilterError("CausalLowpass.update", f"expected {self._n} channels, got {x.shape}")
        if self._zi is None:
            self.restart(x)
        y, self._zi = signal.sosfilt(self._sos, x[None, :], axis=0, zi=self._zi)
        return y[0]


class LiveDerivatives:
    """Causal velocity and acceleration of a configuration stream (see module doc).

    The first sample after a (re)start gives zero velocity and acceleration, not a guess.
    """

    def __init__(self, model: pin.Model, settings: FilterSettings = FilterSettings()) -> None:
        self._model = model
        self._settings = settings
        self._lowpass = CausalLowpass(model.nv, settings.live_cutoff_hz, settings)
        self._last: tuple[float, np.ndarray, np.ndarray] | None = None  # t, q, filtered v

    def update(self, t_s: float, q: np.ndarray) -> Derivatives:
        zero = np.zeros(self._model.nv)
        last = self._last
        if last is None or not self._settings.continues(last[0], t_s):
            self._lowpass.restart(zero)
            self._last = (t_s, np.array(q, dtype=float), zero)
            return Derivatives(zero, zero.copy())
        dt = t_s - last[0]
        velocity = self._lowpass.update(pin.difference(self._model, last[1], q) / dt)
        acceleration = (velocity - last[2]) / dt
        self._last = (t_s, np.array(q, dtype=float), velocity)
        return Derivatives(velocity, acceleration)

    def rebase(self, shift: np.ndarray) -> None:
        """The measurement of the pose changed, not the body (a new marker layout): move the
        held configuration by `shift` (a tangent step, pin.difference(q_old_fit, q_new_fit)), so
        the next sample's difference from it is motion only."""
        self._last = _rebased(self._model, self._last, shift)


class LivePositions:
    """Causal estimate of a configuration stream: an alpha-beta tracker on its tangent space.

    Each frame's own fit carries the markers' noise in full (on the lab's lumbar angle ~2.5 deg
    a frame); a low-pass would take it out but lag a moving joint by its group delay (37 ms at
    6 Hz: 1.1 deg at 30 deg/s). The tracker predicts with its velocity estimate and corrects by
    `alpha` of the innovation (`beta / dt` of it into the velocity), so a joint turning at a
    constant rate is followed without lag; white noise passes with a standard deviation of
    sqrt((2 a^2 + 2 b - 3 a b) / (a (4 - 2 a - b))) of its own, 0.44 at alpha 0.25; a joint
    that speeds up is followed with an error of its acceleration x dt^2 / beta. A gap longer
    than `max_gap_s`, or a stamp going back, restarts it on the new sample.
    """

    def __init__(self, model: pin.Model, settings: FilterSettings = FilterSettings()) -> None:
        self._model = model
        self._settings = settings
        self._state: tuple[float, np.ndarray, np.ndarray] | None = None  # t, q, v
        # one-coordinate joints: the estimate may not overshoot a limit the fits respect
        self._limited = np.array([j.idx_q for j in model.joints[1:] if j.nq == 1], dtype=int)

    def update(self, t_s: float, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        state = self._state
        if state is None or not self._settings.continues(state[0], t_s):
            self._state = (t_s, q.copy(), np.zeros(self._model.nv))
            return q.copy()
        last_t, last_q, velocity = state
        dt = t_s - last_t
        predicted = pin.integrate(self._model, last_q, velocity * dt)
        innovation = pin.difference(self._model, predicted, q)
        estimate = pin.integrate(self._model, predicted, self._settings.live_position_gain * innovation)
        velocity = velocity + (self._settings.live_velocity_gain / dt) * innovation
        k = self._limited
        estimate[k] = np.clip(estimate[k], self._model.lowerPositionLimit[k], self._model.upperPositionLimit[k])
        self._state = (t_s, estimate, velocity)
        return estimate.copy()

    def rebase(self, shift: np.ndarray) -> None:
        """As LiveDerivatives.rebase: the held estimate moves with the measurement's change."""
        self._state = _rebased(self._model, self._state, shift)


def _rebased(model: pin.Model, state: tuple[float, np.ndarray, np.ndarray] | None,
             shift: np.ndarray) -> tuple[float, np.ndarray, np.ndarray] | None:
    """A live filter's held (t, q, v) with q moved by the tangent step `shift`."""
    if state is None:
        return None
    t, q, velocity = state
    return t, pin.integrate(model, q, np.asarray(shift, dtype=float)), velocity
