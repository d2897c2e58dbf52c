"""Seed 000 section 3: the parametric study of the contact-muscle strength S0 and gradient (c1, c2).

For each seat height (one quiet-sitting frame per recording, averaged over its quiet window) and
each gradient, the estimator runs over a grid of S0; each run gives one row of sweep.csv.

The optimal zone is around the vertex of each support-CoP curve (seed 000 Fig. 3): below it more
strength raises the support at a nearly fixed CoP, past it more strength mainly moves the CoP.
The vertex is found as the knee of the curve in the (CoP, support) plane, each axis scaled to
its range along the curve: the point farthest from the chord joining the weakest and the
strongest S0 (the "kneedle" rule). The zone is the S0 range around the vertex whose CoP stays
within `ZONE_COP_M` of the vertex's.

The criterion defaults to seed 000's polynomial of power 3 (section 2.2) for the sweep, since
the sweep reproduces that paper; the live estimator's default stays config/estimator.yaml's.
For the same reason the human's feet are seed 000's (AnyBody's GRF prediction: 25 nodes of
200 N per foot, config/contact.yaml `seed000_feet`), not the live estimator's `feet`: how cheaply
the feet take shear decides how far strong seat muscles move the CoP rearward (Figs. 2-4).

Column conventions (sweep.csv):
- cop_from_front_m: distance of the CoP (mean of both pads) from the seat's front edge along
  the seat (seed 000 Fig. 3; the pad is 0.205 m long).
- knee_moment_nm: knee *extension* moment, ankle_moment_nm: ankle *plantarflexion* moment
  (seed 000 Fig. 4), i.e. minus the contract's flexion/dorsiflexion-positive net moments,
  averaged over both sides; activations are the right side's (the posture is symmetric).
- contact_act_max: the highest activation of any seat contact muscle; peak_pressure_pa: the
  highest estimated cell pressure on either pad.

Runs are parallel: one task per (condition, gradient) curve, so each task builds the model once
and warm-starts along S0; a dask.distributed LocalCluster of processes by default, or the
cluster at `scheduler` when given.
"""

from __future__ import annotations

import csv
import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

from exo_core.devices.seat_pad import MAT_X_OFFSET_M, PAD_LENGTH_M
from exo_core.estimation.estimator import EstimatorSettings, FrameEstimate, FrameInput, InterfaceEstimator, SeatStrength
from exo_core.estimation.chair_legs import ChairLegError, fitted_leg
from exo_core.estimation.contact import load_contact_config
from exo_core.models.chair import LegLengths
from exo_core.subject import Subject

GRADIENTS: tuple[tuple[float, float], ...] = ((1.0, 1.0), (0.9, 1.1), (0.8, 1.2))
DEFAULT_S0: tuple[float, ...] = (1.0, 2.0, 3.5, 5.0, 7.5, 10.0, 15.0, 20.0, 30.0, 50.0, 75.0, 100.0, 150.0)
CONDITIONS: tuple[str, ...] = ("low", "comfort", "high")
ZONE_COP_M = 0.005  # the optimal zone: CoP within 5 mm of the vertex's
SWEEP_CRITERION = "cubic"  # seed 000 section 2.2
SWEEP_FEET = "seed000_feet"  # config/contact.yaml: seed 000's feet (AnyBody GRF prediction)


class SweepError(RuntimeError):
    """A sweep that cannot run or whose results cannot be summarised (says which and why)."""

    def __init__(self, what: str, problem: str) -> None:
        super().__init__(f"sweep {what}: {problem}")
        self.what = what
        self.problem = problem


@dataclass(frozen=True)
class QuietFrame:
    """One seat height's averaged quiet-sitting frame and what was measured there."""

    condition: str
    subject: Subject
    frame: FrameInput
    measured_support_pct: float  # from the feet plate (NaN without one)
    measured_cop_from_front_m: float  # from the mats


@dataclass(frozen=True)
class SweepRow:
    condition: str
    S0: float
    c1: float
    c2: float
    support_pct: float
    cop_from_front_m: float
    knee_moment_nm: float
    ankle_moment_nm: float
    vastus_lateralis_act: float
    gastrocnemius_act: float
    contact_act_max: float
    peak_pressure_pa: float
    status: str  # solver status, kept out of the CSV's required columns but written last


