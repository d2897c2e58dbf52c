"""A marker stream in, fitted kinematics out: calibration, refinement, fitting, derivatives.

The live order of work, shared by the kinematic_fitter node and the offline tools:

1. Buffer the frames of the calibration window (`/recording/info` calibration.start..end, in s
   after the first marker stamp), and when the first frame after it arrives calibrate
   (calibration.py); every buffered frame still gets its output with its own stamp.
2. Fit each frame (fitting.py), warm-started; exoskeleton plates by rigid fits (rigid_fit.py).
3. While fitting, keep every `sample_every`-th frame; once the body has moved far enough from
   the static posture (`min_excursion_rad` on any joint), estimate the common marker offset the
   static trial cannot see (fitting.refine_common_offset) and go on with the refined layout;
   estimate it again each time the samples have doubled (deeper postures see it better). The
   first estimate comes earlier where the samples already determine the offset
   (`when_observed`, fitting.observed_directions: along the directions where the refined layout
   is sure to be nearer the truth, however the residuals are correlated); the outputs already
   given cannot be revised, so the sooner the layout is right the fewer are biased.
   The frame that brought a refinement is fitted again with the new layout, and the live
   filters are re-based by the change of its fit (`_refit`): a new layout is no motion.
4. Velocities and accelerations from the causal filter (filters.LiveDerivatives), from the
   frames' own fits; the positions given out are those fits tracked by filters.LivePositions
   (`filters.live_position_gain`; 1 gives the fits themselves).

Two chains of fits (issue 12, live latency): the fits of step 2 and the filters of step 4 are
state carried from frame to frame (warm start, constant-velocity prediction, Butterworth and
tracker states). The static trial's frames run on a chain of their own, cold from the static
pose at its first frame, exactly as a single chain would fit them; the live frames run on a
second chain, started cold from the static pose `prime_frames` frames (0.49 s at 100 Hz with
config/fitting.yaml's filters) before the first live frame, over the static trial's last frames
(their fits on this chain only prime it: the static chain gives those frames' outputs). So the
first live frame waits for calibration and ~50 fits, not for the whole static trial (200 fits
and 600 publications); the node gives the static chain's outputs after the live ones
(`defer_static`, `static_outputs`). Where the two chains start differs from one chain through
the whole stream, the difference decays as the slowest pole of the live filters (the tracker's,
radius sqrt(1 - alpha)); `prime_frames` is the count that leaves `prime_residual` (1e-3) of it.
Measured on bags/chair_comfort.mcap against one chain (docs/notes/s8-burst.md): at the first
live frame fit q 8e-7, tracked q 2e-5, v 8e-6 rad/s, a 6e-4 rad/s^2 (a cold start at the first
live frame: 4.7e-3, 3.9e-2, 0.62, 28). The refinement takes the static trial's samples as
before (they are fitted first if it falls due before the static chain is done); a sample's
excursion counts once its chain has fitted it.

Optional (a `scaler`, config/fitting.yaml `scaling`, off by default): at step 1, before the
markers are calibrated, the model's segment lengths are scaled from the static trial
(exo_core.kinematics.scaling); the session then fits with the scaled model (`session.model`,
`session.scaled`).

`fit_offline` runs the same steps, then refits the whole stream with the final layout and
derives with the seed's zero-lag filter: what `exo fit-report` and the accuracy tests use.
"""

from __future__ import annotations

from bisect import insort
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np
import pinocchio as pin

from exo_core import config
from exo_core.kinematics.calibration import Calibration, CalibrationSettings, MarkerLayout, calibrate_static, label_segment
from exo_core.kinematics.filters import (FilterSettings, LiveDerivatives, LivePositions, butterworth_sos,
                                         offline_derivatives)
from exo_core.kinematics.fitting import (FitResult, FitSettings, KinematicFitter, OffsetRefinement, OffsetTerms,
                                         observed_directions, offset_terms, refine_common_offset)
from exo_core.kinematics.fitted_state import BASE_FRAME
from exo_core.kinematics.gap_fill import GapFillReport, GapFillSettings, fill_cluster_gaps
from exo_core.kinematics.rigid_fit import PlateFitter, PlatePoses
from exo_core.kinematics.scaling import ScaledHuman, Scaler, ScalingSettings

NS_PER_S = 1_000_000_000
TOO_FEW_MARKERS = "too few markers to fit"


