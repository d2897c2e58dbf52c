"""Segment lengths from the static trial, as OpenSim's scale tool does it.

OpenSim's ScaleTool (Delp et al. 2007, IEEE Trans. Biomed. Eng. 54:1940; OpenSim User's Guide,
"How Scaling Works") takes a MeasurementSet of marker pairs per body; a body's scale factor is
the pairs' distance in the static trial over the same pairs' distance on the generic model. The
model side needs each marker's nominal place on the generic model: a marker-placement protocol.
CONTRACT.md says the recording does not give where markers sit on a human segment, so the
protocol is configuration (config/marker_protocol.yaml, `MarkerProtocol`).

How it is done here (config/fitting.yaml `scaling`):

- A cluster's three markers lie anywhere on their brace, so the point with a nominal place is
  the brace's centre: the static centroid of the cluster (calibration.static_centroids), against
  the protocol's place (`along` x segment length on the long axis + `offset`, segment frame).
- A measurement is one distance the static trial determines (every joint at 0, soles on the
  floor z = 0, CONTRACT.md): between two centroids, or a centroid's height above the floor.
- The unknowns are one length factor per group of segments. A distance may span segments of
  several groups (the trunk_upper centroid's height spans shank, thigh, LPT, MPT and half of
  UPT), so the factors come from weighted least squares over all measurements (Gauss-Newton).
  At the static posture the model's centroid positions are affine in the factors (segment
  lengths are joint offsets and `along` scales with them), so their derivative is exact from
  one model per group.
- Standard errors: the protocol's centroid tolerance sigma (per axis) propagated through the
  fit, covariance (J^T W J)^-1 with W = 1/sigma^2 for a height and 1/(2 sigma^2) for a pair;
  measurements sharing a centroid are treated as independent (an approximation). A factor whose
  standard error exceeds `max_standard_error`, or which no seen cluster measures, or which
  falls outside models/human.py's SCALE_RANGE, is left at 1 and reported with the reason.

What the default factors (config/fitting.yaml) are measured from:

- `legs` (both thighs and shanks, one factor): the heights of the shank and thigh centroids,
  and the pelvis centroid's (which also spans the lower 0.39 of LPT).
- `trunk` (pelvis = de Leva LPT, trunk_mid = MPT, trunk_upper = UPT, one factor): the heights
  of the pelvis, trunk_mid and trunk_upper centroids, and of the head and both upper-arm
  centroids (which span the whole trunk, taking the head, the upper arms and the shoulder drop
  at their unscaled values), given the legs' factor.

Not scaled, and why:

- head: it carries no joint beyond it; the head-trunk_upper centroid span is ~0.25 m, i.e. a
  ~8 % standard error at the lab's +-4 cm brace placement. (Its centroid's height is used for
  the trunk, with the head at its de Leva length.)
- feet: the foot's length runs heel to toe, horizontal in the static trial, with one cluster
  per foot: no static distance spans it (models/human.py does not scale the foot).
- arms: each side's upper-arm-to-forearm centroid span is ~0.3 m (~6 % per side); they can be
  made groups for a protocol that places markers more tightly (anatomical landmarks).
- thigh and shank separately: the spans that separate them are < 0.3 m (4-5 % standard error);
  the two share the `legs` factor. The hip, shoulder and sole geometry (widths, ankle height)
  is not scaled (the static trial at zero joint angles does not see a joint centre).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from exo_core import config
from exo_core.kinematics.calibration import CalibrationSettings, frame_placements, static_centroids
from exo_core.models.human import SCALABLE_SEGMENTS, SCALE_RANGE, HumanModel, build_human
from exo_core.subject import Subject

FLOOR = "floor"
_PROBE = 0.1  # factor step of the per-group models (exact: positions are affine in the factors)
_GN_ITERATIONS = 20
_GN_TOLERANCE = 1e-10


class ScalingError(ValueError):
    """The protocol or the scaling settings cannot scale the model; says which item and why."""

    def __init__(self, what: str, problem: str) -> None:
        super().__init__(f"{what}: {problem}")
        self.what = what
        self.problem = problem


# ----------------------------------------------------------------------------- protocol

@dataclass(frozen=True)
class ClusterPlacement:
    along: float  # fraction of the segment length from the proximal joint, on the long axis
    offset: np.ndarray  # (3,) m, segment frame


@dataclass(frozen=True)
class MarkerProtocol:
    """Nominal brace centres on their segments (config/marker_protocol.yaml)."""

    name: str
    centroid_tolerance_m: float
    clusters: Mapping[str, ClusterPlacement]

    @staticmethod
    def from_mapping(data: Mapping[str, Any]) -> "MarkerProtocol":
        try:
            clusters = {segment: ClusterPlacement(float(c["along"]), _vector3(c.get("offset", (0, 0, 0)), segment))
                        for segment, c in data["clusters"].items()}
            tolerance = float(data["centroid_tolerance_m"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ScalingError("marker_protocol.yaml", f"bad protocol entry: {exc!r}") from exc
        if tolerance <= 0.0:
            raise ScalingError("marker_protocol.yaml", f"centroid_tolerance_m must be > 0, got {tolerance}")
        return MarkerProtocol(str(data.get("name", "")), tolerance, clusters)

    @staticmethod
    def load() -> "MarkerProtocol":
        return MarkerProtocol.from_mapping(config.load("marker_protocol", required=("protocol",))["protocol"])

    def local(self, human: HumanModel, segment: str) -> np.ndarray:
        """The nominal brace centre in the segment frame of `human`."""
        if segment not in self.clusters:
            raise ScalingError(f"cluster {segment}", "not in the marker protocol")
        seg, place = human.segments[segment], self.clusters[segment]
        return place.along * seg.length * seg.axis + place.offset

    def nominal_centroids(self, human: HumanModel, segments: Sequence[str]) -> dict[str, np.ndarray]:
        """World places of the named brace centres in the static posture (q_neutral)."""
        placements = frame_placements(human.model, human.q_neutral(), list(segments))
        return {s: placements[s].act(self.local(human, s)) for s in segments}


def _vector3(value: Any, what: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,):
        raise ScalingError(f"cluster {what}", f"offset must be 3 numbers, got {value!r}")
    return v


# ----------------------------------------------------------------------------- settings

@dataclass(frozen=True)
class ScalingSettings:
    """config/fitting.yaml `scaling` (see there and the module docstring)."""

    enabled: bool = False
    groups: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    measurements: tuple[tuple[str, str], ...] = ()
    max_standard_error: float = 0.04

    @staticmethod
    def from_mapping(data: Mapping[str, Any]) -> "ScalingSettings":
        groups = {str(g): tuple(str(s) for s in segs) for g, segs in (data.get("groups") or {}).items()}
        pairs = tuple(_pair(p) for p in data.get("measurements") or ())
        settings = ScalingSettings(bool(data.get("enabled", False)), groups, pairs,
                                   float(data.get("max_standard_error", 0.04)))
        settings.check()
        return settings

    def check(self) -> None:
        owner: dict[str, str] = {}
        for group, segments in self.groups.items():
            for segment in segments:
                if segment not in SCALABLE_SEGMENTS:
                    raise ScalingError(f"scaling group {group}", f"{segment!r} is not a scalable segment "
                                       f"({', '.join(SCALABLE_SEGMENTS)})")
                if segment in owner:
                    raise ScalingError(f"scaling group {group}", f"{segment} is already in group {owner[segment]}")
                owner[segment] = group


def _pair(value: Any) -> tuple[str, str]:
    if not isinstance(value, (list, tuple)) or len(value) != 2 or FLOOR == value[1] or value[0] == value[1]:
        raise ScalingError("scaling measurement", f"{value!r}: need [cluster, cluster] or [floor, cluster]")
    return str(value[0]), str(value[1])


# ----------------------------------------------------------------------------- measurements

def distance(points: Mapping[str, np.ndarray], pair: tuple[str, str]) -> float:
    """A measurement on centroids: their distance, or (a = floor) b's height above z = 0."""
    a, b = pair
    return float(points[b][2]) if a == FLOOR else float(np.linalg.norm(points[a] - points[b]))


