"""The lab's soft-tissue artefact moves each skin-mounted brace as one rigid body.

CONTRACT.md (Markers) and seed 001 section 2.1: three markers per segment on a rigid brace.
The skin under a brace slides and turns (Andersen et al. 2012: the cluster artefact is
governed by rigid translations and rotations), the brace itself does not bend; only the
mocap system's per-marker noise changes the measured inter-marker distances.
"""

from __future__ import annotations

from itertools import combinations
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from exo_core.lab.chair import ChairTrialSpec
from exo_core.lab.chair_session import record_chair
from exo_core.lab.effects import Effects
from exo_core.lab.marker_layout import STA_SEGMENTS, draw_artefact, human_layout, rotation_matrices
from exo_core.lab.scenarios import ScenarioRequest
from exo_core.lab.settings import lab_settings
from exo_core.models.human import build_human
from exo_core.subject import BUILTIN_SUBJECTS
from exo_nodes.cli.fit_cmds import joint_rmse
from exo_nodes.recordings import fit_recording
from exo_nodes.cli.sim_cmds import run_simulation

SIDES = {s: (f"hip_flexion_{s}", f"knee_flexion_{s}") for s in ("r", "l")}


def _distances(points: np.ndarray) -> np.ndarray:
    """(..., 3 pairs) distances between the three markers of a cluster (..., 3, 3)."""
    return np.stack([np.linalg.norm(points[..., a, :] - points[..., b, :], axis=-1)
                     for a, b in combinations(range(3), 2)], axis=-1)


def _clusters(labels) -> dict[str, list[int]]:
    """Human cluster name -> its three marker indices (exo plates excluded)."""
    out: dict[str, list[int]] = {}
    for n, label in enumerate(labels):
        if not str(label).startswith("exo_"):
            out.setdefault(str(label).rsplit("_", 1)[0], []).append(n)
    return out


@pytest.fixture(scope="module")
def artefact_case():
    lab = lab_settings()
    human = build_human(BUILTIN_SUBJECTS[lab.chair.default_subject])
    layout = human_layout(human, np.random.default_rng(3), lab.sensors.brace)
    artefact = draw_artefact(layout, SIDES, human.joint_names, lab.sensors.artefact, np.random.default_rng(4))
    seated = np.zeros((1, len(human.joint_names)))  # the low seat's deepest posture
    for s in ("r", "l"):
        seated[0, human.joint_names.index(f"hip_flexion_{s}")] = np.radians(80.0)
        seated[0, human.joint_names.index(f"knee_flexion_{s}")] = np.radians(100.0)
    return layout, artefact, np.vstack([np.zeros_like(seated), 0.5 * seated, seated])


