"""Lab variants (exo_core.lab.variants): the lab as another lab would record it.

The systematic soft-tissue artefact moves braces rigidly, by a fixed direction the same for
every seed (unlike the project's random per-seed artefact, which stays drawn as before), and
vanishes in the static trial.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest

from exo_core.lab.marker_layout import STA_SEGMENTS, draw_artefact, human_layout
from exo_core.lab.settings import lab_settings
from exo_core.lab.variants import VariantError, variant_settings
from exo_core.models.human import build_human
from exo_core.subject import BUILTIN_SUBJECTS

SIDES = {s: (f"hip_flexion_{s}", f"knee_flexion_{s}") for s in ("r", "l")}


def _seated(human, hip_deg: float = 80.0, knee_deg: float = 100.0) -> np.ndarray:
    angles = np.zeros((2, len(human.joint_names)))  # standing, seated
    for s in ("r", "l"):
        angles[1, human.joint_names.index(f"hip_flexion_{s}")] = np.radians(hip_deg)
        angles[1, human.joint_names.index(f"knee_flexion_{s}")] = np.radians(knee_deg)
    return angles


def _members(layout, segment: str) -> list[int]:
    return [n for n, s in enumerate(layout.segments) if s == segment]


@pytest.fixture(scope="module")
def human():
    return build_human(BUILTIN_SUBJECTS["S1"])


def _artefact(human, variant: str | None, seed: int):
    settings = variant_settings(variant) if variant else lab_settings()
    layout = human_layout(human, np.random.default_rng(seed), settings.sensors.brace)
    artefact = draw_artefact(layout, SIDES, human.joint_names, settings.sensors.artefact,
                             np.random.default_rng(seed + 100))
    return layout, artefact


def test_pelvis_slide_moves_the_pelvis_brace_superiorly_by_the_same_amount_for_every_seed(human):
    angles = _seated(human)
    hip = np.radians(80.0)
    for seed in (1, 2, 3):
        layout, artefact = _artefact(human, "pelvis_slide", seed)
        local = artefact.local(layout.local, angles)
        pelvis = _members(layout, "pelvis")
        np.testing.assert_allclose(local[0], layout.local, atol=1e-15)  # static trial: no motion
        shift = local[1, pelvis] - layout.local[pelvis]
        np.testing.assert_allclose(shift, np.broadcast_to([0.0, 0.0, 0.010 * hip], (3, 3)), atol=1e-12)
        for a, b in combinations(pelvis, 2):  # rigid
            rest = np.linalg.norm(layout.local[a] - layout.local[b])
            assert np.linalg.norm(local[1, a] - local[1, b]) == pytest.approx(rest, abs=1e-12)


def test_skin_lag_turns_thigh_braces_back_against_hip_flexion_on_both_sides(human):
    """Hip flexion turns the thigh about -y; a brace lagging it turns about +y relative to the
    bone, on the left as on the right (mirroring keeps sagittal rotations)."""
    lab_layout, lab_artefact = _artefact(human, None, 5)
    layout, artefact = _artefact(human, "skin_lag", 5)
    angles = _seated(human)
    extra = artefact.local(layout.local, angles)[1] - lab_artefact.local(lab_layout.local, angles)[1]
    for side in ("r", "l"):
        thigh = _members(layout, f"{side}_thigh")
        moved = extra[thigh]
        assert np.all(np.abs(moved) < 0.02)
        # the random part is drawn as before (same layout, same random draws): the difference is the systematic term
        j = human.joint_names.index(f"hip_flexion_{side}")
        c = [list(m) for m in artefact.clusters].index(thigh)
        lab_c = [list(m) for m in lab_artefact.clusters].index(thigh)
        np.testing.assert_allclose(artefact.rotation[c, j] - lab_artefact.rotation[lab_c, j], [0.0, 0.05, 0.0],
                                   atol=1e-15)
        np.testing.assert_allclose(artefact.translation[c, j] - lab_artefact.translation[lab_c, j], [0.0, 0.0, -0.006],
                                   atol=1e-15)


def test_the_project_lab_has_no_systematic_term_and_its_draws_are_unchanged_by_a_variant(human):
    lab_layout, lab_artefact = _artefact(human, None, 9)
    layout, artefact = _artefact(human, "skin_lag_pelvis", 9)
    np.testing.assert_array_equal(layout.local, lab_layout.local)
    assert lab_settings().sensors.artefact.systematic == ()
    assert [layout.segments[m[0]] for m in lab_artefact.clusters] == list(STA_SEGMENTS)
    assert [layout.segments[m[0]] for m in artefact.clusters] == list(STA_SEGMENTS) + ["pelvis"]


def test_an_unknown_variant_is_a_clear_error():
    with pytest.raises(VariantError, match="known"):
        variant_settings("no_such_lab")


def test_another_lab_changes_its_instruments_and_tissue_but_not_its_markers():
    base, other = lab_settings(), variant_settings("other_lab")
    assert other.sensors.markers == base.sensors.markers and other.sensors.artefact == base.sensors.artefact
    assert other.sensors.mats.creep_law == "linear" and base.sensors.mats.creep_law == "log10"
    assert other.sensors.mats.threshold_pa > base.sensors.mats.threshold_pa
    assert other.tissue.modulus_pa != base.tissue.modulus_pa
    assert other.chair.standing_pad != base.chair.standing_pad
    assert not np.allclose(other.chair.payload_location, base.chair.payload_location)
    assert lab_settings().sensors.mats.creep_law == "log10"  # the project's lab is left as it was


def test_another_body_is_the_lab_subjects_with_other_segment_lengths():
    from exo_core.lab.chair import ChairSimulation, ChairTrialSpec
    from exo_core.lab.effects import Effects

    spec = ChairTrialSpec("comfort", BUILTIN_SUBJECTS["S2"], Effects(), 3, 10.0)
    lab = ChairSimulation(spec, variant_settings("other_body"), np.random.default_rng(0)).human.segments
    de_leva = build_human(BUILTIN_SUBJECTS["S2"]).segments
    assert lab["r_thigh"].length == pytest.approx(1.06 * de_leva["r_thigh"].length)
    assert lab["l_shank"].length == pytest.approx(0.95 * de_leva["l_shank"].length)
    assert lab["r_thigh"].mass == de_leva["r_thigh"].mass
    project = ChairSimulation(spec, lab_settings(), np.random.default_rng(0)).human.segments
    assert project["r_thigh"].length == de_leva["r_thigh"].length