def _gradient(points: Mapping[str, np.ndarray], slopes: Mapping[str, np.ndarray], pair: tuple[str, str]) -> np.ndarray:
    """d distance / d factors (G,), from each centroid's d position / d factors (3, G)."""
    a, b = pair
    if a == FLOOR:
        return slopes[b][2]
    u = (points[a] - points[b]) / max(np.linalg.norm(points[a] - points[b]), 1e-12)
    return u @ (slopes[a] - slopes[b])


@dataclass(frozen=True)
class AffineCentroids:
    """Nominal centroid positions at the static posture as base + slopes @ (factors - 1)."""

    base: dict[str, np.ndarray]  # segment -> (3,)
    slopes: dict[str, np.ndarray]  # segment -> (3, G)

    def at(self, factors: np.ndarray) -> dict[str, np.ndarray]:
        return {s: p + self.slopes[s] @ (factors - 1.0) for s, p in self.base.items()}


def affine_centroids(subject: Subject, protocol: MarkerProtocol, groups: Mapping[str, Sequence[str]],
                     clusters: Sequence[str]) -> AffineCentroids:
    base = protocol.nominal_centroids(build_human(subject), clusters)
    columns = []
    for segments in groups.values():
        probe = protocol.nominal_centroids(build_human(subject, {s: 1.0 + _PROBE for s in segments}), clusters)
        columns.append({s: (probe[s] - base[s]) / _PROBE for s in clusters})
    slopes = {s: np.stack([c[s] for c in columns], axis=1).reshape(3, len(columns)) for s in clusters}
    return AffineCentroids(base, slopes)


