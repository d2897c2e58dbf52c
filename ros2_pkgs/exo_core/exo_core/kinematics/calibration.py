"""Where each marker sits on its segment: the static trial (seed 001 section 3.1.1).

CONTRACT.md, Markers: the calibration window is a static trial, standing upright with every
body joint angle at zero; marker positions on the segments are not given and are found from
it. The model is put at `q_neutral` with its free-flyer base (the pelvis) at a pose estimated
from the trial (see `estimate_base_pose`), and each marker's average world position over the
window is expressed in its segment's frame.

Exoskeleton markers are not calibrated: they sit on plates at places the device drawings give
(CONTRACT.md, Devices), so their layout is built with `MarkerLayout.from_known`.

Labels are `<segment>_<k>`, k = 1..3. A cluster's orientation frame (used by the orientation
term of eq. (1)) is built from its three markers by `cluster_frames`: origin at marker 1,
x toward marker 2, z normal to the plane of the three, y = z x x.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

MARKERS_PER_CLUSTER = 3


class CalibrationError(ValueError):
    """The static trial cannot calibrate a marker or a segment; says which and why."""

    def __init__(self, what: str, problem: str) -> None:
        super().__init__(f"{what}: {problem}")
        self.what = what
        self.problem = problem


def label_segment(label: str) -> str:
    """`r_thigh_2` -> `r_thigh`."""
    return label.rpartition("_")[0] or label


def label_index(label: str) -> int:
    """`r_thigh_2` -> 2 (0 when the label has no numeric suffix)."""
    tail = label.rpartition("_")[2]
    return int(tail) if tail.isdigit() else 0


def cluster_frames(p1: np.ndarray, p2: np.ndarray, p3: np.ndarray) -> np.ndarray:
    """Rotation matrices (K, 3, 3) of clusters from their three marker positions (K, 3)."""
    p1, p2, p3 = (np.asarray(p, dtype=float).reshape(-1, 3) for p in (p1, p2, p3))
    x = _unit(p2 - p1)
    z = _unit(_cross(x, p3 - p1))
    return np.stack([x, _cross(z, x), z], axis=-1)


# vec(skew(a)) = a @ SKEW_MAP (row-major): skew(a) = [[0,-z,y],[z,0,-x],[-y,x,0]]. Batched
# skews and cross products become one matmul, which numpy does far faster than np.cross.
SKEW_MAP = np.zeros((3, 9))
SKEW_MAP[2, 1], SKEW_MAP[1, 2], SKEW_MAP[2, 3], SKEW_MAP[0, 5], SKEW_MAP[1, 6], SKEW_MAP[0, 7] = -1, 1, 1, -1, -1, 1


def skew_batch(v: np.ndarray) -> np.ndarray:
    """Skew matrices (K, 3, 3) of vectors (K, 3)."""
    return (v @ SKEW_MAP).reshape(-1, 3, 3)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (skew_batch(a) @ b[:, :, None])[:, :, 0]


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.sqrt((v * v).sum(axis=1, keepdims=True))


@dataclass(frozen=True)
class Cluster:
    segment: str
    markers: tuple[int, int, int]  # indices into the layout, markers 1, 2, 3
    rotation_in_segment: np.ndarray  # (3, 3) cluster frame in the segment frame


@dataclass(frozen=True)
class MarkerLayout:
    """Markers on a model's segments: labels, segment per marker, position in segment frame."""

    labels: tuple[str, ...]
    segments: tuple[str, ...]
    local: np.ndarray  # (N, 3)
    clusters: tuple[Cluster, ...] = field(default=())

    @staticmethod
    def from_known(positions: dict[str, np.ndarray]) -> "MarkerLayout":
        """A layout from label -> position in the segment frame (device drawings)."""
        labels = tuple(sorted(positions, key=lambda s: (label_segment(s), label_index(s))))
        local = np.array([np.asarray(positions[label], dtype=float) for label in labels]).reshape(-1, 3)
        segments = tuple(label_segment(label) for label in labels)
        return MarkerLayout(labels, segments, local, _clusters_of(labels, segments, local))

    def index(self) -> dict[str, int]:
        return {label: i for i, label in enumerate(self.labels)}

    def subset(self, segments: set[str] | frozenset[str]) -> "MarkerLayout":
        keep = {label: self.local[i] for i, label in enumerate(self.labels) if self.segments[i] in segments}
        return MarkerLayout.from_known(keep)

    def merged(self, other: "MarkerLayout") -> "MarkerLayout":
        both = {label: self.local[i] for i, label in enumerate(self.labels)}
        both.update({label: other.local[i] for i, label in enumerate(other.labels)})
        return MarkerLayout.from_known(both)


