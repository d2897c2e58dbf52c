"""Measurement realism: what each lab instrument does to the truth it is shown.

Every function takes noise-free truth sampled at the instrument's acquisition instants and a
seeded generator, and returns what the instrument reports. Nothing here changes a force or a
posture: effects that are physics (payload, friction, ...) act in the scenario; the two mat
effects (gain error, creep) are properties of the mat and so act here, on the readings only.
Numbers and their sources are in config/lab.yaml `sensors`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ClockSettings:
    rate_hz: float
    jitter_s: float  # standard deviation of the acquisition-stamp jitter
    offset_s: float  # this device's first sample after the trial start


def acquisition_times(clock: ClockSettings, duration: float, rng: np.random.Generator) -> np.ndarray:
    """Acquisition instants (s) of a device: a nominal grid plus clipped Gaussian jitter.

    The jitter is clipped to a quarter period so that the stamps stay strictly increasing.
    """
    period = 1.0 / clock.rate_hz
    nominal = clock.offset_s + period * np.arange(int(np.floor((duration - clock.offset_s) * clock.rate_hz)))
    jitter = np.clip(rng.normal(0.0, clock.jitter_s, nominal.size), -0.25 * period, 0.25 * period)
    return nominal + jitter


def to_ns(times_s: np.ndarray, start_ns: int) -> np.ndarray:
    """Seconds after the trial start -> int64 stamps in ns."""
    return start_ns + np.round(np.asarray(times_s) * 1e9).astype(np.int64)


def quantise(values: np.ndarray, step: float) -> np.ndarray:
    """What a digital instrument reports: the nearest multiple of its resolution."""
    return step * np.round(np.asarray(values) / step)


# ----------------------------------------------------------------------------- markers

@dataclass(frozen=True)
class MarkerSettings:
    noise_m: float
    occlusion_rate_hz: float  # per marker
    occlusion_mean_s: float
    occlusion_nan_fraction: float  # share of occluded frames sent as NaN rather than left out
    occlusion_free_s: float  # no occlusion before this time (the start of the static trial)
    resolution_m: float  # reported coordinates are multiples of this


def occlusion_mask(n_frames: int, n_markers: int, period_s: float, settings: MarkerSettings,
                   rng: np.random.Generator) -> np.ndarray:
    """Boolean (F, N), True where a marker is hidden: Poisson-started, exponential-length gaps."""
    hidden = np.zeros((n_frames, n_markers), dtype=bool)
    duration = n_frames * period_s
    for k in range(n_markers):  # a handful of gaps per marker; the loop is over markers only
        count = rng.poisson(settings.occlusion_rate_hz * duration)
        starts = rng.uniform(settings.occlusion_free_s, duration, count)
        lengths = rng.exponential(settings.occlusion_mean_s, count)
        for start, length in zip(starts, lengths):
            hidden[int(start / period_s): int((start + length) / period_s) + 1, k] = True
    return hidden


def measure_markers(skin_positions: np.ndarray, settings: MarkerSettings, period_s: float,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Reported positions (F, N, 3) with NaN where sent as NaN, and the mask of markers that
    are in the message at all (F, N). `skin_positions` already include the soft-tissue
    artefact (where the marker really is); the system adds noise and loses markers."""
    measured = quantise(skin_positions + rng.normal(0.0, settings.noise_m, skin_positions.shape), settings.resolution_m)
    hidden = occlusion_mask(skin_positions.shape[0], skin_positions.shape[1], period_s, settings, rng)
    as_nan = hidden & (rng.uniform(size=hidden.shape) < settings.occlusion_nan_fraction)
    measured[as_nan] = np.nan
    present = ~hidden | as_nan
    return measured, present


# ----------------------------------------------------------------------------- pressure mat

@dataclass(frozen=True)
class MatSettings:
    noise_pa: float
    threshold_pa: float  # cells reading below this report 0
    saturation_pa: float
    resolution_pa: float  # reading quantisation step
    cell_gain_spread: float  # fixed per-cell gain non-uniformity (standard deviation)
    creep_reference_s: float  # time scale of the creep law
    creep_law: str = "log10"  # "log10": creep per decade of loading time; "linear": creep per minute


def loading_time(pressure: np.ndarray, times: np.ndarray, threshold_pa: float) -> np.ndarray:
    """Seconds (F, 40, 20) each cell has been loaded above the threshold so far (creep
    recovery while unloaded is neglected: loading time only accumulates)."""
    loaded = pressure > threshold_pa
    dt = np.diff(times, prepend=times[0])
    return np.cumsum(loaded * dt[:, None, None], axis=0)


def measure_mat(pressure: np.ndarray, times: np.ndarray, settings: MatSettings, gain: float, creep: float,
                rng: np.random.Generator) -> np.ndarray:
    """What a resistive pressure mat reports (F, 40, 20) Pa, float32.

    Order of the stages is the instrument's: the sensel responds (fixed per-cell gain, global
    gain error, creep with loading time), the electronics add noise and quantise, the software
    applies the threshold, the range clips at saturation.
    """
    cell_gain = 1.0 + settings.cell_gain_spread * rng.standard_normal(pressure.shape[1:])
    loaded_s = loading_time(pressure, times, settings.threshold_pa)
    if settings.creep_law == "linear":  # another mat's law (a lab variant): creep per minute loaded
        creep_factor = 1.0 + creep * loaded_s / 60.0
    else:
        creep_factor = 1.0 + creep * np.log10(1.0 + loaded_s / settings.creep_reference_s)
    response = pressure * cell_gain[None] * gain * creep_factor
    noisy = response + rng.normal(0.0, settings.noise_pa, pressure.shape)
    quantised = quantise(noisy, settings.resolution_pa)
    reading = np.where(quantised < settings.threshold_pa, 0.0, quantised)
    return np.minimum(reading, settings.saturation_pa).astype(np.float32)


# ----------------------------------------------------------------------------- plates, encoders

@dataclass(frozen=True)
class PlateSettings:
    force_noise_n: float
    moment_noise_nm: float
    force_resolution_n: float
    moment_resolution_nm: float


def measure_plate(force: np.ndarray, moment: np.ndarray, settings: PlateSettings,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    noisy_force = force + rng.normal(0.0, settings.force_noise_n, force.shape)
    noisy_moment = moment + rng.normal(0.0, settings.moment_noise_nm, moment.shape)
    return quantise(noisy_force, settings.force_resolution_n), quantise(noisy_moment, settings.moment_resolution_nm)


def measure_encoder(angle: np.ndarray, counts_per_turn: int) -> np.ndarray:
    """An absolute encoder's reading: the angle quantised to its resolution."""
    return quantise(angle, 2.0 * np.pi / counts_per_turn)
