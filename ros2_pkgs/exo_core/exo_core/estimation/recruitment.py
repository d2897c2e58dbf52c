"""Inverse-dynamics muscle recruitment (AnyBody style, seed 000 section 2.2).

Unknowns f: physiological muscles, contact muscles (seat-pad VFPs and soles) and weak signed
residual actuators at the pelvis. Equality C f = d, with d the generalized forces the motion
needs (M qdd + h - known external forces) and column i of C the generalized-force direction of
actuator i. Criterion sum_i |f_i / N_i|^p, p = 2 ("quadratic", a QP) or p = 3 ("cubic", by SQP
through the same QP), with 0 <= f_i <= N_i (residuals: |f_i| <= bound_factor N_i).

Back-ends: "fast" = dual semismooth Newton (exo_core.qp.dual_newton), the hot path;
"proxsuite", "clarabel", "osqp" = general QP solvers on the same QP (exo_core.qp.reference).
`solve` never raises on an infeasible d: the status says so, with the smallest reachable
equality residual.
"""

import bisect
import time
from dataclasses import dataclass, field
from typing import Iterator, Literal, Mapping, Sequence

import numpy as np

from exo_core import config
from exo_core.qp.diagonal_qp import DiagonalQP
from exo_core.qp.dual_newton import DualNewtonOptions, solve_dual_newton
from exo_core.qp.factored import FactoredMatrix, MatrixBlock, concatenate
from exo_core.qp.reference import REFERENCE_BACKENDS
from exo_core.qp.sqp import PolynomialCriterion, SQPOptions, solve_polynomial_sqp

Criterion = Literal["quadratic", "cubic"]
Backend = Literal["fast", "proxsuite", "clarabel", "osqp"]
CRITERION_POWER: dict[str, float] = {"quadratic": 2.0, "cubic": 3.0}


class ProblemBuildError(ValueError):
    """Pieces of a recruitment problem that do not fit together."""

    def __init__(self, piece: str, problem: str) -> None:
        super().__init__(f"recruitment problem, {piece}: {problem}")
        self.piece = piece
        self.problem = problem


class UnknownOptionError(ValueError):
    """A criterion or back-end name `solve` does not know."""

    def __init__(self, option: str, value: str, known: Sequence[str]) -> None:
        super().__init__(f"unknown recruitment {option} {value!r}; use one of {', '.join(known)}")
        self.option = option
        self.value = value


@dataclass(frozen=True)
class ColumnBlock:
    """Actuators of one kind: their columns of C, strengths and bounds."""

    kind: str  # "muscle", "seat_r", "seat_l", "sole_r", "sole_l", "residual", ...
    C: FactoredMatrix  # (nv, k)
    strength: np.ndarray  # (k,) N or N m, > 0
    lower: np.ndarray  # (k,)
    upper: np.ndarray  # (k,)
    labels: Sequence[str]  # a tuple, or a lazy sequence for the thousands of contact actuators
    # Increasing column identities within the kind, stable from frame to frame (contacts: 5 x
    # cell + edge; None: 0..k-1), so a warm start can follow columns when the loaded cells change.
    ids: np.ndarray | None = None


class ChainedLabels(Sequence[str]):
    """The blocks' label sequences end to end, read without copying.

    Why: a full-grid frame has ~8,000 contact actuators whose labels are only ever read for a
    few columns (the physiological muscles, a diagnostic); joining them all every frame cost
    more than the solve."""

    def __init__(self, parts: Sequence[Sequence[str]]) -> None:
        self._parts = tuple(parts)
        self._starts = list(np.cumsum([0] + [len(p) for p in self._parts[:-1]]).astype(int))
        self._length = sum(len(p) for p in self._parts)

    def __len__(self) -> int:
        return self._length

    def __getitem__(self, i):  # type: ignore[override]
        if isinstance(i, slice):
            return tuple(self[k] for k in range(*i.indices(self._length)))
        if i < 0:
            i += self._length
        if not 0 <= i < self._length:
            raise IndexError(i)
        part = bisect.bisect_right(self._starts, i) - 1
        return self._parts[part][i - self._starts[part]]

    def __iter__(self) -> Iterator[str]:
        for part in self._parts:
            yield from part


