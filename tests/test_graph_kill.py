"""Stopping the graph mid-run. SIGTERM: the recorder drains, closes a complete bag and writes
its summary. SIGKILL: `exo bag repair` recovers every message older than 1 s before the kill
(BagWriter closes a chunk at least every 0.5 s)."""

from __future__ import annotations

import json
import os
import signal
import time
import subprocess
from pathlib import Path

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock

from exo_msgs_py import convert, topics
from exo_msgs_py.mcap_io import BagReader
from exo_nodes.bench_io import write_recording
from exo_nodes.launcher import Launcher, default_graph
from test_graph_helpers import EXO, stamps_by_topic, use_graph_env

pytestmark = [pytest.mark.ros, pytest.mark.timeout(120)]
NS = 1_000_000_000
KILL_AFTER_S = 2.5  # sim seconds into a 5 s recording, replayed in real time
CLOCK_WAIT_S = 60.0  # bound on waiting for the graph's /clock to get there


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rec") / "five_seconds.mcap"
    write_recording(path, duration_s=5.0)
    return path


def _signal_recorder_mid_run(recording: Path, out: Path, env: dict[str, str], signum: int) -> int:
    """Replay in real time, send `signum` to the recorder KILL_AFTER_S sim seconds in, stop
    the rest; returns the sim time at the signal, as the graph's own /clock said it."""
    first_ns = next(BagReader(recording).messages()).log_time_ns
    launcher = Launcher(default_graph(recording, out, rate=1.0, wait_for=[topics.CLOCK]), out, env=env)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("kill_watch", context=context)
    clock_ns = [0]
    node.create_subscription(Clock, topics.CLOCK, lambda m: clock_ns.__setitem__(0, convert.stamp_to_ns(m.clock)), 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    recorder = None
    try:
        launcher.start()
        launcher.wait_ready()
        recorder = launcher.processes["recorder"]
        deadline = time.monotonic() + CLOCK_WAIT_S  # generous: a loaded machine plays slowly
        while clock_ns[0] < first_ns + KILL_AFTER_S * NS:
            assert recorder.poll() is None, "the recorder exited before the signal"
            assert time.monotonic() < deadline, (
                f"/clock reached {(clock_ns[0] - first_ns) / NS:.2f} s of {KILL_AFTER_S} s "
                f"after {CLOCK_WAIT_S:.0f} s: the player is not playing")
            executor.spin_once(timeout_sec=0.05)
        os.kill(recorder.pid, signum)
        signalled_at_ns = clock_ns[0]
        recorder.wait(timeout=30)
    finally:
        launcher.stop()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    assert recorder.returncode in (-signum, 128 + signum)
    return signalled_at_ns


def test_sigterm_makes_the_recorder_close_a_complete_bag_and_its_summary(
        recording: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out.mcap"
    _signal_recorder_mid_run(recording, out, use_graph_env(monkeypatch), signal.SIGTERM)
    reader = BagReader(out)
    assert not reader.truncated
    written = sum(1 for _ in reader.messages())
    summary = json.loads(out.with_name("out.summary.json").read_text())
    assert summary["interrupted"] is True
    assert 0 < summary["messages_out"] == written < sum(1 for _ in BagReader(recording).messages())


def test_repair_recovers_everything_older_than_one_second_before_a_sigkill(
        recording: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    env = use_graph_env(monkeypatch)
    out = tmp_path / "out.mcap"
    killed_at_ns = _signal_recorder_mid_run(recording, out, env, signal.SIGKILL)
    assert not out.with_name("out.summary.json").exists()

    repaired = tmp_path / "repaired.mcap"
    done = subprocess.run([EXO, "bag", "repair", str(out), str(repaired)], env=env,
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    got = stamps_by_topic(repaired)
    cutoff = killed_at_ns - 1 * NS
    for topic, stamps in stamps_by_topic(recording).items():
        older = [s for s in stamps if s[0] <= cutoff]
        assert older, topic  # the kill came late enough for the check to mean something
        assert got[topic][:len(older)] == older, topic
