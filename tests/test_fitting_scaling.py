"""Segment scaling from the static trial (exo_core.kinematics.scaling, models/human.py `scale`).

Synthetic cases with known answers for the measurement math, then the lab's S4 (trunk x 1.08,
legs shortened to keep the stature, config/subjects.yaml) fitted with a de Leva model that does
not know it (a recording's /recording/info carries only id, mass, height and sex)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from exo_core.kinematics.fit_session import SessionSettings
from exo_core.models.human import ScaleError, build_human
from exo_core.kinematics.scaling import (FLOOR, MarkerProtocol, ScalingError, ScalingSettings, Scaler, distance,
                              estimate_scale)
from exo_core.subject import BUILTIN_SUBJECTS, Subject
from exo_nodes.cli.fit_cmds import joint_rmse, marker_residual_rms_mm, truth_path
from exo_nodes.recordings import MarkerRecording, fit_markers, read_markers

EXO = str(Path(sys.executable).with_name("exo"))
S4 = BUILTIN_SUBJECTS["S4"]
GENERIC_S4 = Subject("S4_generic", S4.mass, S4.height, S4.sex)  # what another lab's recording would give
LEGS = ("r_thigh", "r_shank", "l_thigh", "l_shank")
TRUNK = ("pelvis", "trunk_mid", "trunk_upper")


@pytest.fixture(scope="module")
def protocol() -> MarkerProtocol:
    return MarkerProtocol.load()


@pytest.fixture(scope="module")
def settings() -> ScalingSettings:
    return SessionSettings.load().scaling


def _group_truth() -> dict[str, float]:
    """S4's true length factors against the de Leva model of the same stature and mass."""
    true, generic = build_human(S4).segments, build_human(GENERIC_S4).segments
    factors = {g: {round(true[s].length / generic[s].length, 9) for s in segs} for g, segs in (("legs", LEGS), ("trunk", TRUNK))}
    assert all(len(f) == 1 for f in factors.values())  # one factor per group, as the groups assume
    return {g: f.pop() for g, f in factors.items()}


# ---------------------------------------------------------------------------- the model option

def test_scaled_model_stretches_lengths_keeps_masses_and_scales_inertia():
    generic = build_human(GENERIC_S4)
    scaled = build_human(GENERIC_S4, {"r_thigh": 1.1, "trunk_mid": 0.9})
    for name, s in (("r_thigh", 1.1), ("trunk_mid", 0.9), ("l_thigh", 1.0)):
        a, b = generic.segments[name], scaled.segments[name]
        assert b.length == pytest.approx(s * a.length) and b.mass == a.mass
        assert b.com_along_axis == pytest.approx(s * a.com_along_axis)
        np.testing.assert_allclose(b.inertia, s**2 * a.inertia)
    knee = scaled.frame_positions(scaled.q_neutral(), ["r_shank"])[0]
    hip = scaled.frame_positions(scaled.q_neutral(), ["r_thigh"])[0]
    assert hip[2] - knee[2] == pytest.approx(1.1 * generic.segments["r_thigh"].length)
    assert scaled.model.nq == generic.model.nq and scaled.joint_names == generic.joint_names
    assert scaled.tree.name == "human_S4_generic_scaled" and generic.tree.name == "human_S4_generic"


def test_no_scale_is_the_default_model():
    a, b = build_human(GENERIC_S4), build_human(GENERIC_S4, {})
    assert a.tree.name == b.tree.name
    for ia, ib in zip(a.model.inertias, b.model.inertias):
        np.testing.assert_allclose(ia.toDynamicParameters(), ib.toDynamicParameters())


def test_foot_and_wild_factors_are_refused():
    with pytest.raises(ScaleError, match="r_foot"):
        build_human(GENERIC_S4, {"r_foot": 1.05})
    with pytest.raises(ScaleError, match="outside"):
        build_human(GENERIC_S4, {"r_thigh": 2.0})


def test_scaled_urdf_round_trip(tmp_path):
    scaled = build_human(GENERIC_S4, {s: 1.08 for s in TRUNK})
    other = pin.buildModelFromUrdf(str(scaled.write_urdf(tmp_path / "s.urdf")), pin.JointModelFreeFlyer())
    q = scaled.q_neutral()
    data, data_other = scaled.model.createData(), other.createData()
    pin.framesForwardKinematics(scaled.model, data, q)
    pin.framesForwardKinematics(other, data_other, q)
    head = data.oMf[scaled.model.getFrameId("head")].translation
    np.testing.assert_allclose(data_other.oMf[other.getFrameId("head")].translation, head, atol=1e-9)
    assert pin.computeTotalMass(other) == pytest.approx(S4.mass)