# ----------------------------------------------------------------------------- estimate

@dataclass(frozen=True)
class MeasurementResult:
    pair: tuple[str, str]
    static_m: float  # in the static trial
    generic_m: float  # on the de Leva model, nominal centroids
    scaled_m: float  # on the scaled model


@dataclass(frozen=True)
class ScaleResult:
    factors: dict[str, float]  # group -> factor applied
    standard_errors: dict[str, float]  # group -> standard error of its factor
    segment_factors: dict[str, float]  # segment -> factor (scaled segments only)
    measurements: tuple[MeasurementResult, ...]
    not_scaled: dict[str, str]  # group -> why it was left at 1
    skipped_measurements: tuple[tuple[str, str], ...]  # a cluster not seen in full
    groups: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # group -> its segments

    def to_dict(self) -> dict[str, Any]:
        return {
            "factors": {g: round(f, 4) for g, f in self.factors.items()},
            "groups": {g: list(s) for g, s in self.groups.items()},
            "standard_errors": {g: round(e, 4) for g, e in self.standard_errors.items()},
            "segment_factors": {s: round(f, 4) for s, f in self.segment_factors.items()},
            "not_scaled": dict(self.not_scaled),
            "measurements": [{"pair": list(m.pair), "static_m": round(m.static_m, 4), "generic_m": round(m.generic_m, 4),
                              "scaled_m": round(m.scaled_m, 4)} for m in self.measurements],
            "skipped_measurements": [list(p) for p in self.skipped_measurements],
        }


@dataclass(frozen=True)
class _Solution:
    factors: np.ndarray  # (G,)
    standard_errors: np.ndarray  # (G,), inf where the active factors are not separable
    measured: np.ndarray  # (G,) bool: some measurement depends on the factor


def solve_factors(model: AffineCentroids, pairs: Sequence[tuple[str, str]], measured: np.ndarray,
                  weights: np.ndarray, active: np.ndarray) -> _Solution:
    """Weighted Gauss-Newton for the active factors (the others stay 1)."""
    x = np.ones(active.size)
    sqrt_w = np.sqrt(weights)[:, None]
    jac = np.zeros((len(pairs), active.size))
    for _ in range(_GN_ITERATIONS):
        points = model.at(x)
        residual = np.array([distance(points, p) for p in pairs]) - measured
        jac = np.array([_gradient(points, model.slopes, p) for p in pairs]).reshape(len(pairs), active.size)
        step = np.zeros(active.size)
        if active.any():
            step[active] = np.linalg.lstsq(sqrt_w * jac[:, active], -sqrt_w[:, 0] * residual, rcond=None)[0]
        x += step
        if np.abs(step).max(initial=0.0) < _GN_TOLERANCE:
            break
    errors = np.full(active.size, np.inf)
    normal = (jac[:, active] * weights[:, None]).T @ jac[:, active]
    if active.any() and np.linalg.matrix_rank(normal) == active.sum():
        errors[active] = np.sqrt(np.diag(np.linalg.inv(normal)))
    return _Solution(x, errors, np.abs(jac).max(axis=0, initial=0.0) > 1e-9)


