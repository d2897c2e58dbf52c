"""The offline path (issue 12 item 7): the graph's fitter and estimator over a whole recording,
in one process, without ROS transport.

  streams -> replay.offline_fit (the fitter's offline pass: gap fill, zero-lag filter)
          -> replay.frames_from_fit (the node's pairing rule)
          -> InterfaceEstimator.estimate per paired frame (the node's core call, warm-started
             in stamp order as the node does), over the cores (`estimate_in_parallel`)

Frames are independent once fitted and paired: the estimator's only state is its warm start
(the previous optimal solve: multipliers, bound pattern, grams), which changes how many Newton
steps a frame takes, not its solution (the solver stops at |C f - d| <= 1e-10 (1 + |d|)). So the
paired frames are cut into contiguous time chunks, a few per core, estimated by forked worker
processes; each chunk runs in order, warm-started frame to frame, its first frame from a cold
start as a live run's first frame is.

A frame the estimator refuses (EstimationError, ContactInputError) is counted by reason, as the
node counts it, and the run goes on. The ROS-aware layer (exo_nodes/cli/offline_cmds.py) turns
the result into the graph's output topics; the diagnosis (exo_core.diagnosis) reads it as is.
Timings are kept per stage so the realtime factor can leave start-up (model build) out.
"""

from __future__ import annotations

import multiprocessing
import os
import resource
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import Callable, Iterable

from exo_core.estimation.contact import ContactConfig, ContactInputError
from exo_core.estimation.estimator import (EstimationError, EstimatorSettings, FrameEstimate, FrameInput,
                                           InterfaceEstimator)
from exo_core.kinematics.fit_session import OfflineFit
from exo_core.models.human import HumanModel, build_human
from exo_core.qp.blas import limit_blas_threads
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
    # stage -> CPU seconds (this process's, plus the estimating children's for "estimate"): what
    # the load of other processes on the shared cores cannot inflate
    cpu_seconds: dict[str, float] = field(default_factory=dict)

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


# Fewer frames than this per chunk are not worth a task (a chunk's return and its cold first
# frame cost ~30 ms; a frame ~4 ms).
MIN_FRAMES_PER_CHUNK = 50
# Chunks per worker: several, so that the cores stay balanced when frames differ in cost (a
# seated frame, every cell loaded, costs about twice a standing one: the second half of the demo
# recording took 2.5 s of CPU where the first took 2.0 s).
CHUNKS_PER_WORKER = 4

_SHARED: tuple | None = None  # (estimator, inputs) while a pool's forked workers read them


def available_cores() -> int:
    """The cores this process may run on (its affinity, not the machine's count)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def estimate_in_parallel(estimator: InterfaceEstimator, inputs: list[FrameInput], failed: Counter,
                         workers: int, progress: Progress = _no_progress) -> list[FrameEstimate]:
    """`estimate_frames` over contiguous time chunks of `inputs` in `workers` forked processes
    (they inherit the model and the frames, so nothing is sent to them; each sends back its
    chunks' estimates and refusals). Every chunk starts cold and runs in order, warm-started
    frame to frame, so the result does not depend on which worker took it; it is in input
    order. Chunks of a worker that died are estimated here. Without fork (not Linux), or with
    too few frames for two chunks, it is `estimate_frames` in this process."""
    global _SHARED
    n_chunks = min(workers * CHUNKS_PER_WORKER, len(inputs) // MIN_FRAMES_PER_CHUNK)
    if workers <= 1 or n_chunks < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return estimate_frames(estimator, progress(inputs, "estimating"), failed)
    cuts = [round(k * len(inputs) / n_chunks) for k in range(n_chunks + 1)]
    chunks = list(zip(cuts, cuts[1:]))
    out: list[FrameEstimate] = []
    _SHARED = (estimator, inputs)
    try:
        with ProcessPoolExecutor(min(workers, n_chunks), mp_context=multiprocessing.get_context("fork")) as pool:
            futures = [pool.submit(_estimate_chunk, lo, hi) for lo, hi in chunks]
            for (lo, hi), future in progress(list(zip(chunks, futures)), "estimating"):
                try:
                    estimates, refused = future.result()
                except BrokenProcessPool:  # a worker died: its chunks (and the rest) here
                    estimator.forget_warm_start()
                    refused = Counter()
                    estimates = estimate_frames(estimator, inputs[lo:hi], refused)
                out.extend(estimates)
                failed.update(refused)
    finally:
        _SHARED = None
    return out


def _estimate_chunk(lo: int, hi: int) -> tuple[list[FrameEstimate], Counter]:
    """A forked worker's task: frames lo..hi of the shared inputs, from a cold start."""
    estimator, inputs = _SHARED
    estimator.forget_warm_start()
    refused: Counter = Counter()
    return estimate_frames(estimator, inputs[lo:hi], refused), refused


def run_offline(streams: RecordingStreams, settings: EstimatorSettings | None = None,
                human: HumanModel | None = None, progress: Progress = _no_progress,
                contact: ContactConfig | None = None, workers: int | None = None) -> OfflineRun:
    """Fit and estimate the whole recording; `seconds` holds startup / fit / pair / estimate.
    workers: processes that estimate (default: the cores available; 1 = this process only)."""
    marks = [_clocks()]
    limit_blas_threads(1)  # the solver's products are small: one BLAS thread per process (qp/blas)
    human = human or build_human(streams.subject)
    estimator = InterfaceEstimator(human, settings or EstimatorSettings.from_config(), contact)
    marks.append(_clocks())
    fit = offline_fit(streams, human)
    marks.append(_clocks())
    replay = frames_from_fit(streams, human, fit)
    marks.append(_clocks())
    failed: Counter = Counter()
    estimates = estimate_in_parallel(estimator, list(replay.frames), failed,
                                     available_cores() if workers is None else workers, progress)
    marks.append(_clocks())
    stages = ("startup", "fit", "pair", "estimate")
    seconds = {name: b[0] - a[0] for name, a, b in zip(stages, marks, marks[1:])}
    cpu = {name: b[1] - a[1] for name, a, b in zip(stages, marks, marks[1:])}
    return OfflineRun(human, fit, replay.frames, estimates, failed, replay.skipped, seconds, cpu)


def _clocks() -> tuple[float, float]:
    """(wall, CPU) seconds; CPU counts this process and its ended children (the estimators)."""
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.perf_counter(), time.process_time() + children.ru_utime + children.ru_stime


__all__ = ["CHUNKS_PER_WORKER", "MIN_FRAMES_PER_CHUNK", "OfflineRun", "available_cores", "estimate_frames", "estimate_in_parallel",
           "run_offline"]
