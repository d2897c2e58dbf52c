"""Seed 000 section 3 reproduced on the lab's three seat heights: one test per claim.

Input: the lab's quiet-sitting frame of each condition (exo_core.lab.chair at t = 12 s, the
middle of quiet sitting), i.e. its kinematics, pad poses, chair legs and mat pressure (the
estimator models each leg as a strut on a small foot, issue 10), with the estimator
swept over S0 and the three gradients of the paper, with the paper's cubic criterion and its
feet (AnyBody's GRF prediction, config/contact.yaml `seed000_feet`; studies/sweep.py).

Where the suite disagrees with the paper the test states the paper's claim and is marked
xfail(strict=True) with the reason: it documents the disagreement, and turns into a failure
the day the suite starts to agree (so the mark must then go).
"""

import functools

import numpy as np
import pytest

from exo_core.estimation.estimator import EstimatorSettings, FrameInput
from exo_core.studies.sweep import CONDITIONS, GRADIENTS, SWEEP_CRITERION, QuietFrame, curve, run_curve, vertex_index
from exo_core.subject import BUILTIN_SUBJECTS

S0 = (1.0, 2.0, 5.0, 10.0, 20.0, 35.0, 50.0, 75.0, 100.0, 150.0)
FLAT, STEEP = (1.0, 1.0), (0.8, 1.2)


@functools.lru_cache(maxsize=None)
def _lab_quiet_frame(condition: str) -> QuietFrame:
    from exo_core.lab.chair import ChairSimulation, ChairTrialSpec
    from exo_core.lab.effects import Effects
    from exo_core.lab.settings import lab_settings

    subject = BUILTIN_SUBJECTS["C1"]
    sim = ChairSimulation(ChairTrialSpec(condition, subject, Effects(), 7, 15.0), lab_settings(),
                          np.random.default_rng(0))
    frames = sim.evaluate(np.array([12.0]), keep_pressure=True)
    zero = np.zeros(frames.traj.v.shape[1])
    frame = FrameInput(0, frames.traj.q[0], zero, zero, {s: frames.pads.pose(s, 0) for s in ("right", "left")},
                       {s: frames.fields[s].pressure[0] for s in ("right", "left")},
                       legs=sim.chair_state(frames.pads, 0).legs)
    return QuietFrame(condition, subject, frame, float("nan"), float("nan"))


@pytest.fixture(scope="module")
def rows():
    settings = EstimatorSettings.from_config(criterion=SWEEP_CRITERION)
    out = []
    for condition in CONDITIONS:
        quiet = _lab_quiet_frame(condition)
        for gradient in GRADIENTS:
            result = run_curve(quiet, gradient, S0, settings)
            assert all(r.status == "optimal" for r in result.rows), [r.status for r in result.rows]
            out += result.rows
    return out


def _curves(rows):
    return [(c, g, curve(rows, c, g)) for c in CONDITIONS for g in GRADIENTS]


def _at(c, s0):
    return next(r for r in c if r.S0 == s0)


def test_support_rises_with_strength_up_to_the_vertex(rows):
    for condition, gradient, c in _curves(rows):
        k = vertex_index(c)
        support = [r.support_pct for r in c[: k + 1]]
        assert np.all(np.diff(support) > -0.5), (condition, gradient, support)
        assert support[-1] - support[0] > 15.0, (condition, gradient, support)  # the weak seat carries too little


def test_support_stops_rising_past_the_vertex(rows):
    """Seed 000 section 3.1: once the vertex is reached, more strength does not increase the
    support; section 3.2: past the optimal zone "the support received by the user reduced
    slightly". From four times the vertex strength up to 150 N the support never rises (by more
    than 0.1 % BW a step) and falls by less than 3 % BW (the pads fixed to the world, before
    issue 10, rose by 10-30 % BW there). The kneedle vertex sits on the grid point before the
    curve's round knee, so the plateau is taken from 4x its strength. Measured (seed 000's
    feet): falls of 0.9-2.3 % BW from 50 to 150 N."""
    for condition, gradient, c in _curves(rows):
        k = vertex_index(c)
        plateau = [r.support_pct for r in c if r.S0 >= 4.0 * c[k].S0]
        assert len(plateau) >= 3, (condition, gradient, c[k].S0)
        assert np.all(np.diff(plateau) < 0.1) and plateau[0] - plateau[-1] < 3.0, (condition, gradient, plateau)