def _clusters_of(labels: tuple[str, ...], segments: tuple[str, ...], local: np.ndarray) -> tuple[Cluster, ...]:
    """Every segment with markers 1, 2 and 3 (not collinear) forms a cluster."""
    by_name = {label: i for i, label in enumerate(labels)}
    clusters = []
    for segment in dict.fromkeys(segments):
        idx = [by_name.get(f"{segment}_{k}") for k in range(1, MARKERS_PER_CLUSTER + 1)]
        if None in idx:
            continue
        p = local[idx]
        if np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0])) < 1e-6:
            continue  # collinear: no orientation
        rotation = cluster_frames(p[0], p[1], p[2])[0]
        clusters.append(Cluster(segment, (idx[0], idx[1], idx[2]), rotation))
    return tuple(clusters)


@dataclass(frozen=True)
class Calibration:
    """The result of the static trial: the layout, the base pose used and per-marker quality."""

    layout: MarkerLayout
    base_pose: np.ndarray  # (4, 4) pelvis (free-flyer) pose in world during the trial
    q_static: np.ndarray  # the configuration the layout was computed at
    frames_used: np.ndarray  # (N,) frames in which each marker was seen (after outliers)
    spread_m: np.ndarray  # (N,) RMS distance of a marker's samples from its mean
    skipped: tuple[str, ...]  # labels seen too rarely to calibrate, or not on a model segment


@dataclass(frozen=True)
class CalibrationSettings:
    min_fraction_seen: float = 0.5  # of the window's frames, for a marker to be calibrated
    outlier_m: float = 0.01  # samples this far from a marker's median are ignored


