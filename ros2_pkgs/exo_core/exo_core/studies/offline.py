"""The offline path (issue 12 item 7): the graph's fitter and estimator over a whole recording,
in one process, without ROS transport.

  streams -> replay.offline_fit (the fitter's offline pass: gap fill, zero-lag filter)
          -> replay.frames_from_fit (the node's pairing rule)
          -> InterfaceEstimator.estimate per paired frame (the node's core call, warm-started
             in stamp order as the node does)

A frame the estimator refuses (EstimationError, ContactInputError) is counted by reason, as the
node counts it, and the run goes on. The ROS-aware layer (exo_nodes/cli/offline_cmds.py) turns
the result into the graph's output topics; the diagnosis (exo_core.diagnosis) reads it as is.
Timings are kept per stage so the realtime factor can leave start-up (model build) out.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Callable, Iterable

from exo_core.estimation.contact import ContactConfig, ContactInputError
from exo_core.estimation.estimator import (EstimationError, EstimatorSettings, FrameEstimate, FrameInput,
                                           InterfaceEstimator)
from exo_core.kinematics.fit_session import OfflineFit
from exo_core.models.human import HumanModel, build_human
from exo_core.studies.replay import frames_from_fit, offline_fit
from exo_core.studies.sweep import RecordingStreams

Progress = Callable[[Iterable, str], Iterable]


def _no_progress(items: Iterable, _description: str) -> Iterable:
    return items


@dataclass
class OfflineRun:
    human: HumanModel
    fit: OfflineFit
    inputs: list[FrameInput]
    estimates: list[FrameEstimate]
    failed: Counter = field(default_factory=Counter)  # reason -> paired frames not estimated
    skipped: Counter = field(default_factory=Counter)  # reason -> mat frames not paired
    seconds: dict[str, float] = field(default_factory=dict)  # stage -> wall time

    @property
    def duration_s(self) -> float:
        """Recorded span of the fitted marker frames."""
        stamps = self.fit.stamps_ns
        return float(stamps[-1] - stamps[0]) / 1e9 if len(stamps) > 1 else 0.0


def estimate_frames(estimator: InterfaceEstimator, inputs: Iterable[FrameInput],
                    failed: Counter) -> list[FrameEstimate]:
    """One estimate per input in order; refused frames counted in `failed` by reason."""
    out = []
    for frame in inputs:
        try:
            out.append(estimator.estimate(frame))
        except EstimationError as exc:
            failed[f"estimation failed: {exc.problem}"] += 1
        except ContactInputError as exc:
            failed[f"estimation failed: {exc}"] += 1
    return out


def run_offline(streams: RecordingStreams, settings: EstimatorSettings | None = None,
                human: HumanModel | None = None, progress: Progress = _no_progress,
                contact: ContactConfig | None = None) -> OfflineRun:
    """Fit and estimate the whole recording; `seconds` holds startup / fit / pair / estimate."""
    t0 = time.perf_counter()
    human = human or build_human(streams.subject)
    estimator = InterfaceEstimator(human, settings or EstimatorSettings.from_config(), contact)
    t1 = time.perf_counter()
    fit = offline_fit(streams, human)
    t2 = time.perf_counter()
    replay = frames_from_fit(streams, human, fit)
    t3 = time.perf_counter()
    failed: Counter = Counter()
    estimates = estimate_frames(estimator, progress(replay.frames, "estimating"), failed)
    t4 = time.perf_counter()
    seconds = {"startup": t1 - t0, "fit": t2 - t1, "pair": t3 - t2, "estimate": t4 - t3}
    return OfflineRun(human, fit, replay.frames, estimates, failed, replay.skipped, seconds)


__all__ = ["OfflineRun", "estimate_frames", "run_offline"]