def dense_columns(kind: str, C: np.ndarray, strength: np.ndarray, labels: Sequence[str],
                  lower: np.ndarray | None = None, upper: np.ndarray | None = None) -> ColumnBlock:
    """A block from a plain (nv, k) matrix; bounds default to 0 <= f <= strength."""
    C = np.asarray(C, dtype=float)
    strength = np.asarray(strength, dtype=float)
    return ColumnBlock(
        kind=kind,
        C=FactoredMatrix(C.shape[0], (MatrixBlock(None, C),)),
        strength=strength,
        lower=np.zeros_like(strength) if lower is None else np.asarray(lower, dtype=float),
        upper=strength.copy() if upper is None else np.asarray(upper, dtype=float),
        labels=tuple(labels),
    )


@dataclass(frozen=True)
class RecruitmentProblem:
    C: FactoredMatrix  # (m, n)
    d: np.ndarray  # (m,)
    strength: np.ndarray  # (n,)
    lower: np.ndarray
    upper: np.ndarray
    labels: Sequence[str]  # (n,) actuator names (ChainedLabels: read lazily)
    spans: Mapping[str, slice]  # kind -> its columns (blocks of one kind must be adjacent)
    ids: np.ndarray | None = None  # (n,) each column's identity within its kind (ColumnBlock.ids)

    @property
    def shape(self) -> tuple[int, int]:
        return self.C.shape


def build_problem(d: np.ndarray, blocks: Sequence[ColumnBlock]) -> RecruitmentProblem:
    d = np.asarray(d, dtype=float)
    for b in blocks:
        k = b.C.shape[1]
        if b.C.n_rows != d.shape[0]:
            raise ProblemBuildError(b.kind, f"C has {b.C.n_rows} rows, d has {d.shape[0]}")
        if not (b.strength.shape == b.lower.shape == b.upper.shape == (k,)) or len(b.labels) != k:
            raise ProblemBuildError(b.kind, f"strength/bounds/labels do not match its {k} columns")
        if not np.all(b.strength > 0):
            raise ProblemBuildError(b.kind, "strengths must be > 0 (drop inactive actuators instead)")
    spans: dict[str, slice] = {}
    start = 0
    for b in blocks:
        stop = start + b.C.shape[1]
        if b.kind in spans and spans[b.kind].stop != start:
            raise ProblemBuildError(b.kind, "blocks of one kind must be adjacent")
        spans[b.kind] = slice(spans[b.kind].start if b.kind in spans else start, stop)
        start = stop
    return RecruitmentProblem(
        C=concatenate([b.C for b in blocks]),
        d=d,
        strength=np.concatenate([b.strength for b in blocks]),
        lower=np.concatenate([b.lower for b in blocks]),
        upper=np.concatenate([b.upper for b in blocks]),
        labels=ChainedLabels([b.labels for b in blocks]),
        spans=spans,
        ids=_column_ids(blocks, spans),
    )


def _column_ids(blocks: Sequence[ColumnBlock], spans: Mapping[str, slice]) -> np.ndarray:
    """Each column's identity within its kind: the blocks' ids, or the position in the kind."""
    parts, seen = [], {}
    for b in blocks:
        k = b.C.shape[1]
        start = seen.get(b.kind, 0)
        parts.append(np.arange(start, start + k) if b.ids is None else np.asarray(b.ids))
        seen[b.kind] = start + k
    return np.concatenate(parts) if parts else np.zeros(0, dtype=int)


@dataclass(frozen=True)
class ResidualSettings:
    """Weak pelvis residual actuators; the defaults are config/recruitment.yaml's."""

    force_strength: float = 5.0  # N, the project brief's value (no literature number)
    moment_strength: float = 2.0  # N m, the project brief's value
    bound_factor: float = 1e4  # |f| <= this x strength: finite boxes, residuals effectively free


RESIDUAL_LABELS = ("residual_fx", "residual_fy", "residual_fz", "residual_mx", "residual_my", "residual_mz")