def estimate_scale(subject: Subject, protocol: MarkerProtocol, settings: ScalingSettings,
                   centroids: Mapping[str, np.ndarray]) -> ScaleResult:
    """Group factors from static centroids (segment -> world (3,)); see the module docstring."""
    names = list(settings.groups)
    wanted = sorted({s for p in settings.measurements for s in p if s != FLOOR})
    missing = [s for s in wanted if s not in protocol.clusters]
    if missing:
        raise ScalingError("scaling measurements", f"clusters not in the marker protocol: {', '.join(missing)}")
    pairs = [p for p in settings.measurements if all(s == FLOOR or s in centroids for s in p)]
    skipped = tuple(p for p in settings.measurements if p not in pairs)
    seen = sorted({s for p in pairs for s in p if s != FLOOR})
    model = affine_centroids(subject, protocol, settings.groups, seen)
    measured = np.array([distance(centroids, p) for p in pairs])
    sigma2 = protocol.centroid_tolerance_m ** 2
    weights = np.array([1.0 / sigma2 if p[0] == FLOOR else 0.5 / sigma2 for p in pairs])
    solution, reasons = _solve_well_posed(model, pairs, measured, weights, names, settings.max_standard_error)
    applied = {g: float(solution.factors[k]) for k, g in enumerate(names) if g not in reasons}
    generic, scaled = model.at(np.ones(len(names))), model.at(np.array([applied.get(g, 1.0) for g in names]))
    return ScaleResult(
        factors=applied,
        standard_errors={g: float(e) for g, e in zip(names, solution.standard_errors) if np.isfinite(e)},
        segment_factors={s: f for g, f in applied.items() for s in settings.groups[g]},
        measurements=tuple(MeasurementResult(p, float(m), distance(generic, p), distance(scaled, p))
                           for p, m in zip(pairs, measured)),
        not_scaled=reasons,
        skipped_measurements=skipped,
        groups=dict(settings.groups),
    )


def _solve_well_posed(model: AffineCentroids, pairs, measured, weights, names: list[str], max_error: float
                      ) -> tuple[_Solution, dict[str, str]]:
    """Solve, dropping (one at a time, the worst first) factors that no measurement fixes,
    whose standard error is above `max_error`, or that fall outside SCALE_RANGE."""
    active = np.ones(len(names), dtype=bool)
    reasons: dict[str, str] = {}
    while True:
        solution = solve_factors(model, pairs, measured, weights, active) if pairs else \
            _Solution(np.ones(len(names)), np.full(len(names), np.inf), np.zeros(len(names), dtype=bool))
        worst = _worst(solution, active, max_error)
        if worst is None:
            return solution, reasons
        k, reason = worst
        active[k] = False
        reasons[names[k]] = reason


def _worst(solution: _Solution, active: np.ndarray, max_error: float) -> tuple[int, str] | None:
    idx = np.flatnonzero(active)
    if idx.size == 0:
        return None
    unmeasured = idx[~solution.measured[idx]]
    if unmeasured.size:
        return int(unmeasured[0]), "no measurement of a fully seen cluster depends on it"
    errors = solution.standard_errors[idx]
    if not np.isfinite(errors).all():
        return int(idx[~np.isfinite(errors)][0]), "the measurements do not separate it from the other factors"
    k = int(idx[np.argmax(errors)])
    if solution.standard_errors[k] > max_error:
        return k, f"standard error {solution.standard_errors[k]:.3f} > max_standard_error {max_error}"
    out = [int(i) for i in idx if not SCALE_RANGE[0] <= solution.factors[i] <= SCALE_RANGE[1]]
    if out:
        return out[0], f"factor {solution.factors[out[0]]:.3f} outside {SCALE_RANGE}: the trial disagrees with the protocol"
    return None


# ----------------------------------------------------------------------------- apply

@dataclass(frozen=True)
class ScaledHuman:
    human: HumanModel  # built with result.segment_factors
    result: ScaleResult


@dataclass(frozen=True)
class Scaler:
    """What FitSession needs to scale the model once it has the static trial."""

    subject: Subject
    protocol: MarkerProtocol
    settings: ScalingSettings

    def scale(self, labels: list[str], samples: np.ndarray,
              calibration: CalibrationSettings = CalibrationSettings()) -> ScaledHuman:
        """The scaled model from the static trial's samples (T, N, 3) of `labels`."""
        result = estimate_scale(self.subject, self.protocol, self.settings, static_centroids(labels, samples, calibration))
        return ScaledHuman(build_human(self.subject, result.segment_factors), result)


def scaler_for(subject: Subject, settings: ScalingSettings, enabled: bool | None = None) -> Scaler | None:
    """A Scaler when scaling is on (`enabled` overrides settings.enabled), else None."""
    on = settings.enabled if enabled is None else enabled
    return Scaler(subject, MarkerProtocol.load(), settings) if on else None