@dataclass(frozen=True)
class CurveResult:
    """One (condition, gradient) curve: its rows and the estimated pressure maps per S0."""

    rows: tuple[SweepRow, ...]
    pressure_left: dict[float, np.ndarray]  # S0 -> (40, 20) Pa, left pad (seed 000 Fig. 2)


@dataclass(frozen=True)
class RecordingStreams:
    """What the sweep reads from one recording, as numpy (the caller decodes the MCAP)."""

    condition: str
    subject: Subject
    calibration_s: tuple[float, float]  # /recording/info calibration window (s after first stamp)
    plate_origins: dict[str, np.ndarray]
    marker_frames: list[tuple[int, tuple[str, ...], np.ndarray]]  # (stamp, labels, (K, 3))
    mat_stamps: dict[str, np.ndarray]  # side -> (T,) ns
    mats: dict[str, np.ndarray]  # side -> (T, 40, 20) Pa
    feet_stamps: np.ndarray  # (P,) ns, empty without a feet plate
    feet_force: np.ndarray  # (P, 3) N, force of the plate on the feet
    leg_lengths: LegLengths = LegLengths()  # /recording/info exo lengths
    plates: Mapping[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)  # name -> (stamps, (P, 6) wrench)


QUIET_WINDOW_S = 3.0  # seed 000 section 2.1: at least three seconds of static resting posture


def _mean_rotation(rotations: np.ndarray) -> np.ndarray:
    """The rotation nearest (Frobenius) to the mean of (T, 3, 3) rotations."""
    u, _, vt = np.linalg.svd(rotations.mean(axis=0))
    r = u @ vt
    return r if np.linalg.det(r) > 0 else u @ np.diag([1.0, 1.0, -1.0]) @ vt


def _mean_pose(poses: list[np.ndarray]) -> np.ndarray:
    stack = np.array(poses)
    out = np.eye(4)
    out[:3, :3] = _mean_rotation(stack[:, :3, :3])
    out[:3, 3] = stack[:, :3, 3].mean(axis=0)
    return out


def _mean_configuration(model, qs: np.ndarray) -> np.ndarray:
    """Mean of configurations: joint angles and root position averaged, root rotation by
    `_mean_rotation` (the sway is a few tenths of a degree, so any mean would do)."""
    import pinocchio as pin

    q = qs.mean(axis=0)
    rotations = np.array([pin.Quaternion(np.asarray(x[3:7])).toRotationMatrix() for x in qs])
    quat = pin.Quaternion(_mean_rotation(rotations))
    q[3:7] = [quat.x, quat.y, quat.z, quat.w]
    return q


def quiet_frame(streams: RecordingStreams, quiet_s: float = QUIET_WINDOW_S) -> QuietFrame:
    """Seed 000's static model of one trial: the averaged last `quiet_s` seconds of quiet sitting.

    Kinematics: the fitter's offline pass (fit_session.fit_offline) over the whole trial (its
    warm-started tracking must follow the sit-down to land on the seated posture), joint angles,
    pad and lower-half poses (rigid plate fits) averaged over the quiet window, the chair legs
    closed from them (estimation/chair_legs.py), velocities and accelerations zero (a static
    posture, as seed 000 models it); the plates do not enter (predictive, as seed 000).
    Mats: time-mean image per side (a right-only recording mirrors it to the left). Measured
    support: weight minus the feet plate's mean vertical force, % of body weight.
    """
    from exo_core.kinematics.calibration import MarkerLayout
    from exo_core.kinematics.fit_session import fit_offline
    from exo_core.models.chair import marker_positions_local
    from exo_core.models.human import build_human

    frames = streams.marker_frames
    if not frames:
        raise SweepError(streams.condition, "recording has no markers")
    t_end = frames[-1][0]
    quiet_from = t_end - int(quiet_s * 1e9)
    human = build_human(streams.subject)
    plates = MarkerLayout.from_known({label: local for side in ("right", "left")
                                      for label, (_, local) in marker_positions_local(side).items()})
    fit = fit_offline(human.model, human.q_neutral(), streams.calibration_s, frames, plates)
    quiet = fit.stamps_ns >= quiet_from
    if not np.any(quiet):
        raise SweepError(streams.condition, "no fitted frame in the quiet window")
    q = _mean_configuration(human.model, fit.q[quiet])
    pads, legs = {}, {}
    for side in ("right", "left"):
        seen = _quiet_poses(fit, quiet, f"exo_{side[0]}_seat")
        if not seen:
            raise SweepError(streams.condition, f"the {side} pad's markers are never seen in the quiet window")
        pads[side] = _mean_pose(seen)
        lower = _quiet_poses(fit, quiet, f"exo_{side[0]}_lower")
        if lower:
            try:
                legs[side] = fitted_leg(side, pads[side], _mean_pose(lower), streams.leg_lengths)
            except ChairLegError as exc:
                raise SweepError(streams.condition, str(exc)) from exc
    pressure = {}
    for side in ("right", "left"):
        if side in streams.mats and len(streams.mats[side]):
            pick = streams.mat_stamps[side] >= quiet_from
            pressure[side] = streams.mats[side][pick].mean(axis=0)
    if "right" not in pressure:
        raise SweepError(streams.condition, "no right mat frames in the quiet window")
    pressure.setdefault("left", pressure["right"])  # CONTRACT.md: right only = mirrored left
    weight = streams.subject.mass * 9.81
    if len(streams.feet_stamps):
        fz = streams.feet_force[streams.feet_stamps >= quiet_from, 2].mean()
        support = 100.0 * (1.0 - fz / weight)
    else:
        support = float("nan")
    rows = (np.arange(40) + 0.5) * 0.0051
    cops = [cop_from_front(float(p.sum(axis=1) @ rows / p.sum())) for p in pressure.values()]
    zero = np.zeros(human.model.nv)
    frame = FrameInput(int(t_end), q, zero, zero, pads, pressure, streams.plate_origins, legs=legs)
    return QuietFrame(streams.condition, streams.subject, frame, float(support), float(np.mean(cops)))