@dataclass(frozen=True)
class RefineSettings:
    enabled: bool = True
    sample_every: int = 5  # frames between kept samples
    max_samples: int = 30  # frames used by the refinement
    min_samples: int = 10
    min_excursion_rad: float = 0.8  # any joint this far from the static posture
    when_observed: bool = True  # ... or, for the first, once the samples determine the offset (fitting.observed_directions)
    max_refinements: int = 4  # at 1x, 2x, 4x, 8x the samples of the first


@dataclass(frozen=True)
class SessionSettings:
    fit: FitSettings = FitSettings()
    calibration: CalibrationSettings = CalibrationSettings()
    refine: RefineSettings = RefineSettings()
    filters: FilterSettings = FilterSettings()
    min_markers: int = 6  # a frame with fewer markers of the body is not fitted
    scaling: ScalingSettings = ScalingSettings()
    gap_fill: GapFillSettings = GapFillSettings()  # offline only
    prime_residual: float = 1e-3  # the live chain's start left at the first live frame (prime_frames)

    @staticmethod
    def from_mapping(data: Mapping[str, Any]) -> "SessionSettings":
        return SessionSettings(
            fit=FitSettings.from_mapping(data.get("fitting", {})),
            calibration=CalibrationSettings(**data.get("calibration", {})),
            refine=RefineSettings(**data.get("refine", {})),
            filters=FilterSettings(**data.get("filters", {})),
            min_markers=int(data.get("min_markers", 6)),
            scaling=ScalingSettings.from_mapping(data.get("scaling") or {}),
            gap_fill=GapFillSettings.from_mapping(data.get("gap_fill")),
            prime_residual=float(data.get("prime_residual", 1e-3)),
        )

    @staticmethod
    def load() -> "SessionSettings":
        """config/fitting.yaml."""
        return SessionSettings.from_mapping(config.load("fitting", required=("fitting", "filters")))


@dataclass(frozen=True)
class FrameOutput:
    stamp_ns: int
    q: np.ndarray  # (nq,) tracked (filters.LivePositions); the frame's own fit is result.q
    v: np.ndarray  # (nv,)
    a: np.ndarray  # (nv,)
    result: FitResult
    plates: PlatePoses | None


@dataclass
class _Pending:
    stamp_ns: int
    labels: tuple[str, ...]
    positions: np.ndarray
    plates: PlatePoses | None = None  # fitted on arrival while buffered (they need no calibration)


@dataclass
class _Chain:
    """One run of warm-started fits and the live filters along it (module doc: two chains)."""

    fitter: KinematicFitter
    derivatives: LiveDerivatives
    positions: LivePositions
    last_fit_ns: int | None = None  # None: the next fit starts from the static pose


def prime_frames(filters: FilterSettings, residual: float) -> int:
    """Frames a live chain started cold needs before it agrees with one that ran all along to
    `residual` of their first difference: the difference of two runs of a linear filter decays
    as its slowest pole, here the largest of the live Butterworth's (filters.LiveDerivatives)
    and the alpha-beta tracker's (filters.LivePositions: z^2 - (2 - a - b) z + (1 - a), complex
    roots of radius sqrt(1 - a) at a = 0.25). The fits themselves forget their start within a
    few frames (the Levenberg-Marquardt solve converges to the frame's own minimum)."""
    radii = [float(np.abs(np.roots(section[3:])).max())
             for section in butterworth_sos(filters.live_cutoff_hz, filters.sample_rate_hz, filters.order)]
    a, b = filters.live_position_gain, filters.live_velocity_gain
    radii.append(float(np.abs(np.roots([1.0, -(2.0 - a - b), 1.0 - a])).max()))
    slowest = max(radii)
    return 1 if slowest <= 0.0 else max(1, int(np.ceil(np.log(residual) / np.log(slowest))))


@dataclass
class SessionCounts:
    frames_in: int = 0
    fitted: int = 0
    dropped: Counter = field(default_factory=Counter)  # reason -> frames
    swapped_repaired: int = 0
    swapped: Counter = field(default_factory=Counter)  # "arrived as -> is" -> frames
    unknown_labels: Counter = field(default_factory=Counter)  # label -> frames
    outliers: Counter = field(default_factory=Counter)  # label -> frames it was left out of