def test_the_curves_keep_their_shape_across_heights_and_gradients(rows):
    """The shape of Fig. 3 for every seat height and gradient: a steep branch (the support rises
    while the CoP stays within 2 cm) up to the vertex, then a flat branch along the seat (the CoP
    moves by more than 3 cm, in the same direction everywhere, for at most a third of the
    support gain per cm)."""
    directions = set()
    for condition, gradient, c in _curves(rows):
        k = vertex_index(c)
        assert 0 < k < len(c) - 1, (condition, gradient, k)
        v, first, last = c[k], c[0], c[-1]
        cop_before = np.ptp([r.cop_from_front_m for r in c[: k + 1]])
        cop_after = last.cop_from_front_m - v.cop_from_front_m
        assert cop_before < 0.02 and abs(cop_after) > 0.015, (condition, gradient, cop_before, cop_after)
        slope_before = (v.support_pct - first.support_pct) / max(cop_before, 1e-3)
        slope_after = (last.support_pct - v.support_pct) / abs(cop_after)
        assert slope_after < slope_before / 3.0, (condition, gradient, slope_before, slope_after)
        directions.add(np.sign(cop_after))
    assert len(directions) == 1


def test_the_vertex_sits_at_a_similar_strength_across_heights_and_gradients(rows):
    vertices = [c[vertex_index(c)].S0 for _, _, c in _curves(rows)]
    assert max(vertices) / min(vertices) <= 5.0, vertices


def test_past_the_vertex_the_cop_moves_rearward(rows):
    for condition, gradient, c in _curves(rows):
        k = vertex_index(c)
        assert c[-1].cop_from_front_m > c[k].cop_from_front_m + 0.005, (condition, gradient)


def test_gradient_moves_the_cop_forward(rows):
    for condition in CONDITIONS:
        flat, steep = curve(rows, condition, FLAT), curve(rows, condition, STEEP)
        for a, b in zip(flat, steep):
            assert b.cop_from_front_m < a.cop_from_front_m, (condition, a.S0)  # nearer the front edge


def test_gradient_offset_is_less_than_one_centimetre_in_the_optimal_zone(rows):
    for condition in CONDITIONS:
        flat, steep = curve(rows, condition, FLAT), curve(rows, condition, STEEP)
        k = vertex_index(flat)
        offset = flat[k].cop_from_front_m - steep[k].cop_from_front_m
        assert 0.003 < offset < 0.010, (condition, offset)


def test_strong_contact_muscles_concentrate_pressure_above_the_discomfort_threshold(rows):
    """Seed 000 section 2.3 (Fig. 2): at S0 = 150 N the pressure in the small area of contact far
    exceeds the 2 N/cm2 discomfort threshold; at low strength the load is spread (pressure: each
    cell's normal load over its 0.51 x 0.51 cm2, seed 000 section 2.1). It needs feet that take
    shear cheaply, as seed 000's do (AnyBody's 25 x 200 N nodes): with the live estimator's
    15 x 0.1 BW soles the peak stays at 1.6-2.0 N/cm2 on the low and comfort seats."""
    for condition, gradient, c in _curves(rows):
        assert _at(c, 150.0).peak_pressure_pa > 20_000.0, (condition, gradient)
        assert _at(c, 5.0).peak_pressure_pa < 20_000.0, (condition, gradient)


