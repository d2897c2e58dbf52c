"""The effect choice on synthetic relations (no lab): noise-only series give "none"; a constant
offset on the total force is a payload of offset/g kg; a mat ratio that grows with log loading
time is creep by the log-time law and one that grows linearly by the linear law; a plate loop
that opens along the upper half's axis is that plate; a capped shear ratio is friction."""

from __future__ import annotations

import numpy as np
import pytest

from exo_core.diagnosis.candidates import library
from exo_core.diagnosis.relations import GRAVITY, Relation
from exo_core.diagnosis.select import choose, score

RNG = np.random.default_rng(4)
T = np.linspace(5.0, 20.0, 900)


def _relations(total_offset=0.0, ratio=None, loop_offset=0.0, shear_cap=None):
    noise = {"vertical_total": 0.8, "mat_seat_ratio": 0.002, "loop": 2e-4, "seat_shear": 0.004}
    loading = T - 4.0
    rel = {
        "vertical_total": Relation("vertical_total", "plates", "N", T, total_offset + RNG.normal(0, noise["vertical_total"], T.size),
                                   noise["vertical_total"]),
        "mat_seat_ratio": Relation("mat_seat_ratio", "mats", "-", T,
                                   (np.ones_like(T) if ratio is None else ratio(loading)) + RNG.normal(0, noise["mat_seat_ratio"], T.size),
                                   noise["mat_seat_ratio"], extra={"loading_s": loading}),
    }
    axis = np.tile([0.8, 0.0, -0.6], (T.size, 1))
    other = np.tile([0.0, 0.0, -1.0], (T.size, 1))
    extra = {"x_seat": np.tile([1.0, 0, 0], (T.size, 1)), "x_upper": axis, "x_lower": other}
    for loop, sign in (("knee", 1.0), ("pad_joint", -1.0)):
        y = sign * loop_offset * axis + RNG.normal(0, noise["loop"], (T.size, 3))
        rel[f"plate_loop_r_{loop}"] = Relation(f"plate_loop_r_{loop}", "markers", "m", T, y, noise["loop"], extra=extra)
    rel["plate_loop_r_floor"] = Relation("plate_loop_r_floor", "markers", "m", T, RNG.normal(0, noise["loop"], T.size),
                                         noise["loop"], extra=extra)
    demand = 0.2 + 0.05 * np.sin(T)
    measured = demand if shear_cap is None else np.minimum(demand, shear_cap)
    rel["seat_shear"] = Relation("seat_shear", "exo plate", "-", T, measured - demand + RNG.normal(0, noise["seat_shear"], T.size),
                                 noise["seat_shear"], extra={"demand": demand})
    return rel


def _choose(rel):
    keep = {n: np.ones(len(r.t), bool) for n, r in rel.items()}
    scored = [s for s in (score(c, rel, keep) for c in library()) if s is not None]
    return choose(scored), scored


def test_noise_only_relations_give_none_and_every_candidate_says_why():
    chosen, scored = _choose(_relations())
    assert chosen is None
    assert all(s.reason for s in scored)
    friction = next(s for s in scored if s.candidate.name == "seat_friction")
    assert "does not bind" in friction.reason or "floor" in friction.reason


def test_a_constant_extra_load_is_a_payload_of_that_mass():
    chosen, _ = _choose(_relations(total_offset=4.0 * GRAVITY))
    assert chosen.candidate.name == "payload" and chosen.fitted.value == pytest.approx(4.0, rel=0.01)
    assert chosen.ci[0] < 4.0 < chosen.ci[1] or abs(chosen.fitted.value - 4.0) < 0.01


@pytest.mark.parametrize("law, ratio, value", [
    ("log-time", lambda t: 1.0 + 0.1 * np.log10(1.0 + t), 0.1),
    ("linear", lambda t: 1.0 + 0.2 * t / 60.0, 0.2),
])
def test_creep_is_named_with_the_law_the_data_follow(law, ratio, value):
    chosen, _ = _choose(_relations(ratio=ratio))
    assert chosen.candidate.name == "mat_creep" and chosen.candidate.law == law
    assert chosen.fitted.value == pytest.approx(value, rel=0.1)


def test_a_constant_mat_ratio_is_a_gain_not_creep():
    chosen, scored = _choose(_relations(ratio=lambda t: np.full_like(t, 1.2)))
    assert chosen.candidate.name == "mat_gain" and chosen.fitted.value == pytest.approx(1.2, rel=0.01)
    assert all(not s.beyond_floor for s in scored if s.candidate.name == "mat_creep")