class FitSession:
    """The live state machine (see module doc). `push` returns the outputs it can give now.

    `defer_static` (a live graph): `push` gives the live chain's outputs only, and the static
    trial's come from `static_outputs` (a few at a time, after the live ones) and `flush`.
    Without it `push` gives them in stamp order, in the push that calibrates. The outputs are
    the same either way: only when they are given differs."""

    def __init__(
        self,
        model: pin.Model,
        q_neutral: np.ndarray,
        calibration_window_s: tuple[float, float],
        plate_layout: MarkerLayout | None = None,
        settings: SessionSettings = SessionSettings(),
        scaler: Scaler | None = None,
        defer_static: bool = False,
    ) -> None:
        self.model = model  # replaced by the scaled model at calibration when there is a scaler
        self.q_neutral = np.asarray(q_neutral, dtype=float)
        self.window = calibration_window_s
        self.settings = settings
        self.defer_static = defer_static
        self.plates = PlateFitter(plate_layout) if plate_layout is not None and plate_layout.labels else None
        self.scaler = scaler
        self.scaled: ScaledHuman | None = None
        self.calibration: Calibration | None = None
        self.refinement: OffsetRefinement | None = None
        self.counts = SessionCounts()
        self.prime_s = prime_frames(settings.filters, settings.prime_residual) / settings.filters.sample_rate_hz
        self._t0_ns: int | None = None
        self._buffer: list[_Pending] = []
        self._live: _Chain | None = None
        self._static: _Chain | None = None
        self._static_queue: deque[tuple[int, _Pending]] = deque()  # (ordinal, frame) not fitted yet
        self._static_done: deque[FrameOutput] = deque()  # fitted early (a refinement), not given yet
        self._ordinal = 0  # the frame's place among the fitted frames in stamp order (both chains)
        self._samples: list[tuple[int, tuple[str, ...], np.ndarray, np.ndarray]] = []  # by ordinal
        self._excursion = 0.0
        self._static_layout: KinematicFitter | None = None  # the calibration's layout, for the offset terms
        self._terms: dict[int, OffsetTerms] = {}  # ordinal -> the sample's share of the offset problem (first refinement)
        self._next_refine = 0
        self.refinements = 0
        self._joint_q = np.array([j.idx_q for j in model.joints[1:] if j.nq == 1], dtype=int)

    @property
    def fitter(self) -> KinematicFitter | None:
        """The live chain's fitter (with the layout in use), None before calibration."""
        return self._live.fitter if self._live is not None else None

    @property
    def calibrated(self) -> bool:
        return self._live is not None

    @property
    def static_pending(self) -> int:
        """Static-trial outputs not given yet (`static_outputs`)."""
        return len(self._static_queue) + len(self._static_done)

    def push(self, stamp_ns: int, labels: Iterable[str], positions: np.ndarray) -> list[FrameOutput]:
        frame = _Pending(int(stamp_ns), tuple(labels), np.asarray(positions, dtype=float).reshape(-1, 3))
        self.counts.frames_in += 1
        if self._t0_ns is None:
            self._t0_ns = frame.stamp_ns
        if self._live is None:
            if self._seconds(frame.stamp_ns) <= self.window[1]:
                # The plates' rigid fits need no calibration: done now, so the burst at the
                # window's end (which every live frame waits for) holds only the body's fits.
                frame.plates = self._plate_poses(frame)
                self._buffer.append(frame)
                return []
            self._calibrate(frame.stamp_ns)
            live = self._track(frame)
            return live if self.defer_static else self.static_outputs() + live
        return self._track(frame)

    def static_outputs(self, limit: int | None = None) -> list[FrameOutput]:
        """Up to `limit` (None: all) of the static trial's outputs not given yet, in stamp order."""
        out: list[FrameOutput] = []
        while self._static_done and (limit is None or len(out) < limit):
            out.append(self._static_done.popleft())
        while self._static_queue and (limit is None or len(out) < limit):
            out.append(self._static_step())
        return out

    def flush(self) -> list[FrameOutput]:
        """End of stream: calibrate from what was buffered if that never happened; every
        static-trial output not given yet."""
        if self._live is None and self._buffer:
            self._calibrate(None)
        return self.static_outputs()

    # ---- steps ---------------------------------------------------------------------------
    def _seconds(self, stamp_ns: int) -> float:
        return (stamp_ns - (stamp_ns if self._t0_ns is None else self._t0_ns)) / NS_PER_S

    def _calibrate(self, first_live_ns: int | None) -> None:
        """Calibrate from the buffered frames; queue them for the static chain and prime the
        live chain over those of the last `prime_s` before `first_live_ns` (None: no live frame)."""
        start, end = self.window
        frames = [f for f in self._buffer if start <= self._seconds(f.stamp_ns) <= end] or self._buffer
        labels = sorted({label for f in frames for label in f.labels if self._is_body(label)})
        column = {label: i for i, label in enumerate(labels)}
        samples = np.full((len(frames), len(labels), 3), np.nan)
        for k, f in enumerate(frames):
            for label, p in zip(f.labels, f.positions):
                if label in column:
                    samples[k, column[label]] = p
        if self.scaler is not None:
            self.scaled = self.scaler.scale(labels, samples, self.settings.calibration)
            self.model, self.q_neutral = self.scaled.human.model, self.scaled.human.q_neutral()
        self.calibration = calibrate_static(self.model, self.q_neutral, labels, samples, self.settings.calibration)
        self._static, self._live = self._new_chain(), self._new_chain()
        buffered, self._buffer = self._buffer, []
        for f in buffered:
            if self._live.fitter.known_count(f.labels) < self.settings.min_markers:
                self.counts.dropped[TOO_FEW_MARKERS] += 1
                continue
            self._ordinal += 1
            self._static_queue.append((self._ordinal, f))
        if first_live_ns is not None:
            since = first_live_ns - int(round(self.prime_s * NS_PER_S))
            for _ordinal, f in self._static_queue:
                if f.stamp_ns >= since:
                    self._filtered(self._live, f, self._fit_on(self._live, f))

    def _new_chain(self) -> _Chain:
        assert self.calibration is not None
        return _Chain(KinematicFitter(self.model, self.calibration.layout, self.calibration.q_static, self.settings.fit),
                      LiveDerivatives(self.model, self.settings.filters), LivePositions(self.model, self.settings.filters))

    def _is_body(self, label: str) -> bool:
        segment = label_segment(label)
        return self.model.existFrame(segment) and (self.plates is None or segment not in self.plates.segments)

    def _fit_on(self, chain: _Chain, frame: _Pending) -> FitResult:
        assert self.calibration is not None
        start = cold_start_for(chain.fitter, self.calibration.q_static, chain.last_fit_ns, frame.stamp_ns, self.settings)
        result = chain.fitter.fit(frame.labels, frame.positions, cold_start=start)
        chain.last_fit_ns = frame.stamp_ns
        return result

    def _filtered(self, chain: _Chain, frame: _Pending, result: FitResult) -> FrameOutput:
        t_s = frame.stamp_ns / NS_PER_S
        d = chain.derivatives.update(t_s, result.q)
        q = chain.positions.update(t_s, result.q)
        plates = frame.plates if frame.plates is not None else self._plate_poses(frame)
        return FrameOutput(frame.stamp_ns, q, d.velocity, d.acceleration, result, plates)

    def _track(self, frame: _Pending) -> list[FrameOutput]:
        """A live frame on the live chain."""
        assert self._live is not None
        if self._live.fitter.known_count(frame.labels) < self.settings.min_markers:
            self.counts.dropped[TOO_FEW_MARKERS] += 1
            return []
        self._ordinal += 1
        result = self._fit_on(self._live, frame)
        self._account(result)
        self._keep_sample(self._ordinal, frame, result)
        if self._maybe_refine():
            result = self._refit(frame, result)
        return [self._filtered(self._live, frame, result)]

    def _static_step(self) -> FrameOutput:
        """The next static-trial frame on the static chain (samples kept; it never refines)."""
        assert self._static is not None
        ordinal, frame = self._static_queue.popleft()
        result = self._fit_on(self._static, frame)
        self._account(result)
        self._keep_sample(ordinal, frame, result)
        return self._filtered(self._static, frame, result)

    def _plate_poses(self, frame: _Pending) -> PlatePoses | None:
        return self.plates.fit(frame.labels, frame.positions) if self.plates is not None else None

    def _account(self, result: FitResult) -> None:
        self.counts.fitted += 1
        self.counts.swapped_repaired += len(result.swapped)
        self.counts.swapped.update(f"{arrived} -> {label}" for arrived, label in result.swapped)
        self.counts.outliers.update(result.outliers)
        for label in result.unknown_labels:
            if self.plates is None or label_segment(label) not in self.plates.segments:
                self.counts.unknown_labels[label] += 1

    def _refit(self, frame: _Pending, result: FitResult) -> FitResult:
        """The frame fitted again with the layout just refined, from its fit with the old one;
        the live filters are moved by the difference of the two fits. The layout is how the
        pose is measured, not the body: its change is no motion, and without this the causal
        filters took the step of the fit for one (a spike in the rates and their slope: the
        pelvis load peak of a fast lift 14-23 % over truth, docs/lift.md)."""
        assert self._live is not None
        refit = self._live.fitter.fit(frame.labels, frame.positions, cold_start=result.q)
        shift = pin.difference(self.model, result.q, refit.q)
        self._live.derivatives.rebase(shift)
        self._live.positions.rebase(shift)
        return refit

    def _refining(self) -> bool:
        s = self.settings.refine
        return s.enabled and self.calibration is not None and self.refinements < s.max_refinements

    def _keep_sample(self, ordinal: int, frame: _Pending, result: FitResult) -> None:
        """Every `sample_every`-th fitted frame in stamp order (whichever chain fits it) is a
        refinement sample, while refinements are to come."""
        if not self._refining() or ordinal % self.settings.refine.sample_every:
            return
        insort(self._samples, (ordinal, frame.labels, frame.positions, result.q.copy()), key=lambda sample: sample[0])
        assert self.calibration is not None
        if self.refinements == 0 and self.settings.refine.when_observed:
            if self._static_layout is None:
                self._static_layout = KinematicFitter(self.model, self.calibration.layout, self.calibration.q_static,
                                                      self.settings.fit)
            self._terms[ordinal] = offset_terms(self._static_layout, self.calibration.q_static, frame.labels,
                                                frame.positions, result.q)
        moved = np.abs(result.q[self._joint_q] - self.calibration.q_static[self._joint_q]).max(initial=0.0)
        self._excursion = max(self._excursion, float(moved))

    def _maybe_refine(self) -> bool:
        """Refine once the body moved far enough, or (the first time, `when_observed`) once the
        samples the refinement would use determine the offset in some direction
        (fitting.observed_directions: the refined layout, refined along those only, is then sure
        to be nearer the truth than the static one, whatever the residuals' correlation), then again each time the samples have doubled (up to
        `max_refinements`), each time from the static layout over samples spread across
        everything seen so far: later, deeper postures see the offset best. Samples the static
        chain has still to fit count as due; they are fitted before a refinement uses them (the
        evidence waits for them). True when the layout changed at this frame."""
        s = self.settings.refine
        if not self._refining():
            return False
        pending = sum(1 for ordinal, _ in self._static_queue if ordinal % s.sample_every == 0)
        due = len(self._samples) + pending >= max(s.min_samples, self._next_refine)
        if not due:
            return False
        spread = lambda: np.unique(np.linspace(0, len(self._samples) - 1, s.max_samples).astype(int))  # noqa: E731
        directions = None  # all
        if self._excursion < s.min_excursion_rad:
            if not self._terms or pending:
                return False
            directions = observed_directions([self._terms[self._samples[k][0]] for k in spread()])
            if directions.shape[1] == 0:
                return False
        while self._static_queue:  # the static trial's samples, at the stamps a single chain had them
            self._static_done.append(self._static_step())
        chosen = [self._samples[k] for k in spread()]  # the static queue's samples now among them
        assert self.calibration is not None and self._live is not None
        static = KinematicFitter(self.model, self.calibration.layout, self.calibration.q_static, self.settings.fit)
        self.refinement = refine_common_offset(
            static, self.calibration.q_static, [(l, p) for _, l, p, _ in chosen], [q for _, _, _, q in chosen],
            directions=directions, posture_damping=1e-3 if directions is None else 0.0)
        self._live.fitter = KinematicFitter(self.model, self.refinement.layout, self._live.fitter.q, self.settings.fit)
        self.refinements += 1
        self._terms.clear()
        self._next_refine = 2 * len(self._samples)
        return True


