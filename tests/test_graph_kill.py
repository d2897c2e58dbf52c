"""SIGKILL the recorder mid-run: `exo bag repair` recovers every message older than 1 s
before the kill (BagWriter closes a chunk at least every 0.5 s)."""

from __future__ import annotations

import os
import signal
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


def test_repair_recovers_everything_older_than_one_second_before_a_sigkill(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    env = use_graph_env(monkeypatch)
    recording = tmp_path / "five_seconds.mcap"
    write_recording(recording, duration_s=5.0)
    first_ns = next(BagReader(recording).messages()).log_time_ns
    out = tmp_path / "out.mcap"
    launcher = Launcher(default_graph(recording, out, rate=1.0), out, env=env)

    # The sim time at the kill, as the graph's own /clock says it (heard in this process).
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("kill_watch", context=context)
    clock_ns = [0]
    node.create_subscription(Clock, topics.CLOCK, lambda m: clock_ns.__setitem__(0, convert.stamp_to_ns(m.clock)), 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        launcher.start()
        launcher.wait_ready()
        while clock_ns[0] < first_ns + KILL_AFTER_S * NS:
            assert launcher.processes["recorder"].poll() is None
            executor.spin_once(timeout_sec=0.05)
        os.kill(launcher.processes["recorder"].pid, signal.SIGKILL)
        killed_at_ns = clock_ns[0]
    finally:
        launcher.stop()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    assert launcher.processes["recorder"].returncode == -signal.SIGKILL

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