def residual_block(pelvis_jacobian: np.ndarray, settings: ResidualSettings = ResidualSettings()) -> ColumnBlock:
    """Signed pelvis force (3) and moment (3) actuators.

    pelvis_jacobian: (6, nv) [linear; angular] Jacobian of the pelvis frame, world-aligned axes
    (pinocchio LOCAL_WORLD_ALIGNED), so column k = J^T e_k is a unit force / moment at the pelvis.
    """
    J = np.asarray(pelvis_jacobian, dtype=float)
    if J.ndim != 2 or J.shape[0] != 6:
        raise ProblemBuildError("residual", f"pelvis Jacobian must be (6, nv), got {J.shape}")
    strength = np.array([settings.force_strength] * 3 + [settings.moment_strength] * 3)
    bound = settings.bound_factor * strength
    return ColumnBlock("residual", FactoredMatrix(J.shape[1], (MatrixBlock(J.T, np.eye(6)),)),
                       strength, -bound, bound, RESIDUAL_LABELS)


@dataclass(frozen=True)
class SolverSettings:
    residuals: ResidualSettings = field(default_factory=ResidualSettings)
    dual_newton: DualNewtonOptions = field(default_factory=DualNewtonOptions)
    sqp: SQPOptions = field(default_factory=SQPOptions)
    criterion: Criterion = "cubic"
    backend: Backend = "fast"


def settings_from_mapping(data: Mapping) -> SolverSettings:
    return SolverSettings(
        residuals=ResidualSettings(**data.get("residuals", {})),
        dual_newton=DualNewtonOptions(**data.get("dual_newton", {})),
        sqp=SQPOptions(**data.get("sqp", {})),
        criterion=data.get("criterion", "cubic"),
        backend=data.get("backend", "fast"),
    )


def load_settings() -> SolverSettings:
    """From config/recruitment.yaml (exo_core.config finds and parses it)."""
    return settings_from_mapping(config.load("recruitment", required=("residuals",)))


@dataclass(frozen=True)
class RecruitmentResult:
    forces: np.ndarray  # (n,) N or N m, column order of the problem
    activations: np.ndarray  # forces / strength
    status: str  # "optimal" | "infeasible" | "max_iterations" | "solver_failed"
    iterations: int  # Newton / SQP steps (SQP: outer steps; inner in qp_iterations)
    solve_time_s: float
    residual_use: float  # max |activation| of the residual actuators (0 if none)
    objective: float  # sum |f/N|^p of the criterion solved
    multipliers: np.ndarray  # (m,) equality multipliers: the warm start of the next frame
    equality_residual: float  # max |C f - d|
    criterion: str = "quadratic"
    backend: str = "fast"
    qp_iterations: int = 0
    pattern: "BoundPattern | None" = None  # which bound each actuator ended on (the next frame's warm start)
    gram_seed: object | None = None  # the fast solver's grams (qp.factored.GramSeed), reused next frame


def _qp_solver(backend: str, settings: SolverSettings, pattern0: np.ndarray | None = None, seed=None):
    """qp, lam0 -> QPSolution; the fast path also starts from a bound pattern and grams."""
    if backend == "fast":
        return lambda qp, lam0: solve_dual_newton(qp, lam0, settings.dual_newton, pattern0, seed)
    if backend not in REFERENCE_BACKENDS:
        raise UnknownOptionError("backend", backend, ["fast", *REFERENCE_BACKENDS])
    reference = REFERENCE_BACKENDS[backend]
    return lambda qp, lam0: reference(qp)


def solve(
    problem: RecruitmentProblem,
    criterion: Criterion = "quadratic",
    backend: Backend = "fast",
    warm_start: RecruitmentResult | np.ndarray | None = None,
    settings: SolverSettings = SolverSettings(),
) -> RecruitmentResult:
    """Recruit the actuators of one frame. warm_start: the previous frame's result (or its
    multipliers). The multipliers always carry over (the actuator set may change); with the
    quadratic criterion on the fast path, so do the result's bound pattern, where its columns
    are this problem's (`BoundPattern.on`), and its grams (qp/dual_newton)."""
    if criterion not in CRITERION_POWER:
        raise UnknownOptionError("criterion", criterion, list(CRITERION_POWER))
    lam0 = warm_start.multipliers if isinstance(warm_start, RecruitmentResult) else warm_start
    # The bound pattern and grams of the previous frame: for the quadratic criterion only, whose
    # single QP is the kind they came from (the SQP's step QPs carry the multipliers on).
    warm = warm_start if isinstance(warm_start, RecruitmentResult) and criterion == "quadratic" else None
    pattern0 = None if warm is None or warm.pattern is None else warm.pattern.on(problem)
    qp_solver = _qp_solver(backend, settings, pattern0, None if warm is None else warm.gram_seed)
    if lam0 is not None and np.shape(lam0) != (problem.C.n_rows,):
        lam0 = None  # a different model: nothing to carry over
    crit = PolynomialCriterion(problem.strength, CRITERION_POWER[criterion])
    start = time.perf_counter()
    if criterion == "quadratic":
        sol = qp_solver(quadratic_qp(problem), lam0)
        outer, inner = sol.iterations, sol.iterations
    else:
        sol = solve_polynomial_sqp(crit, problem.C, problem.d, problem.lower, problem.upper,
                                   qp_solver, lam0, settings.sqp)
        outer, inner = sol.iterations, sol.qp_iterations
    elapsed = time.perf_counter() - start
    return _result(problem, crit, sol, outer, inner, elapsed, criterion, backend)


