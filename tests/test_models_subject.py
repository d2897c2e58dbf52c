"""Subject anthropometry: de Leva (1996) scaling, mass sums, COM, built-in subjects."""

import numpy as np
import pytest

from exo_core.subject import (
    BUILTIN_SUBJECTS,
    SEGMENT_NAMES,
    AnthropometryError,
    Subject,
    body_geometry,
    segment_parameters,
)

# de Leva (1996) Table 4, male column, typed here independently of config/anthropometry.yaml:
# (length mm, mass %, CM % from the origin landmark). Reference stature 1741 mm.
MALE = {
    "head": (242.9, 6.94, 50.02), "upt": (242.1, 15.96, 50.66), "mpt": (215.5, 16.33, 45.02),
    "lpt": (145.7, 11.17, 61.15), "upper_arm": (281.7, 2.71, 57.72), "forearm": (268.9, 1.62, 45.74),
    "hand": (86.2, 0.61, 79.00), "thigh": (422.2, 14.16, 40.95), "shank": (434.0, 4.33, 44.59),
    "foot": (258.1, 1.37, 44.15),
}


def _male_com_height_fraction() -> float:
    """Whole-body COM height / stature, upright, from the table alone (vertical stacking)."""
    L = {k: v[0] / 1741.0 for k, v in MALE.items()}  # in statures
    m = {k: v[1] / 100.0 for k, v in MALE.items()}
    c = {k: v[2] / 100.0 for k, v in MALE.items()}
    ankle = 1.0 - sum(L[k] for k in ("shank", "thigh", "lpt", "mpt", "upt", "head"))
    knee = ankle + L["shank"]
    hip = knee + L["thigh"]
    omph = hip + L["lpt"]
    xyph = omph + L["mpt"]
    cerv = xyph + L["upt"]
    sjc = cerv - 0.045  # shoulder drop choice stated in anthropometry.yaml
    z = {
        "head": 1.0 - c["head"] * L["head"], "upt": cerv - c["upt"] * L["upt"],
        "mpt": xyph - c["mpt"] * L["mpt"], "lpt": omph - c["lpt"] * L["lpt"],
        "thigh": hip - c["thigh"] * L["thigh"], "shank": knee - c["shank"] * L["shank"],
        "foot": 0.5 * ankle, "upper_arm": sjc - c["upper_arm"] * L["upper_arm"],
        "forearm": sjc - L["upper_arm"] - c["forearm"] * L["forearm"],
        "hand": sjc - L["upper_arm"] - L["forearm"] - c["hand"] * L["hand"],
    }
    paired = {"upper_arm", "forearm", "hand", "thigh", "shank", "foot"}
    w = {k: m[k] * (2 if k in paired else 1) for k in m}
    return sum(w[k] * z[k] for k in w) / sum(w.values())


@pytest.mark.parametrize("sid", sorted(BUILTIN_SUBJECTS))
def test_segment_masses_sum_to_subject_mass(sid):
    subject = BUILTIN_SUBJECTS[sid]
    params = segment_parameters(subject)
    assert set(params) == set(SEGMENT_NAMES)
    assert sum(p.mass for p in params.values()) == pytest.approx(subject.mass, abs=1e-9)


def test_female_masses_sum_after_renormalisation():
    f = Subject("F", 61.9, 1.735, "female")
    assert sum(p.mass for p in segment_parameters(f).values()) == pytest.approx(61.9, abs=1e-9)


def test_reference_male_reproduces_table_lengths_masses_and_com():
    ref = Subject("ref", 73.0, 1.741, "male")
    p = segment_parameters(ref)
    assert p["r_thigh"].length == pytest.approx(0.4222, abs=1e-9)
    assert p["trunk_mid"].length == pytest.approx(0.2155, abs=1e-9)
    # forearm lumps the hand: elbow to MET3
    assert p["r_forearm"].length == pytest.approx(0.2689 + 0.0862, abs=1e-9)
    assert p["r_thigh"].mass == pytest.approx(0.1416 * 73.0, rel=1e-3)
    # thigh COM 40.95 % below the hip; pelvis (LPT, origin OMPH at the top) 38.85 % above MIDH
    assert p["r_thigh"].com_along_axis == pytest.approx(0.4095 * 0.4222, abs=1e-9)
    assert p["pelvis"].com[2] == pytest.approx((1 - 0.6115) * 0.1457, abs=1e-9)
    # thigh inertia about the AP axis: m (0.329 L)^2
    assert p["r_thigh"].inertia[0, 0] == pytest.approx(p["r_thigh"].mass * (0.329 * 0.4222) ** 2, rel=1e-9)


