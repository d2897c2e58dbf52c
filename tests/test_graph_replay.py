"""The real graph, headless: player -> recorder replays a recording without losing or altering
a message, in separate processes (through `exo run`) and in one process; a plain rclpy
subscriber outside the suite hears the graph live."""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import Image

from exo_msgs_py import convert, topics
from exo_msgs_py.mcap_io import BagReader
from exo_nodes.bench_io import write_recording
from exo_nodes.flow import drop_key
from exo_nodes.launcher import Launcher, default_graph
from test_graph_helpers import EXO, assert_same_stream, graph_env, use_graph_env

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "two_seconds.mcap"
    write_recording(path, duration_s=2.0)
    return path


def _summary(out: Path) -> dict:
    return json.loads(out.with_name(out.stem + ".summary.json").read_text())


def test_exo_run_in_separate_processes_keeps_every_message_and_stamp(recording: Path, tmp_path: Path) -> None:
    out = tmp_path / "out.mcap"
    done = subprocess.run([EXO, "run", str(recording), "--out", str(out), "--fast", "--graph", "none"],
                          env=graph_env(), capture_output=True, text=True, timeout=100)
    assert done.returncode == 0, done.stderr + done.stdout
    assert_same_stream(recording, out)
    summary = _summary(out)
    n_in = sum(1 for _ in BagReader(recording).messages())
    assert summary["messages_in"] == summary["messages_out"] == n_in
    assert summary["lost"] == 0 and summary["dropped"] == {}
    assert all(c["expected"] == c["received"] == c["written"] for c in summary["topics"].values())
    assert summary["notes"]["player"]["input_truncated"] == "false"


def test_in_process_graph_keeps_every_message_and_stamp(recording: Path, tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    env = use_graph_env(monkeypatch)
    out = tmp_path / "out.mcap"
    result = Launcher(default_graph(recording, out, fast=True), out, env=env).run(in_process=True)
    assert result.ok, result.exit_codes
    assert_same_stream(recording, out)
    assert result.summary()["lost"] == 0


def test_a_plain_rclpy_node_hears_the_graph_live_and_its_drops_reach_the_summary(
        recording: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Not part of the suite, no flow control: it subscribes /pressure_mat/right while
    `exo run` replays in real time, and gets every frame of the recording, in order (the
    replay waits for it: --wait-for-subscriber, as for a viewer). It also
    publishes drop counters on /diagnostics, as the compute nodes do: the recorder merges
    them into the run summary.

    Ordering, not timing: --wait-for-subscriber holds the replay until the player is matched
    with this node's mat subscription, but says nothing about this node's /diagnostics
    publisher and the recorder. On a busy machine discovery matched those two after the 2 s
    replay had ended, and the drops never reached the summary (KeyError 'outsider'). So the
    mat subscription, the replay's start signal, is created only once the recorder is matched
    on /diagnostics."""
    env = use_graph_env(monkeypatch)
    expected = [m.log_time_ns for m in BagReader(recording).messages([topics.MAT_RIGHT])]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("outsider", context=context)
    heard: list[int] = []
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    diagnostics = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, topics.qos_for(topics.DIAGNOSTICS))
    report = convert.diagnostics_to_msg(
        [convert.node_status("outsider", {drop_key(topics.MAT_RIGHT, "unpaired"): 3})], 0)
    node.create_timer(0.05, lambda: diagnostics.publish(report))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    out = tmp_path / "out.mcap"
    run = subprocess.Popen([EXO, "run", str(recording), "--out", str(out), "--rate", "1", "--graph", "none",
                            "--wait-for-subscriber", topics.MAT_RIGHT], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 100.0  # bounded: a stuck graph is a failure, not a hang
        while diagnostics.get_subscription_count() == 0 and run.poll() is None:  # the recorder
            if time.monotonic() > deadline:
                run.kill()
                pytest.fail("the recorder never subscribed to /diagnostics within 100 s")
            executor.spin_once(timeout_sec=0.05)
        node.create_subscription(Image, topics.MAT_RIGHT,
                                 lambda msg: heard.append(convert.stamp_to_ns(msg.header.stamp)), qos)
        while run.poll() is None:
            if time.monotonic() > deadline:
                run.kill()
                pytest.fail("exo run did not finish within 100 s")
            executor.spin_once(timeout_sec=0.05)
        # What reached this process before the player exited may not be taken yet.
        drained = time.monotonic() + 10.0
        while len(heard) < len(expected) and time.monotonic() < drained:
            executor.spin_once(timeout_sec=0.05)
    finally:
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    assert run.returncode == 0, run.stdout.read()
    assert heard == expected
    assert _summary(out)["dropped"]["outsider"] == {topics.MAT_RIGHT: {"unpaired": 3}}


@pytest.mark.timeout(60)
def test_in_process_graph_ends_when_the_player_gives_up_waiting(recording: Path, tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """A viewer that never comes: the player fails its ready time-out, and the recorder, which
    was ready, still hears END, closes its bag and the one-process graph ends (it hung)."""
    env = use_graph_env(monkeypatch)
    out = tmp_path / "out.mcap"
    specs = default_graph(recording, out, fast=True, wait_for=[topics.MAT_RIGHT])
    specs[0].parameters["ready_timeout_s"] = 1.0
    result = Launcher(specs, out, env=env).run(in_process=True)
    assert result.exit_codes["player"] == 1 and result.exit_codes["recorder"] == 0
    summary = _summary(out)
    assert summary["messages_out"] == 0 and summary["lost"] == 0


@pytest.mark.timeout(60)
def test_in_process_graph_honours_the_launcher_time_out(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """--timeout stops a one-process graph too: the recorder closes an interrupted bag."""
    recording = tmp_path / "long.mcap"
    write_recording(recording, duration_s=30.0)
    env = use_graph_env(monkeypatch)
    out = tmp_path / "out.mcap"
    Launcher(default_graph(recording, out, rate=1.0), out, env=env, timeout_s=2.0).run(in_process=True)
    summary = _summary(out)
    assert summary["interrupted"] is True
    assert 0 <= summary["messages_out"] < sum(1 for _ in BagReader(recording).messages())


def test_fast_replay_reads_only_heard_channels_and_counts_the_rest(recording: Path, tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    env = use_graph_env(monkeypatch)
    out = tmp_path / "out.mcap"
    result = Launcher(default_graph(recording, out, topics=[topics.MARKERS], fast=True), out, env=env).run(in_process=True)
    assert result.ok, result.exit_codes
    summary = _summary(out)
    counts = BagReader(recording).topics
    assert summary["topics"][topics.MARKERS]["written"] == counts[topics.MARKERS].count
    notes = summary["notes"]["player"]
    unheard = {k[len("unheard:"):]: int(v) for k, v in notes.items() if k.startswith("unheard:")}
    expected = {t: info.count for t, info in counts.items() if t not in (topics.MARKERS, topics.INFO)}  # info is latched: always sent
    assert unheard == expected and sum(expected.values()) > 0