def _quiet_poses(fit, quiet: np.ndarray, frame: str) -> list[np.ndarray]:
    return [p.poses[frame] for p, keep in zip(fit.plates, quiet) if keep and p is not None and frame in p.poses]


def cop_from_front(mat_x: float) -> float:
    """Mat x (from the mat's rear edge) -> distance from the pad's front edge (m)."""
    return PAD_LENGTH_M - (mat_x + MAT_X_OFFSET_M)


def row_from_estimate(condition: str, seat: SeatStrength, estimate: FrameEstimate) -> SweepRow:
    cop_x = float(np.nanmean([p.cop[0] for p in estimate.pads.values()]))
    both = lambda joint: 0.5 * (estimate.joint_moment(f"{joint}_r") + estimate.joint_moment(f"{joint}_l"))  # noqa: E731
    return SweepRow(
        condition=condition,
        S0=seat.s0,
        c1=seat.c1,
        c2=seat.c2,
        support_pct=float(estimate.support_pct),
        cop_from_front_m=cop_from_front(cop_x),
        knee_moment_nm=-both("knee_flexion"),
        ankle_moment_nm=-both("ankle_dorsiflexion"),
        vastus_lateralis_act=estimate.activation("vastus_lateralis_r"),
        gastrocnemius_act=estimate.activation("gastrocnemius_r"),
        contact_act_max=float(estimate.contact_activation_max),
        peak_pressure_pa=float(max(p.pressure.max() for p in estimate.pads.values())),
        status=estimate.diagnostics.status,
    )


def run_curve(quiet: QuietFrame, gradient: tuple[float, float], s0_values: Sequence[float],
              settings: EstimatorSettings) -> CurveResult:
    """One task: the estimator along S0 for one seat height and gradient (warm-started), with
    seed 000's feet."""
    from exo_core.models.human import build_human  # in the worker: models do not pickle

    human = build_human(quiet.subject)
    estimator = InterfaceEstimator(human, settings, load_contact_config(SWEEP_FEET))
    rows, maps = [], {}
    for s0 in sorted(s0_values):
        seat = SeatStrength(float(s0), *gradient)
        estimator = estimator.with_seat(seat)
        estimate = estimator.estimate(quiet.frame)
        rows.append(row_from_estimate(quiet.condition, seat, estimate))
        maps[float(s0)] = estimate.pads["left"].pressure
    return CurveResult(tuple(rows), maps)