@dataclass(frozen=True)
class OfflineFit:
    stamps_ns: np.ndarray  # (T,)
    q: np.ndarray  # (T, nq) zero-lag filtered (the per-frame fits are in `results`)
    v: np.ndarray  # (T, nv)
    a: np.ndarray  # (T, nv)
    results: list[FitResult]
    plates: list[PlatePoses | None]
    calibration: Calibration
    refinement: OffsetRefinement | None
    fitter: KinematicFitter  # with the final layout
    scaled: ScaledHuman | None = None  # the scaled model and its factors, when scaling was on
    gap_fill: GapFillReport = GapFillReport()


def fit_offline(
    model: pin.Model,
    q_neutral: np.ndarray,
    calibration_window_s: tuple[float, float],
    frames: list[tuple[int, tuple[str, ...], np.ndarray]],
    plate_layout: MarkerLayout | None = None,
    settings: SessionSettings = SessionSettings(),
    scaler: Scaler | None = None,
) -> OfflineFit:
    """Two passes over a recorded stream, its short marker gaps filled from their clusters
    (exo_core.kinematics.gap_fill): the live steps to find the calibration and its refinement (and, with a
    scaler, the scaled model), then every frame again with the final layout (zero-lag
    derivatives)."""
    frames, gap_fill = fill_cluster_gaps(frames, settings.gap_fill)
    session = FitSession(model, q_neutral, calibration_window_s, plate_layout, settings, scaler)
    for stamp, labels, positions in frames:
        session.push(stamp, labels, positions)
    session.flush()
    if session.calibration is None or session.fitter is None:
        raise ValueError("fit_offline: the stream holds no frame to calibrate from")
    model = session.model
    layout = session.refinement.layout if session.refinement is not None else session.calibration.layout
    fitter = KinematicFitter(model, layout, session.calibration.q_static, settings.fit)
    stamps, qs, results, plates = [], [], [], []
    last_fit: int | None = None
    for stamp, labels, positions in frames:
        if fitter.known_count(labels) < settings.min_markers:
            continue
        result = fitter.fit(labels, positions, cold_start=cold_start_for(
            fitter, session.calibration.q_static, last_fit, stamp, settings))
        last_fit = stamp
        stamps.append(stamp)
        qs.append(result.q)
        results.append(result)
        plates.append(session.plates.fit(labels, positions) if session.plates is not None else None)
    stamps_arr = np.array(stamps, dtype=np.int64)
    d = offline_derivatives(model, stamps_arr / NS_PER_S, np.array(qs), settings.filters)
    return OfflineFit(stamps_arr, d.position, d.velocity, d.acceleration, results, plates, session.calibration,
                      session.refinement, fitter, session.scaled, gap_fill)