def test_lumped_forearm_matches_parallel_axis_by_hand():
    ref = Subject("ref", 73.0, 1.741, "male")
    fa = segment_parameters(ref)["r_forearm"]
    m1, m2 = 0.0162 * 73.0, 0.0061 * 73.0
    z1, z2 = 0.4574 * 0.2689, 0.2689 + 0.79 * 0.0862
    zc = (m1 * z1 + m2 * z2) / (m1 + m2)
    assert -fa.com[2] == pytest.approx(zc, rel=1e-3)
    ixx = m1 * (0.276 * 0.2689) ** 2 + m2 * (0.628 * 0.0862) ** 2 + m1 * (z1 - zc) ** 2 + m2 * (z2 - zc) ** 2
    assert fa.inertia[0, 0] == pytest.approx(ixx, rel=2e-3)
    # About the long axis both COMs lie on it: no parallel-axis term (de Leva r_long 12.1 %, 40.1 %).
    izz = m1 * (0.121 * 0.2689) ** 2 + m2 * (0.401 * 0.0862) ** 2
    assert fa.inertia[2, 2] == pytest.approx(izz, rel=2e-3)
    iyy = m1 * (0.265 * 0.2689) ** 2 + m2 * (0.513 * 0.0862) ** 2 + m1 * (z1 - zc) ** 2 + m2 * (z2 - zc) ** 2
    assert fa.inertia[1, 1] == pytest.approx(iyy, rel=2e-3)


def test_parameters_are_read_only():
    p = segment_parameters(BUILTIN_SUBJECTS["S2"])["r_shank"]
    with pytest.raises(ValueError):
        p.com[0] = 1.0


def test_lengths_scale_with_height_and_masses_with_mass():
    a = segment_parameters(Subject("a", 70.0, 1.70, "male"))
    b = segment_parameters(Subject("b", 84.0, 1.87, "male"))
    assert b["r_shank"].length / a["r_shank"].length == pytest.approx(1.1)
    assert b["head"].mass / a["head"].mass == pytest.approx(1.2)
    assert b["r_thigh"].inertia[1, 1] / a["r_thigh"].inertia[1, 1] == pytest.approx(1.2 * 1.1**2)


def test_long_trunk_keeps_stature_and_lengthens_trunk():
    s4 = BUILTIN_SUBJECTS["S4"]
    plain = Subject("x", s4.mass, s4.height, "male")
    a, b = segment_parameters(plain), segment_parameters(s4)
    assert b["trunk_mid"].length / a["trunk_mid"].length == pytest.approx(1.08)
    assert b["r_thigh"].length < a["r_thigh"].length
    assert body_geometry(s4).ankle_height == pytest.approx(body_geometry(plain).ankle_height, abs=1e-12)


def test_builtin_subjects_match_the_seeds():
    c1 = BUILTIN_SUBJECTS["C1"]
    assert (c1.mass, c1.height, c1.sex) == (73.8, 1.63, "male")
    seed001 = [BUILTIN_SUBJECTS[f"S{k}"] for k in range(1, 6)]
    assert all(60.0 <= s.mass <= 82.0 and 1.70 <= s.height <= 1.82 and s.sex == "male" for s in seed001)
    assert len({(s.mass, s.height) for s in seed001}) == 5


def test_independent_com_fraction_in_male_band():
    frac = _male_com_height_fraction()
    assert 0.55 < frac < 0.58, frac


def test_bad_subject_is_rejected_with_context():
    with pytest.raises(AnthropometryError, match="mass"):
        Subject("bad", -3.0, 1.7, "male")
    with pytest.raises(AnthropometryError, match="sex"):
        Subject("bad", 70.0, 1.7, "other")
