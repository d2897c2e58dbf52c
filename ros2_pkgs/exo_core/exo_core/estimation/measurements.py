"""Measured mode (issue 10): the force plates enter the recruitment problem as measurements.

A plate reading y (the wrench of the plate on what stands on it, about the plate origin, world
axes; CONTRACT.md) is predicted by the model as A f: the sum of the contact muscles on that
plate (the soles for `feet`, the chair feet for `exo`) mapped to the plate origin. The
measurement enters as equality rows with a signed slack per component,

    A f + e = y,    cost (e / sd)^2  (the criterion's |e / sd|^p),

so the slack is a residual actuator of strength sd: the solve trades the misfit, in units of
the plate's noise, against the muscles' effort. It is never a hard constraint: a bad plate
costs a large slack, not an infeasible frame, and the slack after the solve is the reported
measurement residual (y - A f).

Noise: config/estimator.yaml `measured` (force and moment sd per plate).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from exo_core import config
from exo_core.estimation.recruitment import ColumnBlock, dense_columns

COMPONENTS = ("fx", "fy", "fz", "mx", "my", "mz")
SLACK_BOUND_FACTOR = 1e4  # |e| <= this x sd: a finite box that never binds on a real plate


@dataclass(frozen=True)
class PlateReading:
    """One plate's wrench for one estimated frame (the mean of its samples over the frame)."""

    name: str  # "feet" | "exo"
    wrench: np.ndarray  # (6,) force (N), moment (N m) about `origin`, world axes
    origin: np.ndarray  # (3,) plate origin, /recording/info


@dataclass(frozen=True)
class PlateNoise:
    force_sd_n: float
    moment_sd_nm: float

    def sd(self) -> np.ndarray:
        return np.array([self.force_sd_n] * 3 + [self.moment_sd_nm] * 3)


def load_noise() -> dict[str, PlateNoise]:
    """Plate name -> noise, from config/estimator.yaml `measured.plates`."""
    plates = (config.load("estimator").get("measured") or {}).get("plates") or {}
    return {name: PlateNoise(float(v["force_sd_n"]), float(v["moment_sd_nm"])) for name, v in plates.items()}


def slack_block(readings: Sequence[PlateReading], noise: Mapping[str, PlateNoise], n_rows: int,
                first_row: int) -> ColumnBlock:
    """The signed slacks e of the readings' rows (rows first_row.. in reading order)."""
    k = 6 * len(readings)
    C = np.zeros((n_rows, k))
    C[first_row:first_row + k] = np.eye(k)
    sd = np.concatenate([noise[r.name].sd() for r in readings])
    labels = tuple(f"measured_{r.name}_{c}" for r in readings for c in COMPONENTS)
    bound = SLACK_BOUND_FACTOR * sd
    return dense_columns("measurement", C, sd, labels, -bound, bound)


def residuals(readings: Sequence[PlateReading], slack: np.ndarray) -> dict[str, np.ndarray]:
    """Plate name -> (6,) measured minus predicted wrench after the solve (= the slack)."""
    return {r.name: np.asarray(slack[6 * i:6 * i + 6], float).copy() for i, r in enumerate(readings)}


def mean_reading(name: str, stamps_ns: np.ndarray, wrenches: np.ndarray, origin: np.ndarray, at_ns: int,
                 half_window_ns: int) -> PlateReading | None:
    """The mean of a plate's samples within +-half_window_ns of `at_ns` (None without any)."""
    lo, hi = np.searchsorted(stamps_ns, [at_ns - half_window_ns, at_ns + half_window_ns], side="left")
    if hi <= lo:
        return None
    return PlateReading(name, np.asarray(wrenches[lo:hi], float).mean(axis=0), np.asarray(origin, float))


__all__ = ["COMPONENTS", "PlateReading", "PlateNoise", "load_noise", "slack_block", "residuals", "mean_reading"]