def test_loops_opening_along_the_upper_half_name_the_upper_plate():
    chosen, _ = _choose(_relations(loop_offset=0.01))
    assert chosen.candidate.name == "marker_plate_offset" and chosen.candidate.qualifier == "exo_r_upper"
    assert chosen.fitted.value == pytest.approx(0.01, rel=0.05)


def test_a_capped_shear_ratio_is_seat_friction_at_the_cap():
    chosen, _ = _choose(_relations(shear_cap=0.17))
    assert chosen.candidate.name == "seat_friction" and chosen.fitted.value == pytest.approx(0.17, abs=0.01)


def _pad_relations(k=0.0, seated_step=0.0, noise=8e-4):
    """pad_along_thigh on both sides as relations.pad_along_thigh forms them: 2 s standing still
    (hip ~0) then 15 s seated (hip ~1.25 rad, swaying 0.03 rad), about the seated means.
    `k`: a drift with the hip (misalignment); `seated_step`: a pad that settles elsewhere once
    seated, whatever the hip does."""
    t = np.concatenate([np.arange(0.0, 2.0, 0.1), np.arange(5.0, 20.0, 0.1)])
    seated = t >= 5.0
    rel = {}
    for side in ("right", "left"):
        hip = np.where(seated, 1.25 + 0.03 * np.sin(2 * np.pi * 0.3 * t + RNG.uniform(0, 6)), RNG.normal(0, 0.01, t.size))
        along = 0.02 + k * hip + seated_step * seated + RNG.normal(0, noise, t.size)
        y = along - along[seated].mean()
        rel[f"pad_along_thigh_{side}"] = Relation(f"pad_along_thigh_{side}", "markers", "m", t, y, noise,
                                                  extra={"hip": hip - hip[seated].mean(), "free_offset": True,
                                                         "seated": seated})
    return rel


def test_a_pad_drifting_with_the_hip_across_the_sit_down_is_misalignment_and_its_residual_halves_held_out():
    chosen, _ = _choose(_pad_relations(k=0.03))
    assert chosen is not None and chosen.candidate.name == "misalignment"
    assert chosen.fitted.value == pytest.approx(0.03, rel=0.1)
    for name, before in chosen.heldout_rms_before.items():
        assert chosen.heldout_rms_after[name] < 0.5 * before, (name, before, chosen.heldout_rms_after[name])


def test_a_pad_that_only_settles_elsewhere_when_seated_is_not_misalignment():
    # 1.5 cm further along the thigh once seated, as large a step as a 1.2 cm/rad drift would
    # give, but the seated sway does not move it: held out, the standing block is not predicted.
    chosen, scored = _choose(_pad_relations(seated_step=0.015))
    mis = next(s for s in scored if s.candidate.name == "misalignment")
    assert chosen is None or chosen.candidate.name != "misalignment", mis.reason
    assert not mis.beyond_floor, mis.floor_note


def test_a_recording_without_a_candidates_relations_is_never_named_with_it():
    # The knee wind-up and the pad relations are absent (no encoders, no pad plates): a large
    # departure elsewhere cannot be given to their candidates.
    rel = _relations(total_offset=60.0)
    chosen, scored = _choose(rel)
    assert {s.candidate.name for s in scored}.isdisjoint({"exo_joint_friction", "misalignment"})
    assert chosen.candidate.name == "payload"


def test_the_study_scores_values_only_where_issue_11_has_a_value_bar():
    """Issue 11's value bar covers payload, mat gain and creep, seat friction and the plate
    offset; inertia's value (the share of the body model's inertial force) has no lab truth
    to be compared with, and a misalignment value off by half is no value-bar miss."""
    from exo_nodes.cli.diagnose_cmds import confusion, value_error

    rows = [{"case": "a", "truth": "payload", "found": "payload", "value_error": 0.1, "rms_reduction": 0.9, "wall_s": 1},
            {"case": "b", "truth": "inertia", "found": "inertia", "rms_reduction": 0.8, "wall_s": 1},
            {"case": "c", "truth": "misalignment", "found": "misalignment", "value_error": 0.5, "rms_reduction": 0.6,
             "wall_s": 1},
            {"case": "d", "truth": "mat_gain", "found": "none", "wall_s": 1},
            {"case": "e", "truth": "none", "found": "none", "wall_s": 1}]
    scores = confusion(rows)
    assert scores["values_within_20pct"] == 0.5  # payload right, the missed gain wrong; inertia and misalignment not counted
    assert scores["right_effect_rate"] == 0.75 and scores["none_rate"] == 1.0
    assert value_error("inertia", 3.0, 1.0) is None
    assert value_error("mat_gain", 1.2, 1.18) == pytest.approx(0.1)
