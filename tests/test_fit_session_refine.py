"""The live fitter's first layout refinement once its samples determine the common offset
(fitting.observed_directions; issue 14's live replay, docs/design.md).

The rule promises that the refined layout is nearer the truth than the static one, however
the residuals the offset does not explain are correlated: on the synthetic sit-down of
test_fitting_synth, clean and with braces sliding on soft tissue, every sample set it passes
is checked against the true offset; on clean markers it passes within the first tenths of a
second of the motion, long before a joint is 0.8 rad from the static posture."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from exo_core.kinematics.calibration import calibrate_static
from exo_core.kinematics.fit_session import FitSession, SessionSettings
from exo_core.kinematics.fitting import KinematicFitter, observed_directions, offset_terms, refine_common_offset
from test_fitting_synth import make_trial

NS = 1_000_000_000
EVERY = 5  # config/fitting.yaml refine.sample_every


def _samples(trial):
    h = trial.human
    cal = calibrate_static(h.model, h.q_neutral(), list(trial.labels), trial.markers[trial.time < trial.calibration_end])
    true_offset = cal.base_pose[:3, 3] - trial.q[0, :3]
    fitter = KinematicFitter(h.model, cal.layout, cal.q_static)
    static = KinematicFitter(h.model, cal.layout, cal.q_static)
    kept = []
    for k, m in enumerate(trial.markers):
        q = fitter.fit(trial.labels, m, cold_start=cal.q_static if k == 0 else None).q
        if k % EVERY == 0:
            kept.append((trial.time[k], m, q, offset_terms(static, cal.q_static, trial.labels, m, q)))
    return cal, static, true_offset, kept


@pytest.mark.parametrize("sta", [0.0, 0.002], ids=["clean", "soft_tissue"])
def test_an_observed_offset_refines_the_layout_nearer_the_truth(sta):
    # soft tissue: each brace slides by up to 2 mm and turns by up to 8 mrad on its segment as
    # the motion proceeds, 1 mm noise (the fixture `noisy` of test_fitting_core); passes ~1 s
    # into the sit-down there (within 2 mm of the truth, the static layout 23 mm off); 6 mm and 24 mrad
    # do not pass within 3 s
    trial = make_trial(duration=3.0 if sta else 2.0, noise_m=0.001 if sta else 0.0, sta_m=sta, sta_rad=4 * sta,
                       occlusion=0.0, seed=4)
    cal, static, true_offset, kept = _samples(trial)
    assert np.linalg.norm(true_offset) > 0.005
    first, checked = None, 0
    for n in range(10, len(kept) + 1, 2):
        dirs = observed_directions([s[3] for s in kept[:n]])
        if dirs.shape[1] == 0:
            continue
        first = kept[n - 1][0] if first is None else first
        if checked < 4 or n == len(kept):  # the first passes, where the promise is tight, and the last
            ref = refine_common_offset(static, cal.q_static, [(trial.labels, s[1]) for s in kept[:n]],
                                       [s[2] for s in kept[:n]], directions=dirs, posture_damping=0.0)
            assert np.linalg.norm(ref.offset_m - true_offset) < np.linalg.norm(true_offset), (kept[n - 1][0], ref.offset_m)
            checked += 1
    # the static trial (t < 1 s: every segment at its static orientation) shows nothing
    assert first is not None and first > trial.calibration_end
    if not sta:
        assert first < trial.calibration_end + 0.3
        upto = [s for s in kept if s[0] <= first]
        ref = refine_common_offset(static, cal.q_static, [(trial.labels, s[1]) for s in upto], [s[2] for s in upto],
                                   directions=observed_directions([s[3] for s in upto]), posture_damping=0.0)
        assert np.linalg.norm(ref.offset_m - true_offset) < 0.25 * np.linalg.norm(true_offset)  # most of it


def _first_refinement_s(trial, settings):
    h = trial.human
    session = FitSession(h.model, h.q_neutral(), (0.0, trial.calibration_end - 0.05), settings=settings)
    for k, m in enumerate(trial.markers):
        session.push(int(round(trial.time[k] * NS)), trial.labels, m)
        if session.refinements:
            return trial.time[k], session.refinement.offset_m, session
    return None, None, session


def test_the_session_refines_clean_markers_at_the_first_motion_and_the_excursion_rule_later():
    trial = make_trial(duration=3.0, noise_m=0.0, sta_m=0.0, sta_rad=0.0, occlusion=0.0, seed=4)
    base = SessionSettings.load()
    assert base.refine.when_observed
    at, offset, session = _first_refinement_s(trial, base)
    late = dataclasses.replace(base, refine=dataclasses.replace(base.refine, when_observed=False))
    at_late, _, _ = _first_refinement_s(trial, late)
    cal = session.calibration
    true_offset = cal.base_pose[:3, 3] - trial.q[0, :3]
    assert at is not None and trial.calibration_end < at < trial.calibration_end + 0.3
    assert np.linalg.norm(offset - true_offset) < 0.25 * np.linalg.norm(true_offset)
    assert at_late is not None and at_late > at + 0.3  # a joint at 0.8 rad from the static posture
