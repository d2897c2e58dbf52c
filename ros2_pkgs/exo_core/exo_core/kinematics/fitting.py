"""Kinematic fitting, seed 001 section 3.1.1 eq. (1), by Levenberg-Marquardt.

    min_q  sum_i a_i ||m_i^V(q) - m_i^C||^2  +  sum_i b_i ||log3(R_i^V(q)^T R_i^C)||^2

m^V are the model's (virtual) markers, m^C the measured ones; R^V is the orientation of a
segment's cluster frame on the model, R^C that of the measured cluster (calibration.py builds
both the same way from three markers). The angle-axis term uses pinocchio's log3 convention.

One evaluation of the residuals and their Jacobian costs one `pin.computeJointJacobians`
(it runs the forward kinematics too) and one read of each used joint's placement; everything
else is vectorised numpy. Markers are attached to joints (their segment frame's parent), so
the WORLD joint Jacobian `data.J` gives every marker's Jacobian as
J_i = (J_v + J_w x p_i) restricted to the joints that support the marker's joint.

Orientation residual r = log3(E), E = R_V^T R_C. A world angular velocity w of the segment
changes E to E exp(-[R_C^T w]) to first order, so dr/dq = -Jlog3(E) R_C^T J_w. The solver
uses Jlog3 ~ I (a Gauss-Newton approximation): since Jlog3(r)^T r = r exactly (its skew terms
annihilate r), the gradient J^T r, hence the minimum found, is the same as with the exact
Jacobian; only the curvature estimate differs, by O(|r|) near the fit.

Per frame: labels outside the layout are reported as unknown and ignored; a marker that is
missing or NaN is skipped; a cluster's orientation term is used only when its three markers are
seen. A cluster whose markers fit the warm-start prediction much better after exchanging two
(or rotating all three) of them is repaired and reported as swapped.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace
from typing import Any, Iterable, Mapping

import numpy as np
import pinocchio as pin

from exo_core.kinematics.calibration import SKEW_MAP, MarkerLayout, cluster_frames

_PERMUTATIONS = np.array(list(itertools.permutations(range(3))))  # identity first


class FittingError(ValueError):
    """The fitter cannot be set up or cannot fit a frame; says what and why."""

    def __init__(self, what: str, problem: str) -> None:
        super().__init__(f"{what}: {problem}")
        self.what = what
        self.problem = problem


@dataclass(frozen=True)
class SolverSettings:
    max_iterations: int = 3  # trials per frame with a warm start (rejected ones included)
    accepted_steps: int = 1  # a warm-started frame stops after this many accepted steps
    cold_max_iterations: int = 60  # from neutral, or after tracking was lost
    lambda_initial: float = 1e-4  # LM damping, relative to diag(J^T J)
    lambda_up: float = 10.0
    lambda_down: float = 0.3
    regularisation: float = 1e-8  # absolute damping: unobserved DoFs stay where they were
    step_tolerance: float = 5e-4  # max |dq| (rad, m) below which the fit has converged
    cost_tolerance: float = 1e-6  # relative cost decrease below which it has converged


@dataclass(frozen=True)
class SwapSettings:
    min_error_m: float = 0.015  # a cluster fitting worse than this at prediction is checked
    improvement: float = 0.2  # a relabelling must bring the cluster's cost below this fraction
    outlier_m: float = 0.03  # a marker this far from the fitted model is left out and refitted without
    max_outliers: int = 4  # per frame: more than this and the frame is as it is


@dataclass(frozen=True)
class Weights:
    """a_i and b_i of eq. (1), per segment with a default."""

    position_default: float = 1.0  # 1/m^2
    orientation_default: float = 0.0  # 1/rad^2
    position: Mapping[str, float] = field(default_factory=dict)
    orientation: Mapping[str, float] = field(default_factory=dict)

    def a(self, segment: str) -> float:
        return float(self.position.get(segment, self.position_default))

    def b(self, segment: str) -> float:
        return float(self.orientation.get(segment, self.orientation_default))

    def without_orientation(self) -> "Weights":
        """b_i = 0: the OpenSim peer's problem (its IK has no orientation term)."""
        return Weights(self.position_default, 0.0, dict(self.position), {})


@dataclass(frozen=True)
class FitSettings:
    weights: Weights = Weights()
    solver: SolverSettings = SolverSettings()
    swap: SwapSettings = SwapSettings()

    @staticmethod
    def from_mapping(data: Mapping[str, Any]) -> "FitSettings":
        """From the `fitting:` part of config/fitting.yaml (see that file for the keys)."""
        w = data.get("weights", {})
        pos, ori = dict(w.get("position", {})), dict(w.get("orientation", {}))
        weights = Weights(
            float(pos.pop("default", 1.0)), float(ori.pop("default", 0.0)), pos, ori
        )
        return FitSettings(
            weights,
            SolverSettings(**data.get("solver", {})),
            SwapSettings(**data.get("swap", {})),
        )


