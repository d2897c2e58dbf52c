"""Fitting on the simulated lab (exo_core.lab via `exo simulate`): 1 mm noise, soft-tissue
artefact on thigh and shank, occlusions, braces of random shape and placement; the truth file
beside the bag."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from exo_msgs_py import convert, topics
from exo_msgs_py.mcap_io import BagReader
from exo_core.kinematics.fit_session import SessionSettings
from exo_core.kinematics.gap_fill import GapFillSettings
from exo_nodes.cli.fit_cmds import joint_rmse
from exo_nodes.recordings import MarkerRecording, fit_markers, fit_recording, read_markers

EXO = str(Path(sys.executable).with_name("exo"))


@pytest.fixture(scope="module")
def lab_bag(tmp_path_factory) -> Path:
    bag = tmp_path_factory.mktemp("lab") / "comfort.mcap"
    run = subprocess.run([EXO, "simulate", "chairless_chair", "--condition", "comfort", "--out", str(bag),
                          "--duration", "9"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    return bag


def test_joint_rmse_within_one_degree_on_the_lab_recording(lab_bag):
    run = subprocess.run([EXO, "fit-report", str(lab_bag), "--json"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    rmse = report["joint_rmse_deg"]
    assert len(rmse) == 19
    assert max(rmse.values()) <= 1.0, rmse
    assert len(report["clusters"]) == 14  # every cluster calibrated, rarely seen markers too
    assert all(row["position_cm"] < 1.0 for row in report["clusters"])


def test_a_foot_marker_gap_is_bridged_by_its_brace(lab_bag):
    """A foot marker hidden for 0.6 s while seated: without the fill the foot cluster loses its
    orientation term and the ankle follows the shank brace, which slides on the bone; with the
    fill (exo_core.kinematics.gap_fill) the ankle is as good as with the marker seen."""
    recording = read_markers(lab_bag)
    start = recording.frames[0][0]

    def in_gap(stamp: int) -> bool:
        return 6.0 <= (stamp - start) / 1e9 < 6.6

    hidden = []
    for stamp, labels, positions in recording.frames:
        keep = [i for i, label in enumerate(labels) if not (in_gap(stamp) and label == "l_foot_2")]
        hidden.append((stamp, tuple(labels[i] for i in keep), positions[keep]))
    truth = lab_bag.with_name(lab_bag.stem + ".truth.npz")
    base = SessionSettings.load()

    def ankle_error_in_gap(frames, fill: bool) -> float:
        settings = dataclasses.replace(base, gap_fill=GapFillSettings(enabled=fill))
        human, _rec, fit = fit_markers(MarkerRecording(recording.info, frames), settings)
        keep = [i for i, stamp in enumerate(fit.stamps_ns) if in_gap(int(stamp))]
        window = dataclasses.replace(fit, stamps_ns=fit.stamps_ns[keep], q=fit.q[keep])
        return joint_rmse(human, window, truth, recording)["ankle_dorsiflexion_l"]

    seen = ankle_error_in_gap(recording.frames, True)
    with_fill, without = ankle_error_in_gap(hidden, True), ankle_error_in_gap(hidden, False)
    assert with_fill <= seen + 0.3 and without > with_fill + 1.0, (seen, with_fill, without)


def test_seat_pad_poses_from_the_plate_markers(lab_bag):
    _human, recording, fit = fit_recording(lab_bag)
    truth = np.load(lab_bag.with_name(lab_bag.stem + ".truth.npz"))
    errors_mm, errors_deg = [], []
    times = truth["time"]  # s after the trial start; markers are stamped at these instants
    start_ns = recording.frames[0][0] - int(round(times[0] * 1e9))
    for stamp, plates in zip(fit.stamps_ns, fit.plates):
        if plates is None or "exo_r_seat" not in plates.poses:
            continue
        k = int(np.argmin(np.abs(times - (stamp - start_ns) / 1e9)))
        pose = plates.poses["exo_r_seat"]
        errors_mm.append(1000 * np.linalg.norm(pose[:3, 3] - truth["pad_origin_right"][k]))
        errors_deg.append(np.degrees(np.linalg.norm(pin.log3(truth["pad_rotation_right"][k].T @ pose[:3, :3]))))
    assert len(errors_mm) > 0.8 * len(fit.plates)
    assert np.median(errors_mm) < 3.0 and np.median(errors_deg) < 2.0, (np.median(errors_mm), np.median(errors_deg))


@pytest.mark.ros
def test_node_on_the_lab_recording(lab_bag, tmp_path):
    """The live node (causal, unfiltered positions, offset refined on the fly) on the lab bag:
    one output per frame with its stamp; seated-phase RMSE within 3 deg (measured 2.5 deg, in
    lumbar bending, with the lab's rigid-brace soft-tissue artefact; the offline report's bar
    is 1 deg)."""
    from exo_nodes.graph import allocate_domain_id, isolated_env
    from exo_nodes.launcher import Launcher, NodeSpec, wire

    out = tmp_path / "fit.mcap"
    played = [topics.INFO, topics.MARKERS]  # the fitter's inputs only: plates and mats would just slow the test
    specs = wire([
        NodeSpec("exo_nodes.player", "player", {"bag": str(lab_bag), "fast": True, "topics": played},
                 publishes=tuple(played)),
        NodeSpec("exo_nodes.kinematic_fitter", "kinematic_fitter", subscribes=(topics.MARKERS,),
                 publishes=(topics.HUMAN_JOINTS,)),
        NodeSpec("exo_nodes.recorder", "recorder", {"out": str(out), "topics": [topics.HUMAN_JOINTS]},
                 subscribes=(topics.HUMAN_JOINTS,)),
    ])
    result = Launcher(specs, out, env=isolated_env(allocate_domain_id()), timeout_s=180).run(in_process=True)
    assert result.ok, result.exit_codes
    inputs = [m.log_time_ns for m in BagReader(lab_bag).messages(topics=[topics.MARKERS])]
    states = [convert.joint_state_from_msg(m.decode()) for m in BagReader(out, require_info=False).messages()]
    assert [s.stamp_ns for s in states] == inputs
    truth = np.load(lab_bag.with_name(lab_bag.stem + ".truth.npz"))
    names = [str(n) for n in truth["joint_names"]]
    q = np.array([[dict(zip(s.names, s.position))[n] for n in names] for s in states])
    seated = truth["time"] > 6.0  # after the refinements
    rmse = np.degrees(np.sqrt(((q[seated] - truth["q"][seated]) ** 2).mean(axis=0)))
    assert rmse.max() <= 3.0, dict(zip(names, rmse.round(2)))
    notes = result.summary()["notes"]["kinematic_fitter"]
    assert notes["fitted"] == str(len(inputs)) and notes["refined"] == "True"
