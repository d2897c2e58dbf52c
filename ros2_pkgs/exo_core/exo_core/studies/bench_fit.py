"""`exo bench fit`: per-frame fitting time over a recording (pure: no ROS, no I/O).

Measured: the warm-started fit of every frame, all markers, as the node runs it (after
calibration and refinement, i.e. with the final layout). Baseline in the same process: the
same frames fitted cold, each from the static posture with the cold iteration budget, as a
fitter without a warm start would have to. The ratio baseline/warm says what the warm start
buys; the medians say whether the node keeps up with 100 Hz markers.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from exo_core.kinematics.fitting import KinematicFitter


@dataclass(frozen=True)
class FitBench:
    frames: int
    markers: int
    median_ms: float
    p99_ms: float
    mean_iterations: float
    baseline_frames: int
    baseline_median_ms: float
    baseline_p99_ms: float
    baseline_mean_iterations: float
    ratio: float  # baseline median / warm median

    def to_dict(self) -> dict:
        return asdict(self)


def _timed(fit, frames) -> tuple[np.ndarray, np.ndarray]:
    times, iterations = [], []
    for labels, positions in frames:
        start = time.perf_counter()
        result = fit(labels, positions)
        times.append(time.perf_counter() - start)
        iterations.append(result.iterations)
    return np.array(times) * 1e3, np.array(iterations)


def bench_fit(
    fitter: KinematicFitter,
    q_static: np.ndarray,
    frames: list[tuple[tuple[str, ...], np.ndarray]],
    baseline_every: int = 10,
) -> FitBench:
    """Warm fits of all frames (after one cold start), then cold fits of every
    `baseline_every`-th frame (cold fits are slow; a subsample gives the same median)."""
    fitter.fit(*frames[0], cold_start=q_static)
    warm_ms, warm_it = _timed(fitter.fit, frames[1:])
    cold = frames[::baseline_every]
    cold_ms, cold_it = _timed(lambda l, p: fitter.fit(l, p, cold_start=q_static), cold)
    median = float(np.median(warm_ms))
    return FitBench(
        frames=len(warm_ms),
        markers=len(fitter.layout.labels),
        median_ms=median,
        p99_ms=float(np.percentile(warm_ms, 99)),
        mean_iterations=float(warm_it.mean()),
        baseline_frames=len(cold_ms),
        baseline_median_ms=float(np.median(cold_ms)),
        baseline_p99_ms=float(np.percentile(cold_ms, 99)),
        baseline_mean_iterations=float(cold_it.mean()),
        ratio=float(np.median(cold_ms) / median) if median > 0 else float("nan"),
    )
