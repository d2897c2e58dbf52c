"""The offline path (issue 12 item 7): `exo offline` runs the fitter's offline pass and the
interface estimator without ROS transport; its estimates equal the graph's where their inputs
are equal.

Graph side: the offline fit's frames are written as the fitter's /exo/pose_fitted next to the
recording's own mats and info, and replayed through player -> interface_estimator -> recorder
(in process). Both sides then hold the same fitted frames; every output of each mat frame that
both estimated must agree."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from exo_msgs_py import convert, topics
from exo_msgs_py.cdr import serialize
from exo_msgs_py.mcap_io import BagReader, BagWriter

pytestmark = [pytest.mark.slow]


@pytest.fixture(scope="module")
def offline(tmp_path_factory):
    from exo_core.lab.effects import Effects
    from exo_core.lab.scenarios import ScenarioRequest
    from exo_core.studies.offline import run_offline
    from exo_nodes.cli.offline_cmds import write_outputs
    from exo_nodes.recordings import read_chair_recording
    from exo_nodes.cli.sim_cmds import run_simulation

    folder = tmp_path_factory.mktemp("offline")
    recording, _, _ = run_simulation(ScenarioRequest("chairless_chair", "comfort", None, Effects(), 5, 6.5),
                                     folder / "comfort.mcap")
    streams, channels = read_chair_recording(recording)
    run = run_offline(streams)
    out = folder / "offline.mcap"
    count = write_outputs(run, out, {"frames_estimated": str(len(run.estimates))})
    return folder, recording, run, out, count


def _by_stamp(path, topic):
    return {convert.header_stamp_ns(m.decode()): m.decode() for m in BagReader(path, require_info=False).messages([topic])}


def _fitted_recording(recording, run, path):
    """The recording's info, mats and plates plus the offline fit as the fitter's /exo/pose_fitted."""
    from exo_core.kinematics.fitted_state import BASE_FRAME, EXO_POSE_TOPIC, pack_pose_state

    human = run.human
    reader = BagReader(recording)
    info = next(reader.messages([topics.INFO]))
    channels = [topics.MAT_RIGHT, topics.MAT_LEFT, *(topics.force_plate_topic(n) for n in ("feet", "exo"))]
    rows = [(m.log_time_ns, m.topic, m.type_name, m.data) for m in reader.messages(channels)]
    for k, stamp in enumerate(run.fit.stamps_ns):
        q, v = run.fit.q[k], run.fit.v[k]
        poses = {BASE_FRAME: pin.XYZQUATToSE3(q[:7]).homogeneous}
        if run.fit.plates[k] is not None:
            poses.update(run.fit.plates[k].poses)
        joints = {n: (float(q[human.idx_q[n]]), float(v[human.idx_v[n]])) for n in human.joint_names}
        names, values, rates = pack_pose_state(poses, v[:6], joints)
        msg = convert.joint_state_to_msg(names, values, rates, stamp_ns=int(stamp))
        rows.append((int(stamp), EXO_POSE_TOPIC, topics.JOINT_STATE, serialize(msg)))
    with BagWriter(path, background_flush=False) as writer:  # stamp order, as a recording is
        writer.write_raw(info.topic, info.type_name, info.data, info.log_time_ns)
        for stamp, topic, type_name, data in sorted(rows, key=lambda r: r[0]):
            writer.write_raw(topic, type_name, data, stamp)
    return path


def test_offline_writes_every_graph_output_once_per_estimated_frame(offline):
    _, recording, run, out, count = offline
    mats = sum(1 for _ in BagReader(recording).messages([topics.MAT_RIGHT]))
    assert len(run.estimates) + sum(run.skipped.values()) + sum(run.failed.values()) == mats
    assert len(run.estimates) >= 0.8 * mats
    stamps = sorted(e.stamp_ns for e in run.estimates)
    for topic in (*(f(s) for s in topics.SIDES for f in (topics.cop_topic, topics.pressure_topic, topics.wrench_topic)),
                  topics.EXO_SUPPORT, topics.MUSCLES, topics.HUMAN_JOINTS):
        messages = list(BagReader(out, require_info=False).messages([topic]))
        assert sorted(convert.header_stamp_ns(m.decode()) for m in messages) == stamps, topic
        assert all(m.log_time_ns == convert.header_stamp_ns(m.decode()) for m in messages), topic
    fitted = list(BagReader(out, require_info=False).messages([topics.HUMAN_JOINTS_FITTED]))
    assert len(fitted) == len(run.fit.stamps_ns)
    total = sum(1 for _ in BagReader(out, require_info=False).messages())
    assert total == count


def test_offline_estimates_equal_the_graphs_on_the_same_fitted_frames(offline):
    from exo_nodes import interface_estimator as ie
    from exo_nodes.launcher import Launcher, NodeSpec, default_graph

    folder, recording, run, out, _ = offline
    fitted = _fitted_recording(recording, run, folder / "fitted.mcap")
    graph_out = folder / "graph.mcap"
    from exo_core.kinematics.fitted_state import EXO_POSE_TOPIC

    estimator = NodeSpec("exo_nodes.interface_estimator", "interface_estimator", {},
                         subscribes=ie.inputs_for(), publishes=ie.OUTPUTS)
    # check="stamps": /exo/pose_fitted is no contract input for the player to validate; the
    # estimator node checks it (and the mats) itself.
    specs = default_graph(fitted, graph_out, list(ie.OUTPUTS), fast=True, check="stamps", processing=[estimator])
    assert EXO_POSE_TOPIC in specs[0].publishes
    result = Launcher(specs, graph_out).run(in_process=True)
    assert result.ok, result.summary()
    graph_support = _by_stamp(graph_out, topics.EXO_SUPPORT)
    graph_moments = _by_stamp(graph_out, topics.HUMAN_JOINTS)
    graph_cop = _by_stamp(graph_out, topics.cop_topic("right"))
    common = [e for e in run.estimates if e.stamp_ns in graph_support]
    assert len(common) >= 0.95 * len(run.estimates)
    worst_force = worst_moment = worst_cop = 0.0
    for e in common:
        force, _ = convert.wrench_from_msg(graph_support[e.stamp_ns])
        worst_force = max(worst_force, float(np.max(np.abs(force - e.support.force))))
        moments = np.asarray(graph_moments[e.stamp_ns].effort)
        worst_moment = max(worst_moment, float(np.max(np.abs(moments - e.joint_moments))))
        cop = convert.point_from_msg(graph_cop[e.stamp_ns])
        if np.all(np.isfinite(cop[:2])):
            worst_cop = max(worst_cop, float(np.max(np.abs(cop - e.pads["right"].cop))))
    # Same inputs, same code: equal to the solver's tolerance (warm starts may differ where the
    # node estimated a frame the offline path skipped).
    assert worst_force < 0.05, worst_force  # N, of ~500 N supported
    assert worst_moment < 0.05, worst_moment  # N m
    assert worst_cop < 1e-4, worst_cop  # m
    summary = json.dumps(result.summary())
    assert "interrupted\": true" not in summary


def test_estimates_over_two_processes_equal_the_sequential_ones(offline):
    # Time chunks over forked processes: every paired frame once, in stamp order, and each
    # estimate equal to the one-process pass to the solver's tolerance (only the warm start of
    # the second chunk's first frame differs, and the warm start changes steps, not solutions).
    from collections import Counter

    from exo_core.estimation.estimator import EstimatorSettings, InterfaceEstimator
    from exo_core.studies.offline import estimate_in_parallel

    _, _, run, _, _ = offline
    assert len(run.inputs) >= 100  # at least two chunks of MIN_FRAMES_PER_CHUNK
    runs = {}
    for workers in (1, 2):
        failed: Counter = Counter()
        estimator = InterfaceEstimator(run.human, EstimatorSettings.from_config())
        runs[workers] = (estimate_in_parallel(estimator, list(run.inputs), failed, workers), failed)
    (one, failed_one), (two, failed_two) = runs[1], runs[2]
    assert failed_one == failed_two
    assert [e.stamp_ns for e in two] == [e.stamp_ns for e in one]
    assert [e.stamp_ns for e in one] == sorted(e.stamp_ns for e in one)
    for a, b in zip(one, two):
        assert np.max(np.abs(a.support.force - b.support.force)) < 1e-3  # N, of ~500 N
        assert np.max(np.abs(a.joint_moments - b.joint_moments)) < 1e-3  # N m
        assert a.diagnostics.status == b.diagnostics.status


_REAL_CHUNK = None


def _dying_on_the_first_chunk(lo, hi):
    """The pool's task, patched: the worker given the first chunk ends its process."""
    import os

    if lo == 0:
        os._exit(3)
    return _REAL_CHUNK(lo, hi)


def test_chunks_of_a_worker_that_died_are_estimated_by_the_parent(offline, monkeypatch):
    # The forked workers inherit the patched task (a module-level function, so the pool can
    # name it). The run must still give every frame once, in order, equal to one process.
    from collections import Counter

    from exo_core.estimation.estimator import EstimatorSettings, InterfaceEstimator
    from exo_core.studies import offline as offline_module

    global _REAL_CHUNK
    _, _, run, _, _ = offline
    _REAL_CHUNK = offline_module._estimate_chunk
    monkeypatch.setattr(offline_module, "_estimate_chunk", _dying_on_the_first_chunk)
    failed: Counter = Counter()
    estimator = InterfaceEstimator(run.human, EstimatorSettings.from_config())
    out = offline_module.estimate_in_parallel(estimator, list(run.inputs), failed, 2)
    one = offline_module.estimate_frames(InterfaceEstimator(run.human, EstimatorSettings.from_config()),
                                         list(run.inputs), Counter())
    assert [e.stamp_ns for e in out] == [e.stamp_ns for e in one]
    for a, b in zip(one, out):
        assert np.max(np.abs(a.support.force - b.support.force)) < 1e-3
