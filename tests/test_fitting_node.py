"""The kinematic_fitter node in a graph, and `exo fit-report` / `exo bench fit`, on a
synthetic recording (test_fitting_synth: real human model, 1 mm noise, STA, occlusions)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from exo_msgs_py import convert, topics
from exo_msgs_py.marker_cdr import markers_to_cdr
from exo_msgs_py.mcap_io import BagReader, BagWriter
from test_fitting_synth import make_trial

START_NS = 1_700_000_000 * 1_000_000_000
EXO = str(Path(sys.executable).with_name("exo"))


SWAP = ("r_shank_2", "r_thigh_2")  # labels swapped between clusters in some frames


def _seen(trial, k: int) -> np.ndarray:
    return np.isfinite(trial.markers[k]).all(axis=1) | (np.arange(len(trial.labels)) % 2 == 0)


def swapped_frames(trial) -> list[int]:
    """The frames whose SWAP labels are exchanged (every 40th, both markers seen)."""
    both = [trial.labels.index(label) for label in SWAP]
    return [k for k in range(len(trial.time)) if k % 40 == 11 and np.isfinite(trial.markers[k][both]).all()]


def write_recording(path: Path, trial) -> list[int]:
    """info + markers (occluded ones left out or NaN, one stray label, two labels swapped
    between clusters in some frames); truth beside it."""
    info = dict(format="exo-recording/1", scenario="chairless_chair", condition="comfort",
                subject=dict(id="S1", mass=72.0, height=1.76, sex="male"),
                calibration=dict(start=0.0, end=0.9), exo=dict(lower=0.45, upper=0.42))
    stamps = []
    swap_at = set(swapped_frames(trial))
    with BagWriter(path) as writer:
        writer.write(topics.INFO, convert.string_to_msg(yaml.safe_dump(info)), START_NS)
        for k, t in enumerate(trial.time):
            stamp = START_NS + 3_000_000 + int(round(t * 1e9))
            seen = _seen(trial, k)
            labels = [label for label, s in zip(trial.labels, seen) if s]
            positions = trial.markers[k][seen]
            if k in swap_at:
                a, b = (labels.index(label) for label in SWAP)
                labels[a], labels[b] = labels[b], labels[a]
            if k % 50 == 7:  # a label outside the protocol: validation drops it, counted
                labels, positions = labels + ["pelvis_4"], np.vstack([positions, [[0.0, 0.0, 1.0]]])
            writer.write_raw(topics.MARKERS, topics.MARKER_ARRAY, markers_to_cdr(labels, positions, stamp), stamp)
            stamps.append(stamp)
    np.savez(path.with_name(path.name.replace(".mcap", ".truth.npz")), time=trial.time,
             joint_names=np.array(trial.human.joint_names), q=trial.q)
    return stamps


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    trial = make_trial(duration=5.0, noise_m=0.001, sta_m=0.002, sta_rad=0.008, occlusion=0.03, seed=3)
    path = tmp_path_factory.mktemp("fit") / "synth.mcap"
    return trial, path, write_recording(path, trial)


@pytest.mark.ros
def test_node_publishes_every_frame_with_its_stamp_and_accurate_angles(recording, tmp_path):
    from exo_nodes.graph import allocate_domain_id, isolated_env
    from exo_nodes.launcher import Launcher, NodeSpec, default_graph

    trial, bag, stamps = recording
    fitter = NodeSpec("exo_nodes.kinematic_fitter", "kinematic_fitter", subscribes=(topics.MARKERS,),
                      publishes=(topics.HUMAN_JOINTS, topics.MARKERS_FITTED))
    out = tmp_path / "fit.mcap"
    specs = default_graph(bag, out, topics=[topics.HUMAN_JOINTS, topics.MARKERS_FITTED], fast=True,
                          processing=[fitter])
    result = Launcher(specs, out, env=isolated_env(allocate_domain_id()), timeout_s=120).run(in_process=True)
    assert result.ok, result.exit_codes
    summary = result.summary()
    assert summary["lost"] == 0
    notes = summary["notes"]["kinematic_fitter"]
    assert notes["fitted"] == str(len(stamps)) and notes["refined"] == "True"
    # the swapped pair is caught as two outliers in each such frame, and nothing else is
    outliers = {k: v for k, v in notes.items() if k.startswith("outlier:")}
    assert outliers == {f"outlier:{label}": str(len(swapped_frames(trial))) for label in SWAP}
    joints = {}
    written = 0
    for message in BagReader(out, require_info=False).messages(topics=[topics.HUMAN_JOINTS]):
        state = convert.joint_state_from_msg(message.decode())
        assert message.log_time_ns == state.stamp_ns  # log_time = header.stamp
        joints[state.stamp_ns] = state
        written += 1
    assert written == len(stamps)  # a repeated output would collapse in the dict below
    assert sorted(joints) == stamps  # one output per input frame, stamped as it
    names = joints[stamps[0]].names
    assert tuple(names) == trial.human.joint_names
    q = np.array([joints[s].position for s in stamps])
    after = trial.time > 2.0  # live: the offset is refined by then
    truth = np.array([[row[trial.human.idx_q[n]] for n in names] for row in trial.q])
    rmse = np.degrees(np.sqrt(((q[after] - truth[after]) ** 2).mean(axis=0)))
    # Live positions are unfiltered, and this synthetic trial moves every brace on its segment,
    # pelvis and feet too, which config/fitting.yaml weights as bony (the lab's protocol): the
    # worst joint was 1.65 deg with those weights (1.5 or less with the earlier ones, which cost
    # the offline lab fit 0.2 deg). The offline bar (1 deg) is tested on the lab's recordings.
    assert rmse.max() <= 1.8, dict(zip(names, rmse.round(2)))
    fitted = next(BagReader(out, require_info=False).messages(topics=[topics.MARKERS_FITTED])).decode()
    assert {m.text for m in fitted.markers} == set(trial.labels)


def test_fit_report_prints_table_1_and_joint_rmse(recording):
    _trial, bag, _stamps = recording
    run = subprocess.run([EXO, "fit-report", str(bag), "--json"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    report = json.loads(run.stdout)
    assert len(report["clusters"]) == 14
    for row in report["clusters"]:
        assert 0.0 < row["angle_deg"] < 4.0 and 0.0 < row["position_cm"] < 0.5
    assert len(report["joint_rmse_deg"]) == 19
    # config weights (tuned on the lab, see config/fitting.yaml) on the rigid synthetic braces;
    # the 1 deg bar is test_fitting_lab's, on the simulated lab.
    assert max(report["joint_rmse_deg"].values()) <= 1.2, report["joint_rmse_deg"]
    text = subprocess.run([EXO, "fit-report", str(bag)], capture_output=True, text=True, timeout=300)
    assert "avg. angle error" in text.stdout and "knee_flexion_r" in text.stdout


def test_bench_fit_reports_medians_and_the_cold_baseline(recording):
    _trial, bag, _stamps = recording
    run = subprocess.run([EXO, "bench", "fit", str(bag), "--json", "--seconds", "3"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    bench = json.loads(run.stdout)
    assert {"median_ms", "p99_ms", "baseline_median_ms", "ratio"} <= set(bench)
    assert bench["frames"] > 250 and bench["markers"] == 42
    assert bench["baseline_mean_iterations"] > bench["mean_iterations"]


def test_fit_report_names_a_bad_file(tmp_path):
    bad = tmp_path / "not.mcap"
    bad.write_bytes(b"not an mcap")
    run = subprocess.run([EXO, "fit-report", str(bad)], capture_output=True, text=True, timeout=60)
    assert run.returncode == 2 and str(bad) in run.stderr and run.stderr.count("\n") == 1


@pytest.mark.ros
def test_frames_held_for_an_unusable_info_are_counted_drops_at_the_end(monkeypatch: pytest.MonkeyPatch) -> None:
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

    from exo_msgs_py import topics
    from exo_msgs_py.marker_cdr import markers_to_cdr
    from exo_nodes.flow import END, FlowStatus
    from exo_nodes.graph import new_context
    from exo_nodes.kinematic_fitter import KinematicFitter
    from test_graph_helpers import use_graph_env

    use_graph_env(monkeypatch)
    context = new_context([])
    node = KinematicFitter(context, [Parameter("producers", value=["player"])])
    try:
        node._on_info(String(data="subject: {}"))
        for k in range(2):
            node._on_markers(markers_to_cdr(["a"], np.zeros((1, 3)), 1_000 + k))
        node._flow.ends["player"] = FlowStatus("player", END, counts={topics.MARKERS: 2})
        node._check_end()
        assert node._all_drops() == {(topics.INFO, "unusable info"): 1,
                                     (topics.MARKERS, "no usable /recording/info"): 2}
    finally:
        node.destroy_node()
        context.try_shutdown()
