"""`exo bench qp`: the recruitment solver's speed and accuracy on a sequence of frames.

The hot path runs every frame in order, warm-started from the previous frame as the live
estimator does (the first frame starts cold, as a live run does; a separate cold pass over
all frames is reported too); the references run on a subset of frames in
the same process: Clarabel (accuracy reference: objective and forces), OSQP, and ProxSuite on
the full problem in two formulations: naive (the QP as given to its dense back-end with
diagonal Hessian and native box constraints, default settings) and scaled (variables
x sqrt(h), identity Hessian, tight tolerances), its best formulation found (see qp/reference). Frames come from `bench_frames`, the one function to
switch to the demo recording once it exists.
"""

import os
import time
from dataclasses import asdict, dataclass
from typing import Callable, Sequence

import numpy as np

from exo_core.qp.blas import limit_blas_threads
from exo_core.qp.diagonal_qp import DiagonalQP, QPSolution
from exo_core.qp.reference import solve_proxsuite_dense, solve_qpsolvers
from exo_core.qp.synthetic_chair import synthetic_chair_frames
from exo_core.recruitment import RecruitmentProblem, quadratic_qp, solve


OSQP_SPEED_SETTINGS = {"eps_abs": 1e-5, "eps_rel": 1e-5, "polishing": True, "max_iter": 100000}


def bench_frames(n_frames: int) -> list[RecruitmentProblem]:
    """Frames of the benchmark: synthetic chair frames until the demo recording exists."""
    return synthetic_chair_frames(n_frames)


@dataclass(frozen=True)
class ReferenceRun:
    name: str
    median_ms: float
    frames: int
    max_rel_objective_error: float  # vs Clarabel, on the same frames
    status: str  # worst status seen


@dataclass(frozen=True)
class QPBenchReport:
    frames: int
    n_variables: int  # of the first frame
    n_rows: int
    median_ms: float  # fast back-end, warm-started frame to frame, quadratic criterion (wall)
    p99_ms: float
    max_ms: float
    median_cpu_ms: float  # the same solves in thread CPU time: what other processes' load on
    p99_cpu_ms: float  # the shared cores cannot inflate
    load_average: float  # 1-minute load average at the start (2 cores)
    cold_median_ms: float  # same frames, no warm start
    median_iterations: float
    max_rel_objective_error: float  # fast vs Clarabel on the reference frames
    max_force_error_per_strength: float  # max |f - f_clarabel| / N
    cubic_median_ms: float  # polynomial criterion p = 3 by SQP, warm-started
    clarabel_ms: float
    osqp_ms: float
    naive_proxsuite_ms: float | None  # ProxSuite, QP as given, defaults; None if not run
    proxsuite_scaled_ms: float | None  # ProxSuite, scaled variables, tight tolerances
    references: tuple[ReferenceRun, ...]
    fast_status: str = "optimal"  # worst status of the fast path's solves (warm, cold, cubic)

    def to_dict(self) -> dict:
        """Plain JSON-ready mapping; a non-finite figure (a failed reference) becomes None."""
        return _finite_or_none(asdict(self))