@dataclass(frozen=True)
class FitResult:
    """One frame's fit. Arrays over the layout's markers are in layout order."""

    q: np.ndarray
    cost: float
    iterations: int
    converged: bool
    labels: tuple[str, ...]  # the layout's labels
    residuals_m: np.ndarray  # (N,) |m^V - m^C| per marker, NaN where not seen
    cluster_segments: tuple[str, ...]
    orientation_residuals_rad: np.ndarray  # (C,) |log3|, NaN where the term was not used
    virtual: np.ndarray  # (N, 3) model markers at q
    markers_used: int
    clusters_used: int
    unknown_labels: tuple[str, ...]
    swapped: tuple[tuple[str, str], ...]  # repaired labels: (label it arrived with, label it is)
    outliers: tuple[str, ...] = ()  # left out: this far from the model (a label from another cluster, a ghost)


def log3_batch(rotations: np.ndarray) -> np.ndarray:
    """Angle-axis vectors (K, 3) of rotation matrices (K, 3, 3) (pinocchio's log3, which is
    exact up to pi; a loop of its calls beats a vectorised numpy version at K ~ 15)."""
    return np.array([pin.log3(r) for r in rotations]).reshape(-1, 3)


@dataclass
class _Frame:
    """One frame's measurements in layout order, and the weights they give the residuals."""

    measured: np.ndarray  # (N, 3), NaN where not seen
    seen: np.ndarray  # (N,) bool
    cluster_use: np.ndarray  # (C,) bool: all three markers seen and b > 0
    cluster_rot: np.ndarray  # (C, 3, 3) measured cluster orientations (identity where unused)
    cluster_rot_t: np.ndarray  # (C, 3, 3) -R_C^T, the orientation Jacobian's left factor
    filled: np.ndarray  # (N, 3) measured with 0 where not seen
    w_pos: np.ndarray  # (N, 1) sqrt(a_i), 0 where not seen
    w_rows: np.ndarray  # (3N, 1) the same per residual row
    point_map: np.ndarray  # (3N, 6) [w_i I3, -w_i skew(p_i)]; the skew part is set per evaluation
    w_ori: np.ndarray  # (C, 1) sqrt(b_i), 0 where unused
    w_ori_jac: np.ndarray  # (C, 1, nv) sqrt(b_i) times the joint-support mask, 0 where unused


@dataclass
class _Evaluation:
    """Residuals of eq. (1) at q (cost, weighted stacks) and what their Jacobian needs."""

    q: np.ndarray
    cost: float
    res_p: np.ndarray  # (3N,) weighted position residuals
    cluster_rot: np.ndarray | None  # (C, 3, 3) model cluster orientations R_V (None: no term used)
    angles: np.ndarray  # (C,) |log3(R_V^T R_C)| (meaningless where the term is not used)
    virtual: np.ndarray  # (N, 3)
    jacobian: np.ndarray  # (6, nv) world joint Jacobian of the whole model at q (data.J)


