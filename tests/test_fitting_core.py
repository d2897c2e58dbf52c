"""Kinematic fitting core: derivatives, calibration, eq. (1) fits, bad markers, limits, filters."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
from scipy import signal

from exo_core.kinematics.calibration import MarkerLayout, calibrate_static, cluster_frames, skew_batch
from exo_core.kinematics.filters import FilterError, FilterSettings, LiveDerivatives, LivePositions, offline_derivatives, zero_lag_lowpass
from exo_core.kinematics.fit_session import FitSession, SessionSettings, fit_offline
from exo_core.kinematics.fitting import FitSettings, KinematicFitter, SolverSettings, Weights, log3_batch, refine_common_offset
from exo_core.kinematics.rigid_fit import PlateFitter, rigid_transform
from test_fitting_synth import _motion, brace_markers, joint_errors_deg, make_trial

NS = 1_000_000_000
# Converge every frame (the warm-start default stops after one accepted step): for the tests
# that expect an exact fit of clean data.
CONVERGED = FitSettings(solver=SolverSettings(max_iterations=20, accepted_steps=20))


@pytest.fixture(scope="module")
def clean():
    return make_trial(duration=3.0, noise_m=0.0, sta_m=0.0, sta_rad=0.0, occlusion=0.0)


@pytest.fixture(scope="module")
def noisy():
    return make_trial(duration=5.0, noise_m=0.001, sta_m=0.002, sta_rad=0.008, occlusion=0.03, seed=3)


def _frames(trial):
    stamps = (1_700_000_000 * NS + np.round(trial.time * 1e9)).astype(np.int64)
    return [(int(s), trial.labels, trial.markers[k]) for k, s in enumerate(stamps)]


def _true_pose_calibration(trial):
    h = trial.human
    static = trial.time < trial.calibration_end
    pose = pin.XYZQUATToSE3(trial.q[0, :7]).homogeneous
    return calibrate_static(h.model, h.q_neutral(), list(trial.labels), trial.markers[static], base_pose=pose)


def test_log3_and_skew_match_pinocchio():
    rng = np.random.default_rng(1)
    rotations = np.array([pin.exp3(rng.normal(size=3) * s) for s in (1e-7, 0.05, 1.0, 3.0)])
    assert np.allclose(log3_batch(rotations), [pin.log3(r) for r in rotations], atol=1e-12)
    v = rng.normal(size=(5, 3))
    assert np.allclose(skew_batch(v), [pin.skew(x) for x in v])


def test_cluster_frame_is_a_rotation_attached_to_the_markers():
    p = np.array([[0.1, 0.2, 0.3], [0.17, 0.21, 0.3], [0.12, 0.2, 0.36]])
    r = cluster_frames(p[0], p[1], p[2])[0]
    assert np.allclose(r.T @ r, np.eye(3)) and np.isclose(np.linalg.det(r), 1.0)
    turn = pin.exp3(np.array([0.3, -0.2, 0.5]))
    moved = p @ turn.T + 1.0
    assert np.allclose(cluster_frames(moved[0], moved[1], moved[2])[0], turn @ r)


def test_gradient_matches_finite_differences_of_the_cost(clean):
    """J^T r (with the Jlog3 ~ I approximation) is the exact half-gradient of eq. (1)."""
    cal = _true_pose_calibration(clean)
    model = clean.human.model
    fitter = KinematicFitter(model, cal.layout, cal.q_static, FitSettings(weights=Weights(1.0, 0.05)))
    rng = np.random.default_rng(0)
    q = pin.integrate(model, clean.q[200], rng.normal(scale=0.05, size=model.nv))
    frame, _ = fitter._frame(clean.labels, clean.markers[200])
    ev = fitter._evaluate(q, frame)
    _jtj, grad = fitter._linearise(ev, frame)
    h = 1e-6
    numeric = np.array([
        (fitter._evaluate(pin.integrate(model, q, h * e), frame).cost
         - fitter._evaluate(pin.integrate(model, q, -h * e), frame).cost) / (2 * h)
        for e in np.eye(model.nv)
    ])
    assert np.allclose(2 * grad, numeric, rtol=1e-4, atol=1e-7)


def test_calibration_recovers_marker_positions_up_to_the_common_offset(clean):
    cal = calibrate_static(clean.human.model, clean.human.q_neutral(), list(clean.labels),
                           clean.markers[clean.time < clean.calibration_end])
    true = brace_markers()
    local = dict(zip(cal.layout.labels, cal.layout.local))
    diff = np.array([local[label] - true[label] for label in cal.layout.labels])
    # Every segment is world-aligned in the static trial: one common vector, here the error
    # of the estimated base position, which is only horizontal (the height is q_neutral's).
    assert np.allclose(diff, diff[0], atol=1e-9)
    assert abs(diff[0][2]) < 1e-9 and np.linalg.norm(diff[0]) > 0.005
    assert len(cal.layout.clusters) == 14 and cal.skipped == ()


def test_refinement_finds_the_offset_and_the_fit_is_exact_on_clean_data(clean):
    h = clean.human
    cal = calibrate_static(h.model, h.q_neutral(), list(clean.labels), clean.markers[clean.time < clean.calibration_end])
    true_offset = (cal.base_pose[:3, 3] - clean.q[0, :3])
    fitter = KinematicFitter(h.model, cal.layout, cal.q_static, CONVERGED)
    qs = [fitter.fit(clean.labels, m, cold_start=cal.q_static if k == 0 else None).q for k, m in enumerate(clean.markers)]
    pick = np.linspace(110, len(qs) - 1, 20).astype(int)
    ref = refine_common_offset(fitter, cal.q_static, [(clean.labels, clean.markers[k]) for k in pick], [qs[k] for k in pick])
    # The lateral component is seen only through hip adduction/rotation (small here): looser.
    assert np.allclose(ref.offset_m, true_offset, atol=5e-4)
    assert abs(ref.offset_m[0] - true_offset[0]) < 1e-5
    assert ref.cost_after < 1e-6 * ref.cost_before
    refit = KinematicFitter(h.model, ref.layout, cal.q_static, CONVERGED)
    q = np.array([refit.fit(clean.labels, m, cold_start=cal.q_static if k == 0 else None).q
                  for k, m in enumerate(clean.markers)])
    assert max(joint_errors_deg(h, q, clean.q).values()) < 0.01
    # One accepted step per frame (the live default) tracks the same clean motion within 0.1 deg.
    live = KinematicFitter(h.model, ref.layout, cal.q_static)
    q1 = np.array([live.fit(clean.labels, m, cold_start=cal.q_static if k == 0 else None).q
                   for k, m in enumerate(clean.markers)])
    assert 0.01 < max(joint_errors_deg(h, q1, clean.q).values()) < 0.1


def test_refinement_never_ends_worse_than_the_static_layout(clean):
    """Postures far from the markers (a track already lost) give no cost-lowering offset step
    within the bound: the refinement keeps what it had instead of running away (one lab trial
    went to a 16 m offset before this guard)."""
    from exo_core.kinematics.fitting import MAX_OFFSET_M

    h = clean.human
    cal = calibrate_static(h.model, h.q_neutral(), list(clean.labels), clean.markers[clean.time < clean.calibration_end])
    fitter = KinematicFitter(h.model, cal.layout, cal.q_static, CONVERGED)
    pick = np.linspace(110, len(clean.markers) - 1, 10).astype(int)
    wrong = [cal.q_static.copy() for _ in pick]  # standing postures for seated markers
    ref = refine_common_offset(fitter, cal.q_static, [(clean.labels, clean.markers[k]) for k in pick], wrong)
    assert np.linalg.norm(ref.offset_m) <= MAX_OFFSET_M
    assert ref.cost_after <= ref.cost_before


def test_a_narrow_cluster_gets_a_smaller_orientation_weight():
    from exo_core.kinematics.fitting import CLUSTER_WIDTH_M, _cluster_shape_factor

    wide = np.array([[0.0, 0.0, 0.0], [0.06, 0.0, 0.0], [0.0, 0.05, 0.0]])
    narrow = np.array([[0.0, 0.0, 0.0], [0.06, 0.0, 0.0], [0.03, 0.003, 0.0]])
    assert _cluster_shape_factor(wide) == 1.0
    width = np.linalg.svd(narrow - narrow.mean(axis=0), compute_uv=False)[1]
    assert _cluster_shape_factor(narrow) == pytest.approx(width / CLUSTER_WIDTH_M) and width < 0.003


def _with_weights(settings: SessionSettings, weights: Weights) -> SessionSettings:
    fit = FitSettings(weights, settings.fit.solver, settings.fit.swap)
    return SessionSettings(fit, settings.calibration, settings.refine, settings.filters, settings.min_markers)


# The synthetic braces are large (7 x 6 cm) and move rigidly on the skin, the case where the
# cluster orientation term of eq. (1) pays off: these tests use b = 0.01 (config/fitting.yaml's
# default is tuned on the simulated lab, whose small random clusters deform; see there).
RIGID_BRACES = Weights(1.0, 0.01)


def test_accuracy_with_noise_artefact_and_occlusions(noisy):
    """1 mm noise, a 2 mm / 0.5 deg soft-tissue artefact, 3 % occluded: RMSE <= 1 deg per joint."""
    h = noisy.human
    settings = _with_weights(SessionSettings.load(), RIGID_BRACES)
    off = fit_offline(h.model, h.q_neutral(), (0.0, 0.9), _frames(noisy), None, settings)
    assert off.refinement is not None
    errors = joint_errors_deg(h, off.q, noisy.q)
    assert max(errors.values()) <= 1.0, errors
    # Position terms only (b = 0): worse on rigidly moving braces, yet within 1.2 deg.
    off0 = fit_offline(h.model, h.q_neutral(), (0.0, 0.9), _frames(noisy), None,
                       _with_weights(settings, RIGID_BRACES.without_orientation()))
    errors0 = joint_errors_deg(h, off0.q, noisy.q)
    assert max(errors.values()) < max(errors0.values()) <= 1.2


def test_live_session_gives_every_frame_with_its_stamp(noisy):
    h = noisy.human
    session = FitSession(h.model, h.q_neutral(), (0.0, 0.9), None, _with_weights(SessionSettings.load(), RIGID_BRACES))
    frames = _frames(noisy)
    outputs = [o for f in frames for o in session.push(*f)] + session.flush()
    assert [o.stamp_ns for o in outputs] == [f[0] for f in frames]
    assert session.refinement is not None and session.counts.fitted == len(frames)
    q = np.array([o.q for o in outputs])
    after = noisy.time > 2.0  # once the offset is refined
    errors = joint_errors_deg(h, q[after], noisy.q[after])
    assert max(errors.values()) <= 1.5, errors


def test_the_first_frames_after_an_outage_are_fitted_as_if_there_had_been_none(clean):
    """Markers lost for 1.5 s while the body moved on: the first frame back starts from the last
    pose with the cold budget (fit_session.cold_start_for) and predicts no velocity from
    that jump, so it and the next fit as well as in a session that saw every frame (one warm
    step from a stale prediction had left them 17 and 23 deg further off). Refinement off:
    both sessions then fit with the same layout."""
    h = clean.human
    settings = SessionSettings.load()
    settings = dataclasses.replace(settings, refine=dataclasses.replace(settings.refine, enabled=False))
    frames = _frames(clean)

    def errors(kept):
        session = FitSession(h.model, h.q_neutral(), (0.0, 0.9), None, settings)
        out = {o.stamp_ns: o for f in kept for o in session.push(*f)}
        return [max(joint_errors_deg(h, out[frames[k][0]].result.q[None], clean.q[k][None]).values()) for k in (260, 261)]

    assert errors(frames[:110] + frames[260:]) == pytest.approx(errors(frames), abs=0.2)


def test_a_layout_refinement_on_a_still_subject_is_no_motion():
    """The common-offset refinement changes how the pose is measured, not the body: on a
    subject held still (clean markers; the clean trial's sitting posture frozen from 3 s) the
    refined frame's fit steps by the layout's change (~0.1 here), and the live rates and
    tracked pose must not take that for motion. Before the re-base (filters.*.rebase,
    fit_session._refit) the frames after it had |v| 2.2 and |a| 89 (SI, rad or m), and the
    tracked pose lagged the fit by 0.1. The refinement is held back to 5 s (min_samples),
    2 s into the stillness, so the filters have settled from the motion before it."""
    trial = make_trial(duration=6.0, noise_m=0.0, sta_m=0.0, sta_rad=0.0, occlusion=0.0)
    h = trial.human
    model, data = h.model, h.model.createData()
    q_true = _motion(h, np.minimum(trial.time, 3.0))
    true = brace_markers()
    markers = np.empty_like(trial.markers)
    for k, qk in enumerate(q_true):
        pin.framesForwardKinematics(model, data, qk)
        for i, label in enumerate(trial.labels):
            markers[k, i] = data.oMf[model.getFrameId(label.rsplit("_", 1)[0])].act(true[label])
    settings = SessionSettings.load()
    settings = dataclasses.replace(settings, refine=dataclasses.replace(settings.refine, min_samples=100,
                                                                        max_refinements=1))
    session = FitSession(h.model, h.q_neutral(), (0.0, 0.9), None, settings)
    outputs, refined_at = [], None
    for stamp, labels, _ in _frames(trial):
        outputs += session.push(stamp, labels, markers[len(outputs)])
        if refined_at is None and session.refinements:
            refined_at = len(outputs) - 1
    assert refined_at is not None and trial.time[refined_at] > 4.0
    after = outputs[refined_at:refined_at + 50]
    assert max(np.abs(o.v).max() for o in after) < 1e-4
    assert max(np.abs(o.a).max() for o in after) < 1e-2
    assert max(np.abs(pin.difference(model, o.result.q, o.q)).max() for o in after) < 1e-5
    # the refined frame is given out fitted with the new layout: the step is in the fits
    fits = [o.result.q for o in outputs]
    assert np.abs(pin.difference(model, fits[refined_at - 1], fits[refined_at])).max() > 0.05


def _tracking_fitter(trial, k):
    cal = _true_pose_calibration(trial)
    fitter = KinematicFitter(trial.human.model, cal.layout, cal.q_static, SessionSettings.load().fit)
    fitter.fit(trial.labels, trial.markers[k - 2], cold_start=trial.q[k - 2])
    fitter.fit(trial.labels, trial.markers[k - 1])
    return fitter


def test_occluded_and_nan_markers_are_skipped(clean):
    k = 200
    fitter = _tracking_fitter(clean, k)
    labels = list(clean.labels)
    positions = clean.markers[k].copy()
    drop = [labels.index("r_shank_2"), labels.index("l_forearm_1")]
    positions[labels.index("r_thigh_3")] = np.nan
    keep = [i for i in range(len(labels)) if i not in drop]
    result = fitter.fit([labels[i] for i in keep], positions[keep])
    assert result.markers_used == len(labels) - 3
    assert result.clusters_used == 14 - 3  # those three clusters lose their orientation term
    assert np.isnan(result.residuals_m[list(result.labels).index("r_thigh_3")])
    assert max(joint_errors_deg(clean.human, result.q[None], clean.q[k][None]).values()) < 0.05


def test_unknown_labels_are_reported_and_ignored(clean):
    k = 150
    fitter = _tracking_fitter(clean, k)
    labels = list(clean.labels) + ["r_thigh_9", "box_1"]
    positions = np.vstack([clean.markers[k], [[5.0, 5.0, 5.0], [-3.0, 0.0, 1.0]]])
    result = fitter.fit(labels, positions)
    assert set(result.unknown_labels) == {"r_thigh_9", "box_1"}
    assert max(joint_errors_deg(clean.human, result.q[None], clean.q[k][None]).values()) < 0.05


def _exchanged(labels, first: str, second: str) -> list[str]:
    """`labels` with two of them exchanged, as a mislabelling system sends them."""
    out = list(labels)
    a, b = out.index(first), out.index(second)
    out[a], out[b] = out[b], out[a]
    return out


def _worst_error_deg(trial, result, k: int) -> float:
    return max(joint_errors_deg(trial.human, result.q[None], trial.q[k][None]).values())


def _with_swap_settings(fitter, **swap):
    fitter.settings = FitSettings(fitter.settings.weights, fitter.settings.solver, type(fitter.settings.swap)(**swap))
    return fitter


def test_swapped_cluster_markers_are_detected_and_repaired(clean):
    k = 250
    swapped = _exchanged(clean.labels, "r_shank_1", "r_shank_3")
    result = _tracking_fitter(clean, k).fit(swapped, clean.markers[k])
    assert sorted(result.swapped) == [("r_shank_1", "r_shank_3"), ("r_shank_3", "r_shank_1")]
    assert _worst_error_deg(clean, result, k) < 0.05
    # Without the repair the outlier check drops the pair (the fit goes on without them)...
    dropped = _with_swap_settings(_tracking_fitter(clean, k), min_error_m=10.0).fit(swapped, clean.markers[k])
    assert dropped.swapped == () and sorted(dropped.outliers) == ["r_shank_1", "r_shank_3"]
    assert _worst_error_deg(clean, dropped, k) < 0.05
    # ... and without either the same frame is fitted badly: the checks are what save it.
    bad = _with_swap_settings(_tracking_fitter(clean, k), min_error_m=10.0, outlier_m=10.0).fit(swapped, clean.markers[k])
    assert bad.swapped == () and bad.outliers == ()
    assert _worst_error_deg(clean, bad, k) > 1.0


def test_a_marker_from_another_cluster_or_a_ghost_is_left_out_and_reported(clean):
    """Labels swapped between the shank and thigh clusters (the in-cluster swap check cannot
    see it), and a marker 30 cm off: each is left out of the fit, named in the result, and the
    angles are as if they had not been sent."""
    k = 250
    result = _tracking_fitter(clean, k).fit(_exchanged(clean.labels, "r_shank_2", "r_thigh_2"), clean.markers[k])
    assert sorted(result.outliers) == ["r_shank_2", "r_thigh_2"]
    assert _worst_error_deg(clean, result, k) < 0.05
    ghost = clean.markers[k].copy()
    ghost[list(clean.labels).index("r_shank_1")] += [0.3, 0.0, 0.0]
    result = _tracking_fitter(clean, k).fit(clean.labels, ghost)
    assert result.outliers == ("r_shank_1",)
    assert _worst_error_deg(clean, result, k) < 0.05
    honest = _tracking_fitter(clean, k).fit(clean.labels, clean.markers[k])
    assert honest.outliers == ()


@pytest.mark.parametrize("joint, segments, bent_deg, limit_deg", [
    ("elbow_flexion_r", ("r_forearm",), -17.0, 0.0),  # a forearm bent past straight
    ("knee_flexion_r", ("r_shank", "r_foot"), -40.0, -25.0),  # a knee bent backwards
])
def test_joint_limits_are_respected(clean, joint, segments, bent_deg, limit_deg):
    """Markers placed as if the joint were bent beyond its anatomical range (models/human.py,
    AAOS ranges widened by 15 deg) give the angle at the limit, not beyond."""
    k = 20  # static trial: every angle at 0
    h = clean.human
    assert np.degrees(h.model.lowerPositionLimit[h.idx_q[joint]]) == pytest.approx(limit_deg)
    fitter = _tracking_fitter(clean, k)
    q_bad = clean.q[k].copy()
    q_bad[h.idx_q[joint]] = np.radians(bent_deg)
    data = h.model.createData()
    pin.framesForwardKinematics(h.model, data, q_bad)
    positions = clean.markers[k].copy()
    local = brace_markers()
    for i, label in enumerate(clean.labels):
        segment = label.rsplit("_", 1)[0]
        if segment in segments:
            positions[i] = data.oMf[h.model.getFrameId(segment)].act(local[label])
    for _ in range(5):  # a few frames: the warm start moves one step a frame
        result = fitter.fit(clean.labels, positions)
    assert np.degrees(result.q[h.idx_q[joint]]) == pytest.approx(limit_deg, abs=1e-9)


def test_zero_lag_filter_keeps_slow_motion_without_lag_and_removes_noise():
    fs = 100.0
    t = np.arange(0, 4, 1 / fs)
    slow = np.sin(2 * np.pi * 0.5 * t)
    noise = 0.05 * np.sin(2 * np.pi * 30 * t)
    out = zero_lag_lowpass((slow + noise)[:, None], FilterSettings())[:, 0]
    core = slice(50, -50)
    assert np.abs(out[core] - slow[core]).max() < 0.01  # no lag, 30 Hz gone
    assert np.abs(out - slow).max() < 0.05


def test_zero_lag_filter_smooths_the_recording_edges_too():
    """White noise on 400 channels: the first and last filtered samples are as quiet as the
    middle ones (within 2x), not the raw sample (odd reflection through x[0] keeps its noise),
    and a ramp's edges keep their value and slope."""
    noise = np.random.default_rng(0).normal(size=(1000, 400))
    out = zero_lag_lowpass(noise, FilterSettings())
    interior = out[400:600].std()
    assert interior < 0.4  # the pair's noise bandwidth is ~4 Hz of the 50 Hz band
    assert out[0].std() < 2.0 * interior and out[-1].std() < 2.0 * interior, (out[0].std(), out[-1].std(), interior)
    ramp = np.linspace(0.0, 1.0, 300)[:, None]
    np.testing.assert_allclose(zero_lag_lowpass(ramp, FilterSettings()), ramp, atol=1e-6)


def test_live_derivatives_of_a_ramp_and_restart_on_gap(clean):
    model = clean.human.model
    live = LiveDerivatives(model)
    idx = clean.human.idx_v["knee_flexion_r"]
    q0 = clean.human.q_neutral()
    rate = 0.8  # rad/s
    for k in range(100):
        q = q0.copy()
        q[clean.human.idx_q["knee_flexion_r"]] = rate * k / 100.0
        d = live.update(k / 100.0, q)
    assert d.velocity[idx] == pytest.approx(rate, rel=1e-3)
    assert abs(d.acceleration[idx]) < 1e-2
    assert np.allclose(live.update(5.0, q).velocity, 0.0)  # 4 s gap: restart at rest


def test_live_positions_follow_a_ramp_without_lag_and_cut_white_noise_as_designed():
    """The alpha-beta tracker: a joint turning at a constant rate is followed with no lag (a
    6 Hz Butterworth trails it by its 37 ms group delay), white noise passes at the design
    ratio (0.44 of its std at alpha 0.25), a gap restarts it on the new sample, and gain 1 is
    the raw stream."""
    model = pin.Model()
    model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "j")
    model.lowerPositionLimit[:] = -10.0
    model.upperPositionLimit[:] = 10.0
    t = np.arange(0, 3, 0.01)
    rate = 0.5  # rad/s
    live = LivePositions(model)
    tracked = np.array([live.update(tk, np.array([rate * tk]))[0] for tk in t])
    assert abs(tracked[-1] - rate * t[-1]) < 1e-4
    lagged = signal.sosfilt(signal.butter(2, 6.0, fs=100.0, output="sos"), rate * t)
    assert abs(lagged[-1] - rate * t[-1]) > 0.015  # ~0.037 s x 0.5 rad/s
    noise = np.random.default_rng(3).normal(0.0, 1.0, 20000)
    live = LivePositions(model)
    out = np.array([live.update(k / 100.0, noise[k:k + 1])[0] for k in range(len(noise))])
    assert out[100:].std() == pytest.approx(0.443, rel=0.05)
    assert live.update(1000.0, np.array([2.0]))[0] == 2.0  # a gap: restart on the sample
    raw = LivePositions(model, FilterSettings(live_position_gain=1.0))
    assert [raw.update(k / 100.0, noise[k:k + 1])[0] for k in range(5)] == pytest.approx(noise[:5])
    with pytest.raises(FilterError, match="live_position_gain"):
        FilterSettings(live_position_gain=0.0)