# ---------------------------------------------------------------------------- the measurement math

def test_nominal_centroid_height_by_hand(protocol):
    """Thigh brace centre at neutral: ankle height + shank + (1 - along) x thigh above the floor."""
    h = build_human(GENERIC_S4)
    z = protocol.nominal_centroids(h, ["r_thigh"])["r_thigh"][2]
    seg = h.segments
    along = protocol.clusters["r_thigh"].along
    assert z == pytest.approx(h.geometry.ankle_height + seg["r_shank"].length + (1 - along) * seg["r_thigh"].length)
    assert distance({"r_thigh": np.array([0.3, 0.1, z])}, (FLOOR, "r_thigh")) == z


def test_single_pair_gives_opensims_distance_ratio(protocol):
    """One marker pair, one factor: factor = experimental distance / model distance."""
    generic = build_human(GENERIC_S4)
    points = protocol.nominal_centroids(generic, ["r_thigh", "r_shank"])
    d_model = np.linalg.norm(points["r_thigh"] - points["r_shank"])
    points["r_shank"] = points["r_shank"] - np.array([0.0, 0.0, 0.03])  # 3 cm further down the leg
    settings = ScalingSettings(True, {"r_leg": ("r_thigh", "r_shank")}, (("r_thigh", "r_shank"),), 1.0)
    result = estimate_scale(GENERIC_S4, protocol, settings, points)
    assert result.factors["r_leg"] == pytest.approx((d_model + 0.03) / d_model, rel=1e-9)
    assert result.measurements[0].scaled_m == pytest.approx(d_model + 0.03)


def test_least_squares_recovers_factors_spanning_several_segments(protocol, settings):
    """Centroids exactly where the protocol puts them on a body with known factors: heights that
    span both groups (pelvis, trunk, head, arms) are untangled by the least squares."""
    truth = {"legs": 0.95, "trunk": 1.07}
    body = build_human(GENERIC_S4, {s: truth[g] for g, segs in settings.groups.items() for s in segs})
    centroids = protocol.nominal_centroids(body, list(protocol.clusters))
    result = estimate_scale(GENERIC_S4, protocol, settings, centroids)
    assert result.factors == pytest.approx(truth, abs=1e-9)
    assert set(result.segment_factors) == set(LEGS + TRUNK) and not result.not_scaled
    assert all(m.scaled_m == pytest.approx(m.static_m, abs=1e-9) for m in result.measurements)


def test_standard_errors_follow_the_protocol_tolerance(protocol, settings):
    """Centroid placement noise of sd sigma: the factors' spread matches the stated standard
    errors (and a factor no measurement fixes, or too poorly, is left at 1 with the reason)."""
    rng = np.random.default_rng(3)
    generic = build_human(GENERIC_S4)
    exact = protocol.nominal_centroids(generic, list(protocol.clusters))
    draws = [estimate_scale(GENERIC_S4, protocol, settings,
                            {s: p + rng.normal(0.0, protocol.centroid_tolerance_m, 3) for s, p in exact.items()})
             for _ in range(80)]
    stated = draws[0].standard_errors
    for group in settings.groups:
        spread = np.std([d.factors[group] for d in draws])
        assert 0.75 * stated[group] < spread < 1.3 * stated[group], (group, spread, stated[group])
    head_only = ScalingSettings(True, {"head": ("head",), "arm": ("r_upper_arm",)}, ((FLOOR, "head"),), 0.04)
    result = estimate_scale(GENERIC_S4, protocol, head_only, exact)
    assert "no measurement" in result.not_scaled["arm"] and "standard error" in result.not_scaled["head"]
    assert result.factors == {} and result.segment_factors == {}


def test_unseen_clusters_drop_their_measurements(protocol, settings):
    exact = protocol.nominal_centroids(build_human(GENERIC_S4), list(protocol.clusters))
    del exact["r_thigh"]
    result = estimate_scale(GENERIC_S4, protocol, settings, exact)
    assert result.skipped_measurements == ((FLOOR, "r_thigh"),)
    assert result.factors == pytest.approx({"legs": 1.0, "trunk": 1.0}, abs=1e-9)