class KinematicFitter:
    """Fits one model to marker frames; keeps the last solutions for the next warm start."""

    def __init__(
        self, model: pin.Model, layout: MarkerLayout, q_start: np.ndarray, settings: FitSettings = FitSettings()
    ) -> None:
        self.model = model
        self.layout = layout
        self.settings = settings
        self._data = model.createData()
        self._index = layout.index()
        self._labels_cache: tuple[tuple[str, ...], np.ndarray, np.ndarray, tuple[str, ...]] | None = None
        self._setup_markers()
        self._setup_limits()
        self.reset(q_start)

    # ---- set-up --------------------------------------------------------------------------
    def _setup_markers(self) -> None:
        model, layout = self.model, self.layout
        frame_ids = {}
        for segment in dict.fromkeys(layout.segments):
            if not model.existFrame(segment):
                raise FittingError("layout", f"segment {segment!r} is not a frame of the model")
            frame_ids[segment] = model.getFrameId(segment)
        joint_of = {s: model.frames[f].parentJoint for s, f in frame_ids.items()}
        placement = {s: model.frames[f].placement for s, f in frame_ids.items()}
        self._joints = sorted(set(joint_of.values()))
        slot = {j: k for k, j in enumerate(self._joints)}
        n = len(layout.labels)
        self._marker_slot = np.array([slot[joint_of[s]] for s in layout.segments], dtype=int)
        # Marker positions in their joint's frame: the frame placement is applied once, here.
        self._marker_local = np.array([placement[s].act(p) for s, p in zip(layout.segments, layout.local)]).reshape(-1, 3)
        self._marker_local_h = np.vstack([self._marker_local.T, np.ones((1, n))])
        self._marker_rows = 3 * self._marker_slot[:, None] + np.arange(3)[None, :]
        self._marker_cols = np.arange(n)[:, None]
        self._segment_rot = np.array([placement[s].rotation for s in layout.segments]).reshape(-1, 3, 3)
        masks = np.zeros((len(self._joints), model.nv))
        for j, k in slot.items():
            for sup in model.supports[j]:
                if sup > 0:
                    start, width = model.joints[sup].idx_v, model.joints[sup].nv
                    masks[k, start : start + width] = 1.0
        w = self.settings.weights
        self._sqrt_a = np.sqrt([w.a(s) for s in layout.segments]).reshape(-1, 1)
        # Rows 3i..3i+2 of the stacked position Jacobian belong to marker i; a marker moves
        # only with the joints that support its segment.
        self._pos_mask = np.repeat(masks[self._marker_slot], 3, axis=0)
        # [I3, -skew(p_i)] per marker maps the world joint Jacobian to the marker's Jacobian.
        self._eye_stack = np.tile(np.eye(3), (n, 1))
        clusters = layout.clusters
        self._cluster_segments = tuple(c.segment for c in clusters)
        self._cluster_markers = np.array([c.markers for c in clusters], dtype=int).reshape(-1, 3)
        self._cluster_slot = np.array([slot[joint_of[c.segment]] for c in clusters], dtype=int)
        self._cluster_offset = np.array(
            [placement[c.segment].rotation @ c.rotation_in_segment for c in clusters]
        ).reshape(-1, 3, 3)
        shape = np.array([_cluster_shape_factor(layout.local[list(c.markers)]) for c in clusters]).reshape(-1, 1)
        self._sqrt_b = np.sqrt([w.b(c.segment) for c in clusters]).reshape(-1, 1) * shape
        self._ori_jac_weight = (masks[self._cluster_slot] * self._sqrt_b)[:, None, :]
        self._no_angles = np.zeros(len(clusters))

    def _setup_limits(self) -> None:
        """Bounds on the configuration entries of bounded 1-DoF joints (free flyer excluded)."""
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        idx = [
            j.idx_q
            for j in self.model.joints[1:]
            if j.nq == 1 and j.nv == 1 and np.isfinite(lo[j.idx_q]) and np.isfinite(hi[j.idx_q])
            and hi[j.idx_q] > lo[j.idx_q] and abs(hi[j.idx_q]) < 1e10
        ]
        self._limit_idx = np.array(idx, dtype=int)
        self._lower = np.asarray(lo)[self._limit_idx]
        self._upper = np.asarray(hi)[self._limit_idx]

    # ---- public API ----------------------------------------------------------------------
    def fit(
        self, labels: list[str] | tuple[str, ...], positions: np.ndarray, cold_start: np.ndarray | None = None
    ) -> FitResult:
        """Fit one frame of markers (labels, (K, 3) world positions).

        Warm start: the last fit extrapolated at constant velocity (frames come at a steady
        rate, so this halves the distance the solver has to go). With `cold_start`: from that
        configuration, with the cold iteration budget and no swap check (no prediction).
        """
        if cold_start is not None:
            self.reset(cold_start)
        frame, unknown = self._frame(labels, positions)
        swapped = self._repair_swaps(frame)
        solver = self.settings.solver
        if cold_start is None:
            q, evaluation, n_iter, converged = self._solve(self._prediction(), frame, solver.max_iterations,
                                                           solver.accepted_steps)
        else:
            q, evaluation, n_iter, converged = self._solve(self.q, frame, solver.cold_max_iterations, None)
        outliers: list[int] = []
        if cold_start is None and self._worst_outlier(evaluation, frame) is not None:
            # far from a marker after the warm step: the track may have lost the body (a fast
            # move, a bad prediction) before any marker is to blame, so solve it out first
            q, evaluation, more, converged = self._solve(q, frame, solver.cold_max_iterations, None)
            n_iter += more
        while len(outliers) < self.settings.swap.max_outliers:
            worst = self._worst_outlier(evaluation, frame)
            if worst is None:
                break
            # the worst first: a marker from another cluster drags its neighbours' residuals up too
            outliers.append(worst)
            measured = frame.measured.copy()
            measured[worst] = np.nan
            frame = self._weighted(measured)
            q, evaluation, more, converged = self._solve(q, frame, solver.cold_max_iterations, None)
            n_iter += more
        # after a cold start the step from the start pose is no velocity: predict none from it
        self._previous, self.q = (self.q if cold_start is None else None), q
        self._virtual_last = evaluation.virtual
        result = self._result(q, evaluation, frame, n_iter, converged, unknown, swapped)
        return replace(result, outliers=tuple(self.layout.labels[k] for k in outliers)) if outliers else result

    def _worst_outlier(self, evaluation: "_Evaluation", frame: "_Frame") -> int | None:
        """The seen marker farthest from the model if it is beyond `swap.outlier_m`, else None."""
        distance = np.where(frame.seen, np.linalg.norm(evaluation.virtual - frame.filled, axis=1), 0.0)
        worst = int(np.argmax(distance)) if distance.size else 0
        return worst if distance.size and distance[worst] > self.settings.swap.outlier_m else None

    def known_count(self, labels: Iterable[str]) -> int:
        """How many of these labels are markers of this fitter's layout."""
        return sum(1 for label in labels if label in self._index)

    def reset(self, q: np.ndarray) -> None:
        """Forget the track: the next start is q, no velocity, no swap check until one fit."""
        self.q = np.asarray(q, dtype=float).copy()
        self._previous: np.ndarray | None = None
        self._virtual_last: np.ndarray | None = None

    def virtual_markers(self, q: np.ndarray) -> np.ndarray:
        """(N, 3) model markers at q, in layout order."""
        return self._markers_world(self._joint_placements(q, jacobians=False))

    def _prediction(self) -> np.ndarray:
        if self._previous is None:
            return self.q
        return self._project(pin.integrate(self.model, self.q, pin.difference(self.model, self._previous, self.q)))

    # ---- one frame's data ----------------------------------------------------------------
    def _frame(self, labels: list[str] | tuple[str, ...], positions: np.ndarray) -> tuple[_Frame, tuple[str, ...]]:
        labels = tuple(labels)
        positions = np.asarray(positions, dtype=float).reshape(-1, 3)
        if len(labels) != positions.shape[0]:
            raise FittingError("frame", f"{len(labels)} labels for {positions.shape[0]} positions")
        rows, cols, unknown = self._label_map(labels)
        measured = np.full((len(self.layout.labels), 3), np.nan)
        measured[cols] = positions[rows]
        return self._weighted(measured), unknown

    def _weighted(self, measured: np.ndarray) -> _Frame:
        seen = ~np.isnan(measured).any(axis=1)
        cm = self._cluster_markers
        use = seen[cm].all(axis=1) & (self._sqrt_b[:, 0] > 0) if cm.size else np.zeros(0, dtype=bool)
        w_pos = self._sqrt_a * seen[:, None]
        w_rows = np.repeat(w_pos, 3, axis=0)
        point_map = np.empty((w_rows.shape[0], 6))
        point_map[:, :3] = self._eye_stack * w_rows
        cluster_rot = self._cluster_rotations(measured, use)
        return _Frame(
            measured=measured,
            seen=seen,
            cluster_use=use,
            cluster_rot=cluster_rot,
            cluster_rot_t=-np.swapaxes(cluster_rot, 1, 2),
            filled=np.where(seen[:, None], measured, 0.0),
            w_pos=w_pos,
            w_rows=w_rows,
            point_map=point_map,
            w_ori=self._sqrt_b * use[:, None],
            w_ori_jac=self._ori_jac_weight * use[:, None, None],
        )

    def _label_map(self, labels: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
        """Rows of the message that are layout markers, their layout columns, unknown labels.
        Cached: a mocap system sends the same label list frame after frame."""
        if self._labels_cache is None or self._labels_cache[0] != labels:
            rows, cols, unknown = [], [], []
            for r, label in enumerate(labels):
                c = self._index.get(label)
                if c is None:
                    unknown.append(label)
                else:
                    rows.append(r)
                    cols.append(c)
            self._labels_cache = (labels, np.array(rows, dtype=int), np.array(cols, dtype=int), tuple(unknown))
        return self._labels_cache[1], self._labels_cache[2], self._labels_cache[3]

    def _cluster_rotations(self, measured: np.ndarray, use: np.ndarray) -> np.ndarray:
        cm = self._cluster_markers
        if not cm.size:
            return np.zeros((0, 3, 3))
        # A unit triangle stands in for clusters not seen, so no NaN enters cluster_frames.
        p = np.where(use[:, None, None], measured[cm], _UNIT_TRIANGLE)
        return cluster_frames(p[:, 0], p[:, 1], p[:, 2])

    def _repair_swaps(self, frame: _Frame) -> tuple[tuple[str, str], ...]:
        """Relabel clusters whose markers match the prediction far better permuted.

        Only clusters seen in full whose worst marker is off the prediction by more than
        `min_error_m` are checked (one distance per marker in the common case)."""
        if self._virtual_last is None or not frame.cluster_use.any():
            return ()
        settings = self.settings.swap
        off = np.sqrt(((frame.filled - self._virtual_last) ** 2).sum(axis=1))
        cm = self._cluster_markers
        suspect = frame.cluster_use & (off[cm].max(axis=1) > settings.min_error_m)
        if not suspect.any():
            return ()
        swapped = []
        labels = self.layout.labels
        for k in np.flatnonzero(suspect):
            markers = cm[k]
            meas, pred = frame.measured[markers], self._virtual_last[markers]
            costs = ((meas[_PERMUTATIONS] - pred[None]) ** 2).sum(axis=(1, 2))
            best = int(costs.argmin())
            if best == 0 or costs[best] >= settings.improvement * costs[0]:
                continue
            perm = _PERMUTATIONS[best]
            frame.measured[markers] = meas[perm]
            # Marker j now holds the position that arrived labelled as marker perm[j].
            swapped.extend((labels[markers[perm[j]]], labels[markers[j]]) for j in range(3) if perm[j] != j)
        if swapped:
            repaired = self._weighted(frame.measured)
            frame.__dict__.update(repaired.__dict__)
        return tuple(swapped)

    # ---- kinematics ----------------------------------------------------------------------
    def _joint_placements(self, q: np.ndarray, jacobians: bool) -> np.ndarray:
        """(J, 3, 4) [R | t] of the used joints at q."""
        if jacobians:
            pin.computeJointJacobians(self.model, self._data, q)  # runs the forward kinematics too
        else:
            pin.forwardKinematics(self.model, self._data, q)
        oMi = self._data.oMi
        return np.array([oMi[j].homogeneous[:3] for j in self._joints])

    def _markers_world(self, placements: np.ndarray) -> np.ndarray:
        # Every joint applied to every marker is one small matmul; picking each marker's own
        # joint out of it is one gather. Cheaper in numpy than gathering 3x3 blocks first.
        every = placements.reshape(-1, 4) @ self._marker_local_h  # (3J, N)
        return every[self._marker_rows, self._marker_cols]

    def _evaluate(self, q: np.ndarray, frame: _Frame) -> _Evaluation:
        """Weighted residuals of eq. (1) at q; keeps the joint Jacobian for `_linearise`.

        The orientation cost needs only each angle, |log3(E)| = arccos((tr E - 1) / 2) with
        tr(R_V^T R_C) the elementwise product sum; the angle-axis vectors are taken (log3)
        only where the Jacobian is reduced."""
        placements = self._joint_placements(q, jacobians=True)
        virtual = self._markers_world(placements)
        res_p = ((virtual - frame.filled) * frame.w_pos).ravel()
        cost = float(res_p @ res_p)
        rv, angles = None, self._no_angles
        if frame.cluster_use.any():
            rv = placements[self._cluster_slot, :, :3] @ self._cluster_offset
            cos = np.clip(0.5 * ((rv * frame.cluster_rot).sum(axis=(1, 2)) - 1.0), -1.0, 1.0)
            angles = np.arccos(cos)
            cost += float(((angles * frame.w_ori[:, 0]) ** 2).sum())
        return _Evaluation(q, cost, res_p, rv, angles, virtual, self._data.J.copy())

    def _jacobian(self, ev: _Evaluation, frame: _Frame) -> tuple[np.ndarray, np.ndarray]:
        """Weighted Jacobian (M, nv) of the stacked residuals (M,) at ev.q."""
        J = ev.jacobian  # (6, nv) WORLD: linear part is the velocity of the point at the origin
        frame.point_map[:, 3:] = -((ev.virtual * frame.w_pos) @ SKEW_MAP).reshape(-1, 3)
        jac = (frame.point_map @ J) * self._pos_mask
        if ev.cluster_rot is None:
            return jac, ev.res_p
        res_o = (self.orientation_residuals(ev, frame) * frame.w_ori).ravel()
        # Jlog3 ~ I, see the module doc: same gradient, same minimum.
        jac_o = ((frame.cluster_rot_t @ J[3:]) * frame.w_ori_jac).reshape(-1, self.model.nv)
        return np.vstack([jac, jac_o]), np.concatenate([ev.res_p, res_o])

    def orientation_residuals(self, ev: _Evaluation, frame: _Frame) -> np.ndarray:
        """(C, 3) log3(R_V^T R_C), unweighted; zero where the term is not used."""
        if ev.cluster_rot is None:
            return np.zeros((len(self._cluster_segments), 3))
        return log3_batch(np.swapaxes(ev.cluster_rot, 1, 2) @ frame.cluster_rot)

    def _linearise(self, ev: _Evaluation, frame: _Frame) -> tuple[np.ndarray, np.ndarray]:
        """J^T J and J^T r of the weighted residuals at ev.q (Gauss-Newton normal equations)."""
        jac, res = self._jacobian(ev, frame)
        return jac.T @ jac, jac.T @ res

    def _offset_jacobian(self, ev: _Evaluation, frame: _Frame, static_rot: np.ndarray) -> np.ndarray:
        """(M, 3) derivative of the stacked residuals by a world offset d of all markers at the
        static pose (local_i += R_seg_i(static)^T d); orientation rows are zero."""
        seg_rot = self.static_segment_rotations(ev.q)  # (N, 3, 3) world segment rotations at ev.q
        rows = (seg_rot @ np.swapaxes(static_rot, 1, 2) * frame.w_pos[:, :, None]).reshape(-1, 3)
        n_orientation = 0 if ev.cluster_rot is None else 3 * len(self._cluster_segments)
        return np.vstack([rows, np.zeros((n_orientation, 3))])

    def static_segment_rotations(self, q_static: np.ndarray) -> np.ndarray:
        """(N, 3, 3) world rotation of each marker's segment at q_static."""
        rot = self._joint_placements(q_static, jacobians=False)[:, :, :3]
        return rot[self._marker_slot] @ self._segment_rot

    def _project(self, q: np.ndarray) -> np.ndarray:
        if self._limit_idx.size:
            q[self._limit_idx] = np.clip(q[self._limit_idx], self._lower, self._upper)
        return q

    def _solve(
        self, q: np.ndarray, frame: _Frame, max_iterations: int, accepted_steps: int | None
    ) -> tuple[np.ndarray, _Evaluation, int, bool]:
        """Levenberg-Marquardt, each step projected onto the joint limits.

        A trial point costs one residual evaluation; the Jacobian is reduced only at accepted
        points from which another step is taken. Converged when a step is below
        `step_tolerance` in every coordinate or the cost stops falling; with a warm start the
        solver also stops after `accepted_steps` accepted steps (rejected trials, up to
        `max_iterations`, do not count)."""
        s = self.settings.solver
        current = self._evaluate(self._project(q.copy()), frame)
        jtj, grad = self._linearise(current, frame)
        lam = s.lambda_initial
        iterations = accepted = 0
        converged = False
        while iterations < max_iterations:
            iterations += 1
            damped = jtj.copy()
            damped.flat[:: self.model.nv + 1] *= 1.0 + lam
            damped.flat[:: self.model.nv + 1] += s.regularisation
            dq = np.linalg.solve(damped, -grad)
            small_step = float(np.abs(dq).max()) < s.step_tolerance
            trial = self._evaluate(self._project(pin.integrate(self.model, current.q, dq)), frame)
            if trial.cost < current.cost:
                gain = current.cost - trial.cost
                current = trial
                accepted += 1
                lam = max(lam * s.lambda_down, 1e-12)
                converged = small_step or gain <= s.cost_tolerance * current.cost
            else:
                lam *= s.lambda_up
                converged = small_step
            if converged or iterations == max_iterations or accepted == accepted_steps:
                break
            if current is trial:
                jtj, grad = self._linearise(current, frame)
        return current.q, current, iterations, converged

    def _result(
        self, q: np.ndarray, ev: _Evaluation, frame: _Frame, iterations: int, converged: bool,
        unknown: tuple[str, ...], swapped: tuple[tuple[str, str], ...],
    ) -> FitResult:
        residuals = np.sqrt(((ev.virtual - frame.measured) ** 2).sum(axis=1))  # NaN where unseen
        ori = np.where(frame.cluster_use, ev.angles, np.nan)
        return FitResult(
            q=q, cost=ev.cost, iterations=iterations, converged=converged,
            labels=self.layout.labels, residuals_m=residuals,
            cluster_segments=self._cluster_segments, orientation_residuals_rad=ori,
            virtual=ev.virtual, markers_used=int(frame.seen.sum()), clusters_used=int(frame.cluster_use.sum()),
            unknown_labels=unknown, swapped=swapped,
        )

    # ---- quality measures (Table 1 of seed 001) ------------------------------------------
    def cluster_errors(self, q: np.ndarray, labels: list[str], positions: np.ndarray,
                       left_out: Iterable[str] = ()) -> tuple[np.ndarray, np.ndarray]:
        """Per cluster at q: angle (rad) between the measured and the model's cluster frames,
        and the mean distance (m) of its three markers; NaN where not seen in full (markers
        `left_out` of the fit, its outliers, count as unseen)."""
        frame, _ = self._frame(labels, positions)
        dropped = [self._index[label] for label in left_out if label in self._index]
        if dropped:
            measured = frame.measured.copy()
            measured[dropped] = np.nan
            frame = self._weighted(measured)
        seen3 = frame.seen[self._cluster_markers].all(axis=1)
        placements = self._joint_placements(q, jacobians=False)
        rv = placements[self._cluster_slot, :, :3] @ self._cluster_offset
        rc = self._cluster_rotations(frame.measured, seen3)
        angle = np.sqrt((log3_batch(np.swapaxes(rv, 1, 2) @ rc) ** 2).sum(axis=1))
        dist = np.sqrt(((self._markers_world(placements) - frame.measured) ** 2).sum(axis=1))
        mean_dist = dist[self._cluster_markers].mean(axis=1)
        return np.where(seen3, angle, np.nan), np.where(seen3, mean_dist, np.nan)


# A cluster's orientation is as good as its triangle is wide: marker noise sigma on a triangle
# whose narrower in-plane extent is s gives ~sigma/s rad about its long axis. b_i is meant for a
# triangle at least this wide and is scaled by (s / CLUSTER_WIDTH_M)^2 below it (inverse
# variance), so a nearly collinear brace (one lab subject has a pelvis triangle 3 mm wide:
# ~20 deg of noise) cannot pull the fit about its long axis.
CLUSTER_WIDTH_M = 0.02


def _cluster_shape_factor(markers_local: np.ndarray) -> float:
    """sqrt of the orientation-weight factor: min(1, s / CLUSTER_WIDTH_M), s the second
    singular value of the centred triangle."""
    centred = np.asarray(markers_local, float) - np.mean(markers_local, axis=0)
    width = np.linalg.svd(centred, compute_uv=False)[1]
    return float(min(1.0, width / CLUSTER_WIDTH_M))


_UNIT_TRIANGLE = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


@dataclass(frozen=True)
class OffsetRefinement:
    """The common marker offset found from moving frames, and the layout it gives."""

    layout: MarkerLayout
    offset_m: np.ndarray  # (3,) world vector at the static pose added to every marker
    cost_before: float
    cost_after: float
    rounds: int
    frames: int


# A larger common offset is not a calibration error (that is a few cm, see
# calibration.estimate_base_pose) but a refinement running away along a direction the moving
# frames barely observe (sideways in a sagittal task): such steps are refused.
MAX_OFFSET_M = 0.1


def refine_common_offset(
    fitter: KinematicFitter,
    q_static: np.ndarray,
    frames: list[tuple[tuple[str, ...], np.ndarray]],
    q_start: list[np.ndarray],
    rounds: int = 8,
    damping: float = 1e-3,
    directions: np.ndarray | None = None,
    posture_damping: float = 1e-3,
) -> OffsetRefinement:
    """Estimate the one vector d the static trial cannot see (see calibration.estimate_base_pose).

    In the static trial every segment has its neutral orientation, so an error d in the
    assumed base position moves all markers' calibrated positions by the same world vector;
    once segments rotate against each other it no longer cancels. This solves eq. (1) over
    the given moving frames jointly for their postures and d (Gauss-Newton with the frames
    eliminated by a Schur complement, so the 3x3 system for d is all that couples them).
    Each round's step is Levenberg-Marquardt damped on d (`damping` relative to the Schur
    matrix's mean diagonal at the first round) and kept only if it lowers the total cost and
    keeps |d| <= MAX_OFFSET_M; a round that finds no such step ends the search, so the result
    is never worse than the static layout. The posture blocks are damped by `posture_damping`
    relative to their diagonal: a damped posture does not fully absorb the part of d a base
    translation cancels, which keeps d near the static layout along directions the frames
    barely see (sideways in a sagittal task), and reads as information on d of ~`posture_damping`
    of a full view of it. `directions` (3, m) orthonormal: d is sought along these only
    (`observed_directions`: directions the frames determine), the rest left as the static
    layout has it; there the damping has no weak direction to hold and only shrinks the
    estimate where the excursion is small (its signal ~ angle^2: 1e-3 at 0.03 rad), so the
    session passes 0 with them (docs/design.md, replay section).
    """
    static_rot = fitter.static_segment_rotations(q_static)
    weighted = [fitter._frame(labels, positions)[0] for labels, positions in frames]
    qs = [np.asarray(q, dtype=float).copy() for q in q_start]
    offset = np.zeros(3)
    work = fitter
    cost_before = cost = None
    mu = damping
    done = 0
    for done in range(1, rounds + 1):
        terms = [_offset_terms(work, q, frame, static_rot, posture_damping) for q, frame in zip(qs, weighted)]
        schur = sum(t.schur for t in terms)
        rhs = sum(t.gradient for t in terms)
        cost = sum(t.cost for t in terms)
        parts = [t.solution for t in terms]
        cost_before = cost if cost_before is None else cost_before
        accepted = _offset_step(fitter, static_rot, weighted, qs, parts, offset, schur, rhs, cost, mu, directions)
        if accepted is None:
            break
        step, qs, work, cost, mu = accepted
        offset = offset + step
        if np.abs(step).max() < 1e-5:
            break
    final = sum(work._evaluate(q, frame).cost for q, frame in zip(qs, weighted))
    return OffsetRefinement(work.layout, offset, float(cost_before), float(final), done, len(frames))


@dataclass(frozen=True)
class OffsetTerms:
    """One frame's share of the offset problem at its posture, the postures eliminated: the
    Schur matrix S_k (3x3), gradient g_k and c_k, the cost with the posture re-fitted (one
    Gauss-Newton step; for a small offset d it is ~ c_k + 2 g_k.d + d.S_k d), the frame's cost
    as it is, and the posture solve (nv, 4) the refinement's step reuses."""

    schur: np.ndarray
    gradient: np.ndarray
    refitted: float
    cost: float
    solution: np.ndarray


def _offset_terms(work: KinematicFitter, q: np.ndarray, frame: _Frame, static_rot: np.ndarray,
                  posture_damping: float = 0.0) -> OffsetTerms:
    ev = work._evaluate(q, frame)
    jac, res = work._jacobian(ev, frame)
    dmat = work._offset_jacobian(ev, frame, static_rot)
    a = jac.T @ jac
    a += np.diag(posture_damping * np.diag(a) + 1e-9)  # 1e-9: DoFs without markers
    sol = np.linalg.solve(a, np.column_stack([jac.T @ res, jac.T @ dmat]))
    b, grad = jac.T @ dmat, jac.T @ res
    return OffsetTerms(dmat.T @ dmat - b.T @ sol[:, 1:], dmat.T @ res - b.T @ sol[:, 0],
                       float(ev.cost - grad @ sol[:, 0]), float(ev.cost), sol)


def offset_terms(fitter: KinematicFitter, q_static: np.ndarray, labels: tuple[str, ...], positions: np.ndarray,
                 q: np.ndarray) -> OffsetTerms:
    """`_offset_terms` of one frame fitted at q with `fitter`'s layout (the static one), the
    posture free (eq. (1)): what the frame tells of d, for `observed_directions`."""
    return _offset_terms(fitter, q, fitter._frame(labels, positions)[0], fitter.static_segment_rotations(q_static))


def observed_directions(terms: list[OffsetTerms], damping: float = 1e-3) -> np.ndarray:
    """The directions (3, m), m = 0..3, in which these frames determine the common offset well
    enough that the refinement along them is sure to bring the layout nearer the truth than the
    static layout is, judged from the linearised problem (the refinement's first round) without
    assuming anything of the residuals' statistics:

    In each eigen-direction v of S = sum S_k (eigenvalue l) the estimate is p = -v.g / l (the
    directions decouple); its error is sum_k (D_k v).e_k / l, e_k what of frame k's residual no
    offset explains (soft tissue, noise, the fit's lag; after the postures: ~ c_k + 2 d.g_k +
    d.S_k d at the estimate d), and by Cauchy-Schwarz per frame |error| <= b = sum_k
    sqrt(v.S_k v) |e_k| / l however the e_k are correlated across frames (a skin artefact
    follows the posture: a white-noise sd shrinks as 1/sqrt(frames) and was optimistic by
    2-7x, docs/notes/s7-refit.md). The refined layout is then off by at most b along v and the
    static one by at least |p| - b: sure to help where |p| > 2 b. Directions with l below the
    refinement's own damping of d (`damping` x the mean eigenvalue) are not candidates. Clean
    markers pass at the first frames that turn a segment; braces on soft tissue may not before
    the excursion rule (fit_session) fires."""
    if not terms:
        return np.zeros((3, 0))
    schur = sum(t.schur for t in terms)
    lam, vec = np.linalg.eigh(0.5 * (schur + schur.T))
    moved = lam > damping * max(float(np.trace(schur)) / 3.0, 0.0)
    if not moved.any():
        return np.zeros((3, 0))
    v, lam = vec[:, moved], lam[moved]
    along = -(v.T @ sum(t.gradient for t in terms)) / lam
    offset = v @ along
    left = np.array([np.sqrt(max(t.refitted + 2.0 * offset @ t.gradient + offset @ t.schur @ offset, 0.0)) for t in terms])
    seen = np.array([np.sqrt(np.maximum(np.einsum("ij,ik,kj->j", v, t.schur, v), 0.0)) for t in terms])  # (K, m)
    bound = (seen * left[:, None]).sum(axis=0) / lam
    return v[:, np.abs(along) > 2.0 * bound]


def _offset_step(fitter, static_rot, weighted, qs, parts, offset, schur, rhs, cost, mu, directions=None,
                 tries: int = 4):
    """The damped offset step of one round that lowers the cost: (step, postures, fitter,
    cost, next damping), or None when converged or no such step was found. Damping is
    relative to the Schur matrix's mean diagonal. With `directions` (3, m) the step is the
    best one in their span."""
    scale = max(float(np.trace(schur)) / 3.0, 1e-12)
    basis = np.eye(3) if directions is None else np.asarray(directions, float)
    for _ in range(tries):
        step = basis @ np.linalg.solve(basis.T @ schur @ basis + mu * scale * np.eye(basis.shape[1]), -basis.T @ rhs)
        if np.abs(step).max() < 1e-5:  # converged: nothing left worth an evaluation of every frame
            return None
        if np.linalg.norm(offset + step) <= MAX_OFFSET_M:
            moved = [fitter._project(pin.integrate(fitter.model, q, -(sol[:, 0] + sol[:, 1:] @ step)))
                     for q, sol in zip(qs, parts)]
            work = _with_offset(fitter, static_rot, offset + step)
            trial = sum(work._evaluate(q, frame).cost for q, frame in zip(moved, weighted))
            if trial < cost:
                return step, moved, work, trial, max(mu * 0.3, 1e-6)
        mu *= 10.0
    return None


def _with_offset(fitter: KinematicFitter, static_rot: np.ndarray, offset: np.ndarray) -> KinematicFitter:
    """A fitter like `fitter` whose markers are moved by the world offset at the static pose."""
    layout = fitter.layout
    local = layout.local + (np.swapaxes(static_rot, 1, 2) @ offset)
    moved = MarkerLayout.from_known(dict(zip(layout.labels, local)))
    return KinematicFitter(fitter.model, moved, fitter.q, fitter.settings)