def test_offline_derivatives_of_a_sine():
    model = pin.Model()
    model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "j")
    t = np.arange(0, 3, 0.01)
    q = (0.5 * np.sin(2 * np.pi * 0.5 * t))[:, None]
    d = offline_derivatives(model, t, q)
    v_true = 0.5 * np.pi * np.cos(np.pi * t)
    core = slice(30, -30)
    assert np.abs(d.position[core] - q[core]).max() < 0.005
    assert np.abs(d.velocity[core, 0] - v_true[core]).max() < 0.02 * np.pi * 0.5


def test_offline_filter_cuts_in_hz_at_the_recorded_rate():
    """A 50 Hz recording (seed 001's second study) filtered as one: a 4 Hz sine comes out as at
    100 Hz (the pair's gain at 0.8 of the 5 Hz cut-off), not as if the cut-off were 2.5 Hz."""
    model = pin.Model()
    model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "j")
    gains = []
    for rate in (100.0, 50.0):
        t = np.arange(0, 6, 1.0 / rate)
        q = np.sin(2 * np.pi * 4.0 * t)[:, None]
        out = offline_derivatives(model, t, q).position[:, 0]
        core = slice(len(t) // 4, -len(t) // 4)
        gains.append(np.abs(out[core]).max())
    assert gains[1] == pytest.approx(gains[0], rel=0.03) and 0.5 < gains[0] < 0.8


def test_plate_poses_by_rigid_fit():
    rng = np.random.default_rng(4)
    local = {f"exo_r_upper_{k}": p for k, p in enumerate(rng.normal(scale=0.1, size=(3, 3)), start=1)}
    layout = MarkerLayout.from_known(local)
    pose = np.eye(4)
    pose[:3, :3] = pin.exp3(np.array([0.2, -1.0, 0.4]))
    pose[:3, 3] = [0.3, -0.1, 0.5]
    measured = layout.local @ pose[:3, :3].T + pose[:3, 3]
    assert np.allclose(rigid_transform(layout.local, measured), pose)
    fitted = PlateFitter(layout).fit(list(layout.labels[:2]) + ["exo_r_upper_3"], measured)
    assert np.allclose(fitted.poses["exo_r_upper"], pose) and fitted.unseen == ()
    assert PlateFitter(layout).fit(list(layout.labels[:2]), measured[:2]).unseen == ("exo_r_upper",)


def test_pose_message_round_trip_and_device_plate_layouts():
    from exo_core.kinematics.fit_session import chair_plate_layout
    from exo_core.kinematics.fitted_state import pack_pose_state, unpack_pose_state

    poses = {"pelvis": pin.SE3.Random().homogeneous, "exo_r_seat": pin.SE3.Random().homogeneous}
    names, values, rates = pack_pose_state(poses, np.arange(6.0), {"knee_flexion_r": (0.5, -0.2), "lumbar_flexion": (0.1, 0.3)})
    assert names[:2] == ["knee_flexion_r", "lumbar_flexion"]
    assert names[2:9] == [f"pelvis_{f}" for f in ("x", "y", "z", "qx", "qy", "qz", "qw")]
    assert len(values) == len(rates) == len(names) and not np.any(rates[2:])
    back = unpack_pose_state(names, values, rates)
    assert set(back.poses) == set(poses) and all(np.allclose(back.poses[k], poses[k]) for k in poses)
    assert np.allclose(back.base_velocity, np.arange(6.0))
    assert back.joint_positions == {"knee_flexion_r": 0.5, "lumbar_flexion": 0.1}
    assert back.joint_velocities == {"knee_flexion_r": -0.2, "lumbar_flexion": 0.3}
    assert unpack_pose_state(names, values, np.array([])).joint_velocities == {"knee_flexion_r": 0.0, "lumbar_flexion": 0.0}
    with pytest.raises(ValueError, match=f"8 rates for {len(names)} names"):  # once read as all zero
        unpack_pose_state(names, values, rates[:8])
    layout = chair_plate_layout()  # CONTRACT.md marker plates, lateral outward
    assert len(layout.labels) == 18 and len(layout.clusters) == 6
    local = dict(zip(layout.labels, layout.local))
    assert np.allclose(local["exo_r_seat_1"], [0.03, -0.065, -0.03]) and np.allclose(local["exo_l_seat_1"], [0.03, 0.065, -0.03])
