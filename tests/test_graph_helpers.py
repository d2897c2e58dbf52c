"""Shared helpers of the graph tests (tests/test_graph_*.py), plus checks of the helpers the
graph itself relies on that need no running graph: CDR stamp reading, the flow messages,
the launcher's wiring.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from exo_msgs_py import convert, topics
from exo_msgs_py.marker_cdr import markers_from_cdr, markers_to_cdr
from exo_msgs_py.mcap_io import BagReader
from exo_msgs_py.samples import sample_messages
from exo_nodes.flow import END, READY, FlowStatus, parse_drop_key
from exo_nodes.graph import GraphError, StampReader, allocate_domain_id, isolated_env
from exo_nodes.launcher import NodeSpec, wire

EXO = str(Path(sys.executable).with_name("exo"))
PY_SPY = Path(sys.executable).with_name("py-spy")


def stuck_graph_report(launcher_pid: int, out: Path, tail: int = 15) -> str:
    """What a graph that did not finish was doing, for the failure message: each node log's
    last lines and, with py-spy in the venv, every node process's Python stacks (a CI run
    that hangs is then diagnosable from its output alone). Call before killing the launcher."""
    parts = []
    for log in sorted(out.parent.glob(f"{out.stem}.*.log")):
        lines = log.read_text(errors="replace").splitlines()
        parts.append(f"--- {log.name} (last {tail} of {len(lines)} lines)\n" + "\n".join(lines[-tail:]))
    children = Path(f"/proc/{launcher_pid}/task/{launcher_pid}/children")
    pids = [launcher_pid] + [int(p) for p in (children.read_text().split() if children.exists() else [])]
    for pid in pids if PY_SPY.exists() else []:
        dump = subprocess.run([str(PY_SPY), "dump", "--pid", str(pid)], capture_output=True, text=True, timeout=30)
        parts.append(f"--- py-spy dump {pid}\n{dump.stdout}{dump.stderr}")
    return "\n".join(parts)


def graph_env() -> dict[str, str]:
    """An environment of its own for one test graph: unique domain, localhost discovery."""
    return isolated_env(allocate_domain_id())


def use_graph_env(monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """The same, applied to this process (for in-process graphs and test subscribers)."""
    env = graph_env()
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"):
        monkeypatch.setenv(key, env[key])
    return env


def stamps_by_topic(path: Path) -> dict[str, list[tuple[int, int | None]]]:
    """topic -> [(log_time_ns, header stamp ns or None)] in file order."""
    out: dict[str, list[tuple[int, int | None]]] = {}
    for message in BagReader(path).messages():
        if message.type_name == topics.MARKER_ARRAY:
            stamp = markers_from_cdr(message.data).stamp_ns
        else:
            stamp = convert.header_stamp_ns(message.decode())
        out.setdefault(message.topic, []).append((message.log_time_ns, stamp))
    return out


def assert_same_stream(src: Path, dst: Path) -> None:
    """Counts in = out per topic, log_time and header stamps unchanged, order kept."""
    expected, got = stamps_by_topic(src), stamps_by_topic(dst)
    assert sorted(got) == sorted(expected)
    for topic, stamps in expected.items():
        assert len(got[topic]) == len(stamps), topic
        assert got[topic] == stamps, topic


# --- checks that need no graph ----------------------------------------------------------------
@pytest.mark.parametrize("sample", sample_messages(), ids=lambda s: s.topic)
def test_stamp_reader_reads_the_header_stamp_from_cdr(sample) -> None:
    type_name = f"{type(sample.msg).__module__.split('.')[0]}/msg/{type(sample.msg).__name__}"
    got = StampReader().stamp_ns(type_name, serialize_message(sample.msg))
    expected = convert.header_stamp_ns(sample.msg)
    if type_name == topics.CLOCK_TYPE:
        expected = sample.stamp_ns
    assert got == expected


def test_stamp_reader_reads_marker_cdr_and_knows_an_empty_array_has_none() -> None:
    labels = ["pelvis_1", "pelvis_2"]
    cdr = markers_to_cdr(labels, np.zeros((2, 3)), 1_234_567_890_123)
    reader = StampReader()
    assert reader.stamp_ns(topics.MARKER_ARRAY, cdr) == 1_234_567_890_123
    assert reader.stamp_ns(topics.MARKER_ARRAY, markers_to_cdr([], np.zeros((0, 3)), 5)) is None


def test_flow_status_round_trip_keeps_counts_drops_and_notes() -> None:
    status = FlowStatus(node="player", kind=END, counts={"/force_plate/feet": 7},
                        drops={("/pressure_mat/right", "invalid height x width"): 2},
                        notes={"input_truncated": "true"})
    back = FlowStatus.from_msg(status.to_msg())
    assert back == status
    ready = FlowStatus(node="recorder", kind=READY, counts={"/a": 0}, notes={"match:/clock": "0"})
    assert FlowStatus.from_msg(ready.to_msg()) == ready


def test_parse_drop_key_splits_at_the_end_of_the_topic() -> None:
    assert parse_drop_key("drop:/force_plate/feet:stamp went backwards") == ("/force_plate/feet", "stamp went backwards")
    assert parse_drop_key("drop:/a/b:reason: with colon") == ("/a/b", "reason: with colon")
    assert parse_drop_key("sent:/a") is None


def test_wire_sets_consumers_and_producers_from_topics() -> None:
    player = NodeSpec("m.player", "player", publishes=("/in",))
    fitter = NodeSpec("m.fitter", "fitter", subscribes=("/in",), publishes=("/mid",))
    recorder = NodeSpec("m.recorder", "recorder", subscribes=("/in", "/mid"))
    wired = {s.name: s.parameters for s in wire([player, fitter, recorder], run_id="42-1")}
    assert wired["player"]["consumers"] == ["fitter", "recorder"]
    assert wired["fitter"] == {"consumers": ["recorder"], "producers": ["player"], "run_id": "42-1"}
    assert wired["recorder"]["producers"] == ["player", "fitter"]
    assert {p["run_id"] for p in wired.values()} == {"42-1"}  # one graph, one run
    again = {s.parameters["run_id"] for s in wire([player, fitter, recorder])}
    assert len(again) == 1 and again != {"42-1"}  # a new graph gets a run id of its own


def test_allocated_domains_are_valid_and_distinct() -> None:
    ids = {allocate_domain_id() for _ in range(20)}
    assert len(ids) == 20
    assert all(0 <= d <= 101 or 215 <= d <= 232 for d in ids)
    before = dict(os.environ)
    env = isolated_env(7)
    assert env["ROS_DOMAIN_ID"] == "7" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert dict(os.environ) == before  # a copy: the process environment is left alone


def test_allocated_domains_stay_distinct_when_other_graphs_hold_some(monkeypatch) -> None:
    # seen in a run beside other suites: a held start domain made two calls in a row return
    # the same free neighbour
    import exo_nodes.domains as domains

    monkeypatch.setattr(domains, "domain_is_free", lambda d: d % 3 == 0)
    ids = [allocate_domain_id(seed=5) for _ in range(20)]
    assert len(set(ids)) == 20 and all(d % 3 == 0 for d in ids)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_bag_sink_counts_a_failed_write_and_refuses_to_wait_on_a_dead_writer(tmp_path: Path) -> None:
    from exo_nodes.recorder import BagSink

    good = serialize_message(convert.string_to_msg("x"))
    sink = BagSink(str(tmp_path / "a.mcap"), max_queued=4)
    sink.put(topics.INFO, "std_msgs/msg/String", good, 1_000)
    sink.put(topics.INFO, "sensor_msgs/msg/Image", good, 2_000)  # second type on a channel: fails
    sink.close()
    assert sink.written == {topics.INFO: 1}
    assert sink.failed == {(topics.INFO, "write failed: ValueError"): 1}

    dead = BagSink(str(tmp_path / "b.mcap"), max_queued=1)

    def broken(*_args) -> None:
        raise RuntimeError("bookkeeping bug")

    dead._note_batch = broken  # the writer thread dies on its first batch
    dead.put(topics.INFO, "std_msgs/msg/String", good, 1_000)
    dead._thread.join(30)
    assert not dead._thread.is_alive()
    dead.put(topics.INFO, "std_msgs/msg/String", good, 2_000)  # fills the queue
    with pytest.raises(RuntimeError, match="writer thread stopped"):
        dead.put(topics.INFO, "std_msgs/msg/String", good, 3_000)  # used to wait forever
    dead._writer.close()


@pytest.mark.ros
def test_recorder_notes_stampless_messages_written_without_a_clock(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import json

    from rclpy.parameter import Parameter

    from exo_nodes.graph import new_context
    from exo_nodes.recorder import Recorder, summary_path

    use_graph_env(monkeypatch)
    out = tmp_path / "out.mcap"
    context = new_context([])
    node = Recorder(context, [Parameter("out", value=str(out)), Parameter("topics", value=[topics.INFO])])
    try:
        from exo_msgs_py.samples import INFO_YAML

        node._handler(topics.INFO, "std_msgs/msg/String")(serialize_message(convert.string_to_msg(INFO_YAML)))
        node._close_recording(interrupted=True)
    finally:
        node.destroy_node()
        context.try_shutdown()
    summary = json.loads(summary_path(out).read_text())
    assert summary["messages_out"] == 1 and summary["interrupted"] is True
    assert summary["notes"]["recorder"] == {"written_with_stamp_0": "1"}
    assert [m.log_time_ns for m in BagReader(out, require_info=False).messages()] == [0]


# --- domains: a free one per launch unless the user chose -------------------------------------
def test_leased_domains_are_distinct_valid_and_freed_on_release(tmp_path: Path) -> None:
    from exo_nodes.domains import lease_domain
    from exo_nodes.graph import DOMAIN_RANGES

    first, second = lease_domain(env={}, lock_dir=tmp_path), lease_domain(env={}, lock_dir=tmp_path)
    try:
        assert first.domain != second.domain
        assert all(any(d.domain in r for r in DOMAIN_RANGES) for d in (first, second))
        assert first.env({})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        assert first.env({})["ROS_DOMAIN_ID"] == str(first.domain)
        taken = first.domain
        first.release()
        # Freed: with every other domain locked, the next lease gets exactly that one.
        held = [lease_domain(env={}, lock_dir=tmp_path) for _ in range(sum(len(r) for r in DOMAIN_RANGES) - 1)]
        assert taken in {h.domain for h in held}
        with pytest.raises(GraphError, match="no free ROS domain"):
            lease_domain(env={}, lock_dir=tmp_path)
        for h in held:
            h.release()
    finally:
        second.release()


def test_a_killed_holder_leaves_no_stale_domain_lock(tmp_path: Path) -> None:
    import subprocess
    import time

    holder = subprocess.Popen([sys.executable, "-c",
                               "import sys, time; from pathlib import Path; from exo_nodes.domains import lease_domain;"
                               f"l = lease_domain(env={{}}, lock_dir=Path({str(tmp_path)!r})); print(l.domain, flush=True);"
                               "time.sleep(60)"], stdout=subprocess.PIPE, text=True)
    try:
        domain = int(holder.stdout.readline())
        assert domain not in _leasable(tmp_path)  # held while it lives
    finally:
        holder.kill()
        holder.wait()
    time.sleep(0.1)
    assert domain in _leasable(tmp_path)  # the kernel dropped the flock


def _leasable(lock_dir: Path) -> set[int]:
    """Every domain that can be leased now (each lease released at once)."""
    from exo_nodes.domains import _try_lock
    from exo_nodes.graph import DOMAIN_RANGES

    free = set()
    for d in (d for r in DOMAIN_RANGES for d in r):
        lock = _try_lock(d, lock_dir)
        if lock is not None:
            free.add(d)
            lock.close()
    return free


def test_the_users_domain_is_kept_and_a_bad_one_refused() -> None:
    from exo_nodes.domains import lease_domain

    lease = lease_domain(env={"ROS_DOMAIN_ID": "42", "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert (lease.domain, lease.chosen_by_user) == (42, True)
    assert lease.env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET"
    assert lease_domain(7, env={"ROS_DOMAIN_ID": "42"}).domain == 7  # --domain wins
    with pytest.raises(GraphError, match="outside the valid ranges"):
        lease_domain(150, env={})
    with pytest.raises(GraphError, match="not a number"):
        lease_domain(env={"ROS_DOMAIN_ID": "seven"})


def test_flow_messages_of_another_run_are_ignored_and_the_newer_graph_stops() -> None:
    """RunFilter without a graph: a stand-in node with the parameter API and finish()."""
    from diagnostic_msgs.msg import DiagnosticStatus

    from exo_nodes.flow import RunFilter

    class FakeNode:
        def __init__(self, run: str) -> None:
            self.run, self.finished_with, self.lines = run, None, []

        def has_parameter(self, _name: str) -> bool:
            return True

        def get_parameter(self, _name: str):
            return type("P", (), {"value": self.run})()

        def get_logger(self):
            lines = self.lines
            return type("L", (), {"error": lambda _s, m: lines.append(m), "warning": lambda _s, m: lines.append(m)})()

        def finish(self, code: int) -> None:
            self.finished_with = code

    older, newer = FakeNode("100-1"), FakeNode("200-2")
    older_filter, newer_filter = RunFilter(older), RunFilter(newer)
    from_older = DiagnosticStatus(name="player", message="READY", hardware_id=older_filter.hardware_id)
    from_newer = DiagnosticStatus(name="player", message="READY", hardware_id=newer_filter.hardware_id)
    assert older_filter.accepts(from_older) and newer_filter.accepts(from_newer)
    assert not older_filter.accepts(from_newer) and not older_filter.accepts(from_newer)
    assert older.finished_with is None and len(older.lines) == 1 and "ignored" in older.lines[0]  # one line
    assert not newer_filter.accepts(from_older)
    assert newer.finished_with == RunFilter.FOREIGN_EXIT and "this graph stops" in newer.lines[0]


def test_a_users_domain_is_never_picked_as_free_while_a_graph_runs_on_it(tmp_path):
    from exo_nodes.domains import lease_domain

    with lease_domain(requested=42, env={}, lock_dir=tmp_path) as mine, \
            lease_domain(requested=42, env={}, lock_dir=tmp_path) as also_mine:  # a user's domain is shared
        assert mine.domain == also_mine.domain == 42
        from exo_nodes.graph import DOMAIN_RANGES, GraphError

        leases = [lease_domain(env={}, lock_dir=tmp_path) for _ in range(sum(len(r) for r in DOMAIN_RANGES) - 1)]
        assert 42 not in {lease.domain for lease in leases}  # every other domain, never the user's
        with pytest.raises(GraphError):
            lease_domain(env={}, lock_dir=tmp_path)
        for lease in leases:
            lease.release()


def test_a_test_graphs_domain_passes_over_one_a_graph_holds(tmp_path, monkeypatch):
    from exo_nodes import domains
    from exo_nodes.graph import allocate_domain_id

    import itertools

    from exo_nodes import graph

    monkeypatch.setattr(domains, "LOCK_DIR", tmp_path)
    monkeypatch.setattr(graph, "_domain_counter", itertools.count())
    first = allocate_domain_id(seed=5)
    with domains.lease_domain(requested=first, env={}, lock_dir=tmp_path):  # a user's graph on it
        assert not domains.domain_is_free(first, tmp_path)
        monkeypatch.setattr(graph, "_domain_counter", itertools.count())
        assert allocate_domain_id(seed=5) != first
    assert domains.domain_is_free(first, tmp_path)


def test_the_log_follower_passes_on_warnings_and_errors_once_and_whole(tmp_path: Path) -> None:
    """What exo run echoes of its nodes' logs: every new non-INFO line once, a line only when
    it is whole (a log written mid-line holds it back until its newline), per node."""
    from exo_nodes.launcher import LogFollower

    player, recorder = tmp_path / "p.log", tmp_path / "r.log"
    player.write_text("exo-node-ready player\n[INFO] [1.0] [player]: playing\n[WARN] [2.0] [player]: no ack")
    recorder.write_text("")
    follower = LogFollower({"player": player, "recorder": recorder})
    assert follower.new_lines() == []  # the warning has no newline yet
    with open(player, "a") as log:
        log.write("nowledgement for 10 s\n[INFO] [3.0] [player]: end\n")
    with open(recorder, "a") as log:
        log.write("Traceback (most recent call last):\n  File x\nValueError: bad\n")
    assert follower.new_lines() == ["[player] [WARN] [2.0] [player]: no acknowledgement for 10 s",
                                    "[recorder] Traceback (most recent call last):", "[recorder]   File x",
                                    "[recorder] ValueError: bad"]
    assert follower.new_lines() == []
    accent = "[ERROR] [4.0] [player]: caf\u00e9 closed\n".encode()
    cut = accent.index(b"\xa9")  # inside the two bytes of the accented letter
    with open(player, "ab") as log:
        log.write(accent[:cut])
    assert follower.new_lines() == []
    with open(player, "ab") as log:
        log.write(accent[cut:])
    assert follower.new_lines() == ["[player] [ERROR] [4.0] [player]: caf\u00e9 closed"]
    missing = LogFollower({"gone": tmp_path / "never.log"})
    assert missing.new_lines() == []


HUNG_TEARDOWN = """
import time
from exo_nodes.graph import SuiteNode, run_main

class Done(SuiteNode):
    def __init__(self, context):
        super().__init__("hung_teardown", context=context)
        self.create_timer(0.05, lambda: self.finish(3))

    def destroy_node(self):  # a teardown that never returns
        time.sleep(600)

raise SystemExit(run_main(Done, args=[], teardown_timeout_s=1.0))
"""


def test_a_node_whose_teardown_hangs_exits_with_its_own_code_and_says_where(tmp_path: Path) -> None:
    """Once a node's work is over, a teardown that hangs (here destroy_node) does not hold the
    process, and with it the run: within the bound it exits with the node's own exit code,
    its stacks on stderr (the node's log) showing where it hung."""
    script = tmp_path / "hung.py"
    script.write_text(HUNG_TEARDOWN)
    done = subprocess.run([sys.executable, str(script)], env=graph_env(), capture_output=True, text=True, timeout=60)
    assert done.returncode == 3, done.stderr
    assert "teardown not over after 1 s" in done.stderr and "destroy_node" in done.stderr, done.stderr
