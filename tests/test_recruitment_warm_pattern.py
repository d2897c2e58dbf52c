"""The recruitment's warm start from the previous frame's bound pattern (qp/dual_newton._start).

Consecutive quiet-sitting frames of the chair as the estimator builds them (legs on their small
feet, whose ~body-weight contact strengths make the previous multipliers a poor start): the
pattern warm start must land on the cold optimum, in fewer Newton steps than a cold start or the
multipliers alone; a wrong pattern must cost steps, never the answer. Iteration counts only:
no timing. Frames: the lab's subject S3, comfort height (nothing here is tuned to them)."""

import dataclasses

import numpy as np
import pytest

from exo_core.estimation.estimator import EstimatorSettings, FrameInput, InterfaceEstimator
from exo_core.estimation.recruitment import PATTERN_FREE_KINDS, BoundPattern, solve
from exo_core.models.human import build_human
from exo_core.subject import BUILTIN_SUBJECTS

SIDES = ("right", "left")
MAT_PERIOD_S = 1.0 / 60.0


@pytest.fixture(scope="module")
def lab():
    from exo_core.lab.chair import ChairSimulation, ChairTrialSpec
    from exo_core.lab.effects import Effects
    from exo_core.lab.settings import lab_settings

    subject = BUILTIN_SUBJECTS["S3"]
    sim = ChairSimulation(ChairTrialSpec("comfort", subject, Effects(), 3, 15.0), lab_settings(),
                          np.random.default_rng(1))
    times = 11.0 + MAT_PERIOD_S * np.arange(6)
    frames = sim.evaluate(times, keep_pressure=True)
    estimator = InterfaceEstimator(build_human(subject), EstimatorSettings.from_config(mode="predictive"))
    inputs = []
    for k in range(len(times)):
        zero = np.zeros(frames.traj.v.shape[1])
        frame = FrameInput(k, frames.traj.q[k], zero, zero, {s: frames.pads.pose(s, k) for s in SIDES},
                           {s: frames.fields[s].pressure[k] for s in SIDES}, dict(sim.plate_origins),
                           legs=sim.chair_state(frames.pads, k).legs)
        inputs.append(frame)
    problems = [estimator.problem(frame) for frame in inputs]
    assert all("chair_r" in p.spans and "chair_l" in p.spans for p in problems)  # the legs are modelled
    return estimator, inputs, problems


@pytest.fixture(scope="module")
def problems(lab):
    return lab[2]


def _same_optimum(result, reference, problem):
    assert result.status == reference.status == "optimal"
    assert result.objective == pytest.approx(reference.objective, rel=1e-8)
    np.testing.assert_allclose(result.forces, reference.forces, atol=1e-6 * np.max(problem.strength))


def test_pattern_warm_start_lands_on_the_cold_optimum_in_fewer_steps(problems):
    steps = {"pattern": 0, "multipliers": 0, "cold": 0}
    previous = solve(problems[0])
    for problem in problems[1:]:
        cold = solve(problem)
        warm = solve(problem, warm_start=previous)
        by_multipliers = solve(problem, warm_start=previous.multipliers)
        for result in (warm, by_multipliers):
            _same_optimum(result, cold, problem)
        steps["pattern"] += warm.iterations
        steps["multipliers"] += by_multipliers.iterations
        steps["cold"] += cold.iterations
        previous = warm
    assert steps["pattern"] < steps["cold"] and steps["pattern"] < steps["multipliers"], steps


def test_a_wrong_pattern_costs_steps_not_the_answer(problems):
    previous = solve(problems[0])
    values = previous.pattern.values
    for wrong in (np.ones_like(values), -np.ones_like(values)):  # all at a bound
        pattern = dataclasses.replace(previous.pattern, values=wrong)
        result = solve(problems[1], warm_start=dataclasses.replace(previous, pattern=pattern))
        _same_optimum(result, solve(problems[1]), problems[1])


def test_the_pattern_marks_the_bounds_the_solution_sits_on(problems):
    result = solve(problems[0])
    p = problems[0]
    values = result.pattern.values
    assert np.array_equal(values == -1, result.forces <= p.lower)
    assert np.array_equal(values == 1, result.forces >= p.upper)
    assert np.any(values == 0) and np.any(values == -1)  # free and unloaded actuators both
    start = result.pattern.on(p)  # read back on its own problem: the chair feet's columns free
    chair = np.zeros(values.shape, dtype=bool)
    for kind in PATTERN_FREE_KINDS:
        chair[p.spans[kind]] = True
    assert np.array_equal(start[~chair], values[~chair]) and not start[chair].any()


def test_the_chair_feet_left_free_cost_no_steps(problems):
    """The warm start leaves the chair feet's columns free (recruitment.PATTERN_FREE_KINDS: their
    bounds flip between frames, and a wrong bound on so strong an actuator throws the pattern
    step off); on consecutive frames that takes no more Newton steps than starting from their
    previous bounds, and lands on the same optimum."""
    steps = {"free": 0, "kept": 0}
    previous = solve(problems[0])
    for problem in problems[1:]:
        kept = dataclasses.replace(previous.pattern, spans={**previous.pattern.spans})  # same columns
        free = solve(problem, warm_start=previous)
        on = BoundPattern.on
        try:  # the previous bounds of the chair columns too, as the warm start was before
            BoundPattern.on = lambda self, pr: self.values if np.array_equal(self.ids, pr.ids) else None
            with_bounds = solve(problem, warm_start=dataclasses.replace(previous, pattern=kept))
        finally:
            BoundPattern.on = on
        _same_optimum(free, with_bounds, problem)
        steps["free"] += free.iterations
        steps["kept"] += with_bounds.iterations
        previous = free
    assert steps["free"] <= steps["kept"], steps


def test_a_frame_with_other_loaded_cells_gets_no_pattern(lab):
    """Four cells of the right pad unloaded in one frame, four others in the next: as many
    columns, but other actuators, so the pattern is not used (the multipliers carry over), and
    the answer is the cold one."""
    estimator, frames, _ = lab

    def unloaded(frame, cells):
        right = frame.pressure["right"].reshape(-1).copy()
        right[np.flatnonzero(right > 0)[cells]] = 0.0
        return estimator.problem(dataclasses.replace(frame, pressure={**frame.pressure, "right": right.reshape(40, 20)}))

    first, same, other = unloaded(frames[0], [0, 1, 2, 3]), unloaded(frames[1], [0, 1, 2, 3]), unloaded(frames[1], [4, 5, 6, 7])
    previous = solve(first)
    assert other.shape == same.shape == first.shape  # as many columns ...
    assert previous.pattern.on(same) is not None and previous.pattern.on(other) is None  # ... not the same ones
    _same_optimum(solve(other, warm_start=previous), solve(other), other)