@pytest.mark.parametrize("mapping, match", [
    ({"groups": {"feet": ["r_foot"]}}, "not a scalable segment"),
    ({"groups": {"a": ["r_thigh"], "b": ["r_thigh"]}}, "already in group"),
    ({"measurements": [["r_thigh", "floor"]]}, "need"),
])
def test_bad_scaling_settings_are_refused(mapping, match):
    with pytest.raises(ScalingError, match=match):
        ScalingSettings.from_mapping(mapping)


def test_scaling_is_off_by_default(settings):
    assert settings.enabled is False and set(settings.groups) == {"legs", "trunk"}


# ---------------------------------------------------------------------------- the lab's S4

@pytest.fixture(scope="module")
def s4_bag(tmp_path_factory) -> Path:
    bag = tmp_path_factory.mktemp("s4") / "s4_comfort.mcap"
    run = subprocess.run([EXO, "simulate", "chairless_chair", "--subject", "S4", "--out", str(bag), "--duration", "7"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    return bag


@pytest.fixture(scope="module")
def s4_generic(s4_bag) -> MarkerRecording:
    recording = read_markers(s4_bag)
    info = dict(recording.info, subject=dict(recording.info["subject"], id=GENERIC_S4.id))
    return MarkerRecording(info, recording.frames)


def _static_samples(recording: MarkerRecording) -> tuple[list[str], np.ndarray]:
    t0 = recording.frames[0][0]
    frames = [f for f in recording.frames if f[0] - t0 <= 2.0e9]  # calibration window 0-2 s
    labels = sorted({label for _s, ls, _p in frames for label in ls if not label.startswith("exo_")})
    column = {label: i for i, label in enumerate(labels)}
    samples = np.full((len(frames), len(labels), 3), np.nan)
    for k, (_stamp, ls, ps) in enumerate(frames):
        for label, p in zip(ls, ps):
            if label in column:
                samples[k, column[label]] = p
    return labels, samples


def test_scale_factors_recover_s4s_lengths(s4_generic, protocol, settings):
    truth = _group_truth()  # legs 0.944, trunk 1.08
    result = Scaler(GENERIC_S4, protocol, settings).scale(*_static_samples(s4_generic)).result
    for group, true in truth.items():
        assert result.factors[group] == pytest.approx(true, abs=0.02), (group, result.factors, truth)
        assert abs(result.factors[group] - true) < 3 * result.standard_errors[group]
    # On the model that already has S4's proportions, the same trial asks for no scaling.
    own = Scaler(S4, protocol, settings).scale(*_static_samples(s4_generic)).result
    assert own.factors == pytest.approx({"legs": 1.0, "trunk": 1.0}, abs=0.02)


def test_fitting_with_scaling_lowers_the_residual_and_not_the_accuracy(s4_bag, s4_generic):
    base = SessionSettings.load()
    fits = {on: fit_markers(s4_generic, base, scale=on) for on in (False, True)}
    residual = {on: marker_residual_rms_mm(fit) for on, (_h, _r, fit) in fits.items()}
    rmse = {on: joint_rmse(h, fit, truth_path(s4_bag), rec) for on, (h, rec, fit) in fits.items()}
    assert fits[False][2].scaled is None and fits[True][2].scaled is not None
    assert fits[True][0].segments["trunk_mid"].length > fits[False][0].segments["trunk_mid"].length
    # RMS over every marker, the thigh and shank braces included, which the fit weights at 0.2
    # (soft tissue, config/fitting.yaml) and so leaves further off: 8.1 -> 4.4 mm measured.
    assert residual[True] < 0.6 * residual[False], residual
    assert max(rmse[True].values()) <= max(rmse[False].values()), (rmse[True], rmse[False])
    assert np.mean(list(rmse[True].values())) < np.mean(list(rmse[False].values()))


def test_fit_report_scale_flag_reports_factors_and_writes_the_urdf(s4_bag, tmp_path):
    run = subprocess.run([EXO, "fit-report", str(s4_bag), "--seconds", "3", "--scale", "--json", "--out-dir", str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    factors = report["scaling"]["factors"]
    assert set(factors) == {"legs", "trunk"} and all(abs(f - 1.0) < 0.02 for f in factors.values())  # built-in S4
    urdf = Path(report["model_urdf"])
    assert urdf == tmp_path / "human_S4_scaled.urdf" and (tmp_path / "fit_report.json").is_file()
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    knee = model.jointPlacements[model.getJointId("knee_flexion_r")].translation
    assert -knee[2] == pytest.approx(factors["legs"] * build_human(S4).segments["r_thigh"].length, abs=1e-4)