def run_sweep(
    frames: Mapping[str, QuietFrame],
    s0_values: Sequence[float] = DEFAULT_S0,
    gradients: Sequence[tuple[float, float]] = GRADIENTS,
    settings: EstimatorSettings | None = None,
    scheduler: str | None = None,
    workers: int = 2,
    progress: bool = True,
) -> dict[tuple[str, tuple[float, float]], CurveResult]:
    """All curves, in parallel on dask (local processes, or the cluster at `scheduler`)."""
    from dask.distributed import Client, LocalCluster, as_completed
    from tqdm import tqdm

    settings = settings or EstimatorSettings.from_config(criterion=SWEEP_CRITERION, mode="predictive")
    tasks = [(c, g) for c in frames for g in gradients]
    if not tasks:
        raise SweepError("input", "no recordings to sweep")
    cluster = None if scheduler else LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                                  dashboard_address=None)
    client = Client(scheduler or cluster)
    try:
        futures = {client.submit(run_curve, frames[c], g, tuple(s0_values), settings, pure=False): (c, g)
                   for c, g in tasks}
        results = {}
        bar = tqdm(total=len(futures), desc="sweep curves", unit="curve", disable=not progress)
        for future in as_completed(futures):
            results[futures[future]] = future.result()
            bar.update(1)
        bar.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return {key: results[key] for key in tasks}


def all_rows(curves: Mapping[tuple[str, tuple[float, float]], CurveResult]) -> list[SweepRow]:
    return [row for curve in curves.values() for row in curve.rows]


def write_csv(rows: Iterable[SweepRow], path: Path) -> Path:
    names = [f.name for f in fields(SweepRow)]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=names)
        writer.writeheader()
        for row in rows:
            writer.writerow(asdict(row))
    return path


def read_csv(path: Path) -> list[SweepRow]:
    with open(path, newline="") as fh:
        out = []
        for record in csv.DictReader(fh):
            values = {f.name: (record[f.name] if f.type in ("str", str) else float(record[f.name]))
                      for f in fields(SweepRow)}
            out.append(SweepRow(**values))
        return out


def curve(rows: Iterable[SweepRow], condition: str, gradient: tuple[float, float]) -> list[SweepRow]:
    """One curve's rows, by increasing S0."""
    picked = [r for r in rows if r.condition == condition and (r.c1, r.c2) == tuple(gradient)]
    return sorted(picked, key=lambda r: r.S0)


def vertex_index(rows: Sequence[SweepRow]) -> int:
    """Index of the knee of a support-CoP curve (see module doc). `rows` sorted by S0."""
    if len(rows) < 3:
        raise SweepError("vertex", f"a curve needs at least 3 strengths, got {len(rows)}")
    pts = np.array([[r.cop_from_front_m, r.support_pct] for r in rows])
    span = np.ptp(pts, axis=0)
    pts = (pts - pts[0]) / np.where(span > 0, span, 1.0)
    chord = pts[-1] / (np.linalg.norm(pts[-1]) or 1.0)
    distance = np.abs(pts[:, 0] * chord[1] - pts[:, 1] * chord[0])
    return int(np.argmax(distance))


def vertex(rows: Sequence[SweepRow]) -> SweepRow:
    return rows[vertex_index(rows)]


def optimal_zone(rows: Sequence[SweepRow]) -> dict:
    """optimal.json: per condition and gradient, the vertex and the zone of S0 around it."""
    out: dict[str, dict[str, dict]] = {}
    for condition in sorted({r.condition for r in rows}):
        for gradient in sorted({(r.c1, r.c2) for r in rows if r.condition == condition}, reverse=True):
            c = curve(rows, condition, gradient)
            k = vertex_index(c)
            v = c[k]
            lo = k
            while lo > 0 and abs(c[lo - 1].cop_from_front_m - v.cop_from_front_m) <= ZONE_COP_M:
                lo -= 1
            hi = k
            while hi < len(c) - 1 and abs(c[hi + 1].cop_from_front_m - v.cop_from_front_m) <= ZONE_COP_M:
                hi += 1
            out.setdefault(condition, {})[f"c1={gradient[0]:g},c2={gradient[1]:g}"] = {
                "vertex_S0": v.S0,
                "support_pct": v.support_pct,
                "cop_from_front_m": v.cop_from_front_m,
                "zone_S0": [c[lo].S0, c[hi].S0],
            }
    return {"definition": "vertex = knee of the support-CoP curve (farthest point from the chord, axes "
                          "scaled to their ranges); zone = S0 around it with the CoP within "
                          f"{ZONE_COP_M * 1000:g} mm of the vertex's", "optimal": out}


def write_optimal(rows: Sequence[SweepRow], path: Path) -> Path:
    path.write_text(json.dumps(optimal_zone(rows), indent=2) + "\n")
    return path