@functools.lru_cache(maxsize=None)
def _left_map(condition: str, s0: float) -> np.ndarray:
    quiet = _lab_quiet_frame(condition)
    return run_curve(quiet, FLAT, (s0,), EstimatorSettings.from_config(criterion=SWEEP_CRITERION)).pressure_left[s0]


def _rear_share(image: np.ndarray) -> float:
    rows = image.sum(axis=1)
    return float(rows[:20].sum() / rows.sum())  # row 0 is the rear edge


@pytest.mark.parametrize("condition", CONDITIONS)
def test_strong_contact_muscles_move_the_load_to_the_rear(condition):
    """Seed 000 section 2.3: the solver finds exchanging the forces at the rear of the seat
    advantageous; at 150 N the rear half carries clearly more than at 5 N."""
    weak, strong = _rear_share(_left_map(condition, 5.0)), _rear_share(_left_map(condition, 150.0))
    assert strong > weak + 0.05 and strong > 0.6, (condition, weak, strong)


def test_at_150_N_the_high_pressure_sits_over_a_small_rear_area():
    """Where the pressure exceeds 2 N/cm2 at 150 N (the high seat, flat gradient), it covers a
    small area, all in the rear rows."""
    estimated, measured = _left_map("high", 150.0), _lab_quiet_frame("high").frame.pressure["left"]
    above = estimated > 20_000.0
    assert 0 < np.count_nonzero(above) < 0.25 * np.count_nonzero(measured)
    assert np.all(np.nonzero(above.any(axis=1))[0] < 10)  # the rear quarter


def test_knee_extension_moment_and_vastus_lateralis_fall_as_strength_grows(rows):
    for condition, gradient, c in _curves(rows):
        k = vertex_index(c)
        knee = [r.knee_moment_nm for r in c[: k + 1]]
        vl = [r.vastus_lateralis_act for r in c]
        assert np.all(np.diff(knee) < 0), (condition, gradient, knee)
        assert np.all(np.diff(vl[: k + 1]) < 0), (condition, gradient, vl)
        assert vl[-1] < 0.5 * vl[0] and knee[-1] < knee[0] - 20.0, (condition, gradient)


def test_ankle_plantarflexion_moment_rises_as_strength_grows(rows):
    """From the weakest seat up to the optimal zone (past it the suite's moment falls back
    slowly as the CoP drifts forward: reported, not asserted)."""
    for condition, gradient, c in _curves(rows):
        k = vertex_index(c)
        assert c[k].ankle_moment_nm > c[0].ankle_moment_nm + 5.0, (condition, gradient)


def test_gastrocnemius_activation_rises_as_strength_grows(rows):
    """Seed 000 section 3.2 (Fig. 4): "the activation of the gastrocnemius increased as the
    plantarflexion moment at the ankle increased due to the increase in the strength". Here it
    is off up to the vertex and switches on past it, where the CoP moves rearward and the knee
    demand turns to flexion (low seat, flat: 0 % at 10 N, 1.7 % at 20 N, 1.8 % at 150 N); it
    never falls from the weakest seat to the vertex, and the strongest seat's is clearly higher.
    With the live estimator's soles (15 x 0.1 BW) it stays at 0 everywhere: the hamstrings' knee
    flexion exceeds the net knee demand, so the vasti counteract it (docs/chair.md)."""
    for condition, gradient, c in _curves(rows):
        k = vertex_index(c)
        gas = [r.gastrocnemius_act for r in c]
        assert gas[k] >= gas[0] and gas[-1] > max(gas[: k + 1]) + 5e-3, (condition, gradient, gas)


def test_contact_muscle_peak_activation_falls_as_strength_grows(rows):
    for condition, gradient, c in _curves(rows):
        act = [r.contact_act_max for r in c]
        assert act[-1] < act[0] / 2.0, (condition, gradient, act)
        assert np.all(np.diff(act) < 1e-3), (condition, gradient, act)
        # Paper: 1.5 % at S0 = 5 N. Same order here.
        assert 0.003 < _at(c, 5.0).contact_act_max < 0.05