def quadratic_qp(problem: RecruitmentProblem) -> DiagonalQP:
    """sum (f/N)^2 as 1/2 f^T diag(2/N^2) f."""
    n = problem.C.shape[1]
    return DiagonalQP(2.0 / problem.strength**2, np.zeros(n), problem.C, problem.d,
                      problem.lower, problem.upper)


def _result(problem, crit, sol, outer, inner, elapsed, criterion, backend) -> RecruitmentResult:
    activations = sol.x / problem.strength
    residual = problem.spans.get("residual")
    use = float(np.max(np.abs(activations[residual]), initial=0.0)) if residual is not None else 0.0
    return RecruitmentResult(
        forces=sol.x,
        activations=activations,
        status=sol.status,
        iterations=outer,
        solve_time_s=elapsed,
        residual_use=use,
        objective=crit.value_at(activations),
        multipliers=sol.multipliers,
        equality_residual=sol.equality_residual,
        criterion=criterion,
        backend=backend,
        qp_iterations=inner,
        pattern=BoundPattern.of(problem, sol.x),
        gram_seed=getattr(sol, "seed", None),
    )


# Kinds whose columns a warm start leaves free whatever bound they ended on: the chair feet.
# Their bounds flip from frame to frame (the foot's load moves between its nodes and pyramid
# edges: 5-10 of a foot's 20 columns a frame on the demo recording), and a wrong bound on an
# actuator that strong (about body weight per node) throws the pattern step so far that its
# residual exceeds a cold start's and the step is discarded. Measured on the demo recording's
# 640 full-grid frames (in-process, alternating): pattern steps discarded 223 -> 27, Newton steps
# 4.70 -> 4.56 a frame, solve CPU -2 to -4 %.
PATTERN_FREE_KINDS = ("chair_r", "chair_l")


@dataclass(frozen=True)
class BoundPattern:
    """Where a solution sits: -1 at the lower bound, +1 at the upper, 0 free, per column, with
    the columns' kinds and identities (a next frame with other loaded cells may have as many
    columns, but not the same ones)."""

    values: np.ndarray  # (n,) int8
    spans: Mapping[str, slice]
    ids: np.ndarray | None

    @staticmethod
    def of(problem: RecruitmentProblem, x: np.ndarray) -> "BoundPattern":
        """+1 where x >= upper (a fixed coordinate, lower == upper, included), else -1 where
        x <= lower, else 0; from the comparisons' int8 views (masked assignment into an int8
        array cost several times as much, once per frame)."""
        upper = x >= problem.upper
        lower = (x <= problem.lower) & ~upper
        return BoundPattern(upper.view(np.int8) - lower.view(np.int8), problem.spans, problem.ids)

    def on(self, problem: RecruitmentProblem) -> np.ndarray | None:
        """The pattern as a start for `problem` (PATTERN_FREE_KINDS' columns free): only if its
        columns are the same actuators (kinds and identities). Why not mapped onto changed columns: when the loaded cells change
        (sitting down, standing up) the old pattern proved a worse start than the multipliers
        (measured on the demo recording's 192 such frames: 4.5 Newton steps a frame against 3.0)."""
        if self.ids is None or problem.ids is None or self.spans != problem.spans:
            return None
        if not np.array_equal(self.ids, problem.ids):
            return None
        free = [problem.spans[k] for k in PATTERN_FREE_KINDS if k in problem.spans]
        if not free:
            return self.values
        values = self.values.copy()
        for span in free:
            values[span] = 0
        return values