def robust_mean(samples: np.ndarray, outlier_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per marker mean over frames of (T, N, 3) samples, ignoring NaN and far outliers.

    Returns (mean (N, 3), count (N,), rms spread (N,)); NaN mean where nothing usable.
    """
    median = np.nanmedian(samples, axis=0) if samples.shape[0] else np.full(samples.shape[1:], np.nan)
    distance = np.linalg.norm(samples - median[None], axis=2)
    good = np.isfinite(distance) & (distance <= outlier_m)
    count = good.sum(axis=0)
    weights = good[:, :, None].astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = np.where(weights, samples, 0.0).sum(axis=0) / count[:, None]
        spread = np.sqrt((np.where(good, distance, 0.0) ** 2).sum(axis=0) / count)
    mean[count == 0] = np.nan
    return mean, count, spread


def frame_placements(model: pin.Model, q: np.ndarray, names: list[str]) -> dict[str, pin.SE3]:
    """World placements of the named frames at q."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return {name: data.oMf[model.getFrameId(name)].copy() for name in names}


def estimate_base_pose(
    model: pin.Model, q_neutral: np.ndarray, centroids: dict[str, np.ndarray]
) -> np.ndarray:
    """Pelvis (free-flyer) pose during the static trial, as a 4x4 matrix.

    Rotation: identity. The contract defines `world` x as the direction the subject faces in
    the calibration trial and the subject stands upright with all joint angles zero, so the
    model's neutral orientation is the world's.
    Height: q_neutral's, which stands the model on the floor (z = 0 is the floor).
    Horizontal position: the one that puts the mean of the segments' centres of mass onto the
    mean of the observed cluster centroids (both over the same segments). Braces sit on the
    skin around a segment and left and right ones mirror each other, so their offsets from
    the segment axes largely cancel in the lateral direction; what remains (a few cm, mostly
    fore-aft) shifts every marker's calibrated position by one common world vector, which
    `fitting.refine_common_offset` estimates from the first moving frames.
    """
    q = q_neutral.copy()
    names = [s for s in centroids if model.existFrame(s)]
    if not names:
        raise CalibrationError("base pose", "no observed cluster lies on a model segment")
    placements = frame_placements(model, q, names)
    model_centres = np.array([_segment_centre(model, placements[s], s) for s in names])
    observed = np.array([centroids[s] for s in names])
    pose = np.eye(4)
    # Moving the base by d moves every segment by d (rotation stays the neutral one).
    root_now = np.asarray(q[:3], dtype=float) if _has_free_flyer(model) else np.zeros(3)
    pose[:3, 3] = root_now
    pose[:2, 3] += observed.mean(axis=0)[:2] - model_centres.mean(axis=0)[:2]
    return pose


def _segment_centre(model: pin.Model, placement: pin.SE3, segment: str) -> np.ndarray:
    """The segment's centre of mass in world (frame origin when the frame carries no mass)."""
    frame = model.frames[model.getFrameId(segment)]
    inertia = frame.inertia
    lever = inertia.lever if inertia.mass > 0 else np.zeros(3)
    if inertia.mass <= 0:
        # Body inertia usually sits on the joint; use the joint's if the frame is a body frame.
        joint_inertia = model.inertias[frame.parentJoint]
        if joint_inertia.mass > 0:
            joint_lever_in_frame = frame.placement.actInv(joint_inertia.lever)
            lever = joint_lever_in_frame
    return placement.act(lever)


def _has_free_flyer(model: pin.Model) -> bool:
    return model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer"


def with_base_pose(model: pin.Model, q: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """q with its free-flyer set to the 4x4 pose (unchanged if the model has none)."""
    q = q.copy()
    if _has_free_flyer(model):
        q[:7] = pin.SE3ToXYZQUAT(pin.SE3(pose[:3, :3], pose[:3, 3]))
    return q


def calibrate_static(
    model: pin.Model,
    q_neutral: np.ndarray,
    labels: list[str],
    samples: np.ndarray,
    settings: CalibrationSettings = CalibrationSettings(),
    base_pose: np.ndarray | None = None,
) -> Calibration:
    """Marker layout from the static trial.

    `labels` (N) name the columns of `samples` (T, N, 3): world positions per frame, NaN where
    a marker was not seen. Markers on segments the model lacks, or seen in fewer than
    `min_fraction_seen` of the frames, are skipped and listed. `base_pose` (4x4) overrides
    the estimate of the pelvis pose when it is known by other means.
    """
    samples = np.asarray(samples, dtype=float)
    if samples.ndim != 3 or samples.shape[1:] != (len(labels), 3):
        raise CalibrationError("samples", f"shape {samples.shape} does not match {len(labels)} labels")
    if samples.shape[0] == 0:
        raise CalibrationError("calibration window", "holds no marker frame")
    mean, count, spread = robust_mean(samples, settings.outlier_m)
    enough = (count >= settings.min_fraction_seen * samples.shape[0]) & (count > 0)
    on_model = np.array([model.existFrame(label_segment(label)) for label in labels], dtype=bool)
    use = enough & on_model
    if not use.any():
        raise CalibrationError("calibration window", "no marker was seen often enough on a model segment")
    used = [label for label, u in zip(labels, use) if u]
    centroids = _centroids(used, mean[use])
    pose = estimate_base_pose(model, q_neutral, centroids) if base_pose is None else np.asarray(base_pose, float)
    q_static = with_base_pose(model, q_neutral, pose)
    placements = frame_placements(model, q_static, sorted({label_segment(label) for label in used}))
    local = {label: placements[label_segment(label)].actInv(p) for label, p in zip(used, mean[use])}
    layout = MarkerLayout.from_known(local)
    order = [labels.index(label) for label in layout.labels]
    skipped = tuple(label for label, u in zip(labels, use) if not u)
    return Calibration(layout, pose, q_static, count[order], spread[order], skipped)


def _centroids(labels: list[str], positions: np.ndarray) -> dict[str, np.ndarray]:
    """Mean position per segment of its calibrated markers."""
    by_segment: dict[str, list[np.ndarray]] = {}
    for label, p in zip(labels, positions):
        by_segment.setdefault(label_segment(label), []).append(p)
    return {segment: np.mean(ps, axis=0) for segment, ps in by_segment.items()}


def static_centroids(labels: list[str], samples: np.ndarray, settings: CalibrationSettings = CalibrationSettings()
                     ) -> dict[str, np.ndarray]:
    """World centroid of each fully calibrated cluster in the static trial: segment -> (3,).

    Only clusters whose markers 1, 2 and 3 were all seen in at least `min_fraction_seen` of the
    frames count: the centroid of two of three markers is not the brace's centre (the scale
    measurements of exo_core.kinematics.scaling compare it with the brace centre's nominal place).
    """
    samples = np.asarray(samples, dtype=float)
    if samples.ndim != 3 or samples.shape[1:] != (len(labels), 3) or samples.shape[0] == 0:
        raise CalibrationError("samples", f"shape {samples.shape} does not hold {len(labels)} labels' frames")
    mean, count, _spread = robust_mean(samples, settings.outlier_m)
    seen = {label: p for label, p, n in zip(labels, mean, count)
            if n > 0 and n >= settings.min_fraction_seen * samples.shape[0]}
    out = {}
    for segment in dict.fromkeys(label_segment(label) for label in labels):
        members = [seen.get(f"{segment}_{k}") for k in range(1, MARKERS_PER_CLUSTER + 1)]
        if all(p is not None for p in members):
            out[segment] = np.mean(members, axis=0)
    return out