def _finite_or_none(value):
    if isinstance(value, dict):
        return {k: _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite_or_none(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def _timed(run: Callable[[], object]) -> tuple[object, float]:
    start = time.perf_counter()
    out = run()
    return out, 1e3 * (time.perf_counter() - start)


def _rel(value: float, reference: float) -> float:
    return abs(value - reference) / max(abs(reference), 1e-300)


def _reference(name: str, solver: Callable[[DiagonalQP], QPSolution], qps: Sequence[DiagonalQP],
               clarabel_objectives: Sequence[float]) -> ReferenceRun:
    times, errors, statuses = [], [], []
    for qp, ref in zip(qps, clarabel_objectives):
        sol, ms = _timed(lambda: solver(qp))
        times.append(ms)
        statuses.append(sol.status)
        errors.append(_rel(qp.objective(sol.x), ref) if sol.status == "optimal" else float("inf"))
    worst = next((s for s in statuses if s != "optimal"), "optimal")
    return ReferenceRun(name, float(np.median(times)), len(qps), float(max(errors)), worst)


def bench_qp(frames: Sequence[RecruitmentProblem], reference_frames: int = 5, proxsuite_frames: int = 1,
             osqp_settings: dict | None = None) -> QPBenchReport:
    """Time the fast path on every frame; check it against Clarabel on `reference_frames`
    frames spread over the sequence; time OSQP there and ProxSuite on the first
    `proxsuite_frames` of them (about a minute per full frame for the naive formulation).
    BLAS runs single-threaded, as in the estimator process (see qp/blas)."""
    limit_blas_threads(1)
    load = os.getloadavg()[0]
    warm, cpu_ms, prev = [], [], None
    for problem in frames:
        start = time.thread_time()
        prev = solve(problem, "quadratic", "fast", warm_start=prev)
        cpu_ms.append(1e3 * (time.thread_time() - start))
        warm.append(prev)
    cold = [solve(p, "quadratic", "fast") for p in frames]
    cubic, prev = [], None
    for problem in frames:
        prev = solve(problem, "cubic", "fast", warm_start=prev)
        cubic.append(prev)
    picks = np.unique(np.linspace(0, len(frames) - 1, min(reference_frames, len(frames))).astype(int))
    qps = [quadratic_qp(frames[i]) for i in picks]
    clarabel = [_timed(lambda: solve_qpsolvers(qp, "clarabel")) for qp in qps]
    ref_obj = [qp.objective(sol.x) for qp, (sol, _) in zip(qps, clarabel)]
    obj_err = max(_rel(warm[i].objective, r) for i, r in zip(picks, ref_obj))
    force_err = max(float(np.max(np.abs(warm[i].forces - sol.x) / frames[i].strength))
                    for i, (sol, _) in zip(picks, clarabel))
    # OSQP at loose tolerances (1e-5) with polishing: how it would be used for speed.
    osqp_solver = lambda qp: solve_qpsolvers(qp, "osqp", osqp_settings or OSQP_SPEED_SETTINGS)
    references = (
        ReferenceRun("clarabel", float(np.median([ms for _, ms in clarabel])), len(qps), 0.0,
                     next((s.status for s, _ in clarabel if s.status != "optimal"), "optimal")),
        _reference("osqp", osqp_solver, qps, ref_obj),
    )
    if proxsuite_frames > 0:
        naive = lambda qp: solve_proxsuite_dense(qp, scale=False, tolerances=False)
        references += (
            _reference("proxsuite_naive", naive, qps[:proxsuite_frames], ref_obj),
            _reference("proxsuite_scaled", solve_proxsuite_dense, qps[:proxsuite_frames], ref_obj),
        )
    warm_ms = np.array([1e3 * r.solve_time_s for r in warm])
    return QPBenchReport(
        frames=len(frames),
        n_variables=frames[0].shape[1],
        n_rows=frames[0].shape[0],
        median_ms=float(np.median(warm_ms)),
        p99_ms=float(np.percentile(warm_ms, 99)),
        max_ms=float(warm_ms.max()),
        median_cpu_ms=float(np.median(cpu_ms)),
        p99_cpu_ms=float(np.percentile(cpu_ms, 99)),
        load_average=float(load),
        cold_median_ms=float(np.median([1e3 * r.solve_time_s for r in cold])),
        median_iterations=float(np.median([r.iterations for r in warm])),
        max_rel_objective_error=float(obj_err),
        max_force_error_per_strength=force_err,
        cubic_median_ms=float(np.median([1e3 * r.solve_time_s for r in cubic])),
        clarabel_ms=references[0].median_ms,
        osqp_ms=references[1].median_ms,
        naive_proxsuite_ms=references[2].median_ms if proxsuite_frames > 0 else None,
        proxsuite_scaled_ms=references[3].median_ms if proxsuite_frames > 0 else None,
        references=references,
        fast_status=next((r.status for r in (*warm, *cold, *cubic) if r.status != "optimal"), "optimal"),
    )