def test_rotation_matrices_are_rotations_by_the_given_vector():
    rotvec = np.array([[0.0, 0.0, np.pi / 2], [0.3, -0.2, 0.1], [0.0, 0.0, 0.0]])
    r = rotation_matrices(rotvec)
    np.testing.assert_allclose(r[0] @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(r @ np.swapaxes(r, 1, 2), np.broadcast_to(np.eye(3), r.shape), atol=1e-15)
    np.testing.assert_allclose(r[1] @ rotvec[1], rotvec[1], atol=1e-15)  # the axis stays
    np.testing.assert_allclose(r[2], np.eye(3))


def test_braces_move_rigidly_by_millimetres_and_not_in_the_static_trial(artefact_case):
    layout, artefact, angles = artefact_case
    local = artefact.local(layout.local, angles)
    np.testing.assert_allclose(local[0], layout.local, rtol=0, atol=1e-15)  # every angle 0: the rest layout
    for members in _clusters(layout.labels).values():
        segment = layout.segments[members[0]]
        np.testing.assert_allclose(_distances(local[:, members]), np.broadcast_to(_distances(layout.local[members]), (3, 3)),
                                   atol=1e-12, err_msg=segment)
        moved_mm = 1000.0 * np.linalg.norm(local[2, members] - layout.local[members], axis=1)
        if segment in STA_SEGMENTS:
            # config/lab.yaml: 2 mm and 1.5 deg per rad of hip and of knee angle, +-50 %
            assert 0.5 < moved_mm.min() and moved_mm.max() < 15.0, (segment, moved_mm)
        else:
            assert moved_mm.max() == 0.0, segment


def test_brace_translation_follows_the_joint_angles_linearly(artefact_case):
    """Kinematics-driven (smooth, correlated with the joint motion): half the angles, half the
    shift of the cluster centre (the rotation is about that centre)."""
    layout, artefact, angles = artefact_case
    local = artefact.local(layout.local, angles)
    for members in artefact.clusters:
        shift = local[:, members].mean(axis=1) - layout.local[members].mean(axis=0)
        np.testing.assert_allclose(shift[1], 0.5 * shift[2], atol=1e-12)
        assert np.linalg.norm(shift[2]) > 1e-4


@pytest.fixture(scope="module")
def chair_high():
    """A short chairless-chair trial (standing, sit-down, 2 s seated) at the seat height and
    seed whose per-marker artefact used to bend the shank brace by ~16 deg."""
    lab = lab_settings()
    spec = ChairTrialSpec(condition="high", subject=BUILTIN_SUBJECTS[lab.chair.default_subject], effects=Effects(),
                          seed=11, duration=7.0)
    return record_chair(spec)[0]


def test_recorded_braces_keep_their_shape_up_to_the_mocap_noise(chair_high):
    truth = chair_high.truth.arrays
    stream = chair_high.streams.streams["/mocap/markers"]
    noise = lab_settings().sensors.markers.noise_m
    true = truth["marker_positions"].astype(float)
    deviations = []
    for name, members in _clusters(truth["marker_labels"]).items():
        d_true = _distances(true[:, members])
        # where the markers really were: rigid up to the truth file's 2^-17 m float32 storage
        np.testing.assert_allclose(d_true, np.broadcast_to(d_true[0], d_true.shape), atol=3e-5, err_msg=name)
        d_meas = _distances(stream.positions[:, members])
        deviations.append((d_meas - d_true[0])[np.isfinite(d_meas).all(axis=1) & stream.present[:, members].all(axis=1)])
    deviations = np.concatenate(deviations).ravel()
    # two independent noisy markers: the distance scatters by sqrt(2) x the per-axis noise
    assert abs(deviations.mean()) < 0.1 * noise
    assert deviations.std() == pytest.approx(np.sqrt(2.0) * noise, rel=0.1)


def test_thigh_and_shank_braces_slide_on_their_bones_when_seated(chair_high):
    """The artefact is there: seated, each thigh/shank brace sits mm away from where the
    static trial put it on its bone, while the pelvis brace does not move on the pelvis."""
    truth = chair_high.truth.arrays
    seated = truth["time"] > 6.0
    true = truth["marker_positions"].astype(float)
    clusters = _clusters(truth["marker_labels"])
    human = build_human(BUILTIN_SUBJECTS[lab_settings().chair.default_subject])
    data = human.model.createData()
    local = truth["human_marker_local"]  # the human markers come first, in this order
    k = int(np.flatnonzero(seated)[0])
    q = human.q_neutral().copy()
    q[:7] = truth["root_q"][k]
    for j, name in enumerate(truth["joint_names"]):
        q[human.idx_q[str(name)]] = truth["q"][k, j]
    pin.framesForwardKinematics(human.model, data, q)
    for name, members in clusters.items():
        pose = data.oMf[human.model.getFrameId(name)]
        on_bone = np.array([pose.act(local[n]) for n in members])
        off_mm = 1000.0 * np.linalg.norm(true[k, members].mean(axis=0) - on_bone.mean(axis=0))
        if name in STA_SEGMENTS:
            assert 0.5 < off_mm < 15.0, (name, off_mm)
        else:
            assert off_mm < 0.05, (name, off_mm)


def test_fit_of_a_seed_that_used_to_fail_is_within_one_degree(tmp_path: Path):
    bag = tmp_path / "high11.mcap"
    run_simulation(ScenarioRequest("chairless_chair", "high", None, Effects(), 11, 8.0), bag)
    human, recording, fit = fit_recording(bag)
    rmse = joint_rmse(human, fit, bag.with_name("high11.truth.npz"), recording)
    assert len(rmse) == len(human.joint_names)
    assert max(rmse.values()) <= 1.0, rmse