def cold_start_for(fitter: KinematicFitter, q_static: np.ndarray, last_fit_ns: int | None, stamp_ns: int,
                   settings: SessionSettings) -> np.ndarray | None:
    """Where to cold-start this frame's fit, or None to warm-start it: the static pose for the
    first fit after calibration; the last pose after a gap in the fitted frames longer than
    `filters.max_gap_s` (too few markers, an outage) or a stamp going back, where the last
    fit's velocity says nothing and one warm step from it does not reach the body (a 1.5 s
    outage had left the first frame back 17 deg off): it then gets the cold iteration budget."""
    if last_fit_ns is None:
        return q_static
    return None if settings.filters.continues(last_fit_ns / NS_PER_S, stamp_ns / NS_PER_S) else fitter.q


def output_poses(output: FrameOutput) -> dict[str, np.ndarray]:
    """The frames EXO_POSE_TOPIC carries for one output: the base, then the plates seen."""
    poses = {BASE_FRAME: pin.XYZQUATToSE3(output.q[:7]).homogeneous}
    if output.plates is not None:
        poses.update(output.plates.poses)
    return poses


def chair_plate_layout() -> MarkerLayout:
    """The chairless chair's plate markers in their segment frames (models/chair.py)."""
    from exo_core.models.chair import SIDES, marker_positions_local

    return MarkerLayout.from_known({label: local for side in SIDES
                                    for label, (_frame, local) in marker_positions_local(side).items()})


def model_plate_layout(model: pin.Model, labels: Iterable[str]) -> MarkerLayout:
    """Plate markers of a device model whose markers are frames named by label (the spinal
    exoskeleton, models/spinal.py): each expressed in its segment's frame at neutral."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    local = {}
    for label in labels:
        segment = label_segment(label)
        if model.existFrame(label) and model.existFrame(segment):
            seg = data.oMf[model.getFrameId(segment)]
            local[label] = seg.actInv(data.oMf[model.getFrameId(label)].translation)
    return MarkerLayout.from_known(local)
