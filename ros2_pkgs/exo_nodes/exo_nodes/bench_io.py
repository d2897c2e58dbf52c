"""`exo bench io`: end-to-end throughput of player -> recorder, separate processes, --fast.

A synthetic recording at the contract's rates (two 40x20 mats at 60 Hz, 40 markers at
100 Hz, two force plates at 1000 Hz, exo joint states at 100 Hz: ~139k messages per minute)
is written to a temp dir and replayed as fast as the graph takes it. The figure is
messages written / wall time from the recorder's first to its last write (the summary's
wall_time_s), so start-up and discovery are not counted; `run_wall_s` gives the whole run.

The player runs with `check:=stamps` (stream rules only, raw bytes untouched): this measures
the transport. `checked_messages_per_s` is the same graph with `check:=full` (every message
decoded and validated in the player, see exo_nodes.player), on the baseline's slice.

Baseline, measured in the same invocation: the same graph with the recorder's subscriptions
in plain rclpy dispatch (one message per executor wake-up, `max_batch=1`), on a shorter
slice of the same streams. `ratio` = suite / baseline.
"""

from __future__ import annotations

import statistics
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from exo_msgs_py import convert, topics
from exo_msgs_py.marker_cdr import markers_to_cdr
from exo_msgs_py.mcap_io import BagWriter
from exo_msgs_py.protocol import PROTOCOL_LABELS, force_plate_frame, mat_frame
from exo_msgs_py.samples import INFO_YAML

from exo_nodes.graph import allocate_domain_id, isolated_env
from exo_nodes.launcher import Launcher, default_graph

START_NS = 1_700_000_000 * 1_000_000_000
N_MARKERS = 40
MARKER_LABELS = list(PROTOCOL_LABELS[:N_MARKERS])
RATES_HZ = {
    topics.MAT_RIGHT: 60,
    topics.MAT_LEFT: 60,
    topics.MARKERS: 100,
    topics.force_plate_topic("feet"): 1000,
    topics.force_plate_topic("exo"): 1000,
    topics.EXO_JOINTS: 100,
}


@dataclass(frozen=True)
class RecordingPlan:
    """What `write_recording` wrote: per-topic counts (info included) and the time span."""

    path: Path
    counts: dict[str, int]
    duration_s: float

    @property
    def messages(self) -> int:
        return sum(self.counts.values())


def _schedule(duration_s: float) -> list[tuple[int, str]]:
    """(stamp_ns, topic) for every sample, in time order (ties broken by topic order)."""
    events = []
    for topic, rate in RATES_HZ.items():
        n = int(round(duration_s * rate))
        stamps = START_NS + (np.arange(n, dtype=np.int64) * 1_000_000_000) // rate
        events += [(int(s), topic) for s in stamps]
    order = {t: i for i, t in enumerate(RATES_HZ)}
    events.sort(key=lambda e: (e[0], order[e[1]]))
    return events


VARIANTS = 16  # distinct contents per topic, so compression does not flatter the figure


def _sample(topic: str, k: int, rng: np.random.Generator) -> object:
    """A plausible sample of `topic` (stamp 0; set per message by `_stamped`)."""
    if topic in (topics.MAT_RIGHT, topics.MAT_LEFT):
        side = "right" if topic == topics.MAT_RIGHT else "left"
        pressure = rng.uniform(0.0, 20_000.0, size=(40, 20)).astype(np.float32)
        return convert.image_to_msg(pressure, 0, mat_frame(side))
    if topic == topics.MARKERS:
        return rng.normal(0.0, 0.5, size=(N_MARKERS, 3))  # encoded per stamp by markers_to_cdr
    if topic == topics.EXO_JOINTS:
        return convert.joint_state_to_msg(["exo_knee_r", "exo_knee_l"], [0.1 + 0.01 * k, 0.2], stamp_ns=0)
    name = topics.force_plate_name(topic)
    return convert.wrench_to_msg((1.0, 2.0, 700.0 + k), (0.1, 0.2, 0.3), 0, force_plate_frame(name))


def _write(writer: BagWriter, topic: str, sample: object, stamp_ns: int) -> None:
    """Re-stamp a prepared sample and write it (building a 40-Marker frame through rclpy
    objects costs ~6 ms; exo_msgs_py.marker_cdr encodes one directly)."""
    if topic == topics.MARKERS:
        cdr = markers_to_cdr(MARKER_LABELS, sample, stamp_ns)
        writer.write_raw(topic, topics.MARKER_ARRAY, cdr, stamp_ns)
        return
    sample.header.stamp = convert.ns_to_stamp(stamp_ns)
    writer.write(topic, sample, stamp_ns)


def write_recording(path: Path, duration_s: float, seed: int = 0) -> RecordingPlan:
    """A contract recording of `duration_s` seconds at RATES_HZ, /recording/info first."""
    rng = np.random.default_rng(seed)
    samples = {t: [_sample(t, k, rng) for k in range(VARIANTS)] for t in RATES_HZ}
    counts = {topics.INFO: 1}
    with BagWriter(path) as writer:
        writer.write(topics.INFO, convert.string_to_msg(INFO_YAML), START_NS)
        for k, (stamp, topic) in enumerate(_schedule(duration_s)):
            _write(writer, topic, samples[topic][k % VARIANTS], stamp)
            counts[topic] = counts.get(topic, 0) + 1
    return RecordingPlan(path, counts, duration_s)


@dataclass(frozen=True)
class ThroughputRun:
    messages_in: int  # in the recording
    messages_out: int  # written by the recorder
    lost: int
    wall_time_s: float  # recorder's first to last write
    run_wall_s: float  # whole run, start-up included
    stream_time_s: float

    @property
    def messages_per_s(self) -> float:
        return self.messages_out / self.wall_time_s if self.wall_time_s > 0 else 0.0

    @property
    def realtime_factor(self) -> float:
        return self.stream_time_s / self.wall_time_s if self.wall_time_s > 0 else 0.0


def replay(plan: RecordingPlan, workdir: Path, tag: str, max_batch: int | None = None,
           check: str = "stamps") -> ThroughputRun:
    """player -> recorder, one process each, --fast."""
    out = workdir / f"out-{tag}.mcap"
    extra = {} if max_batch is None else {"max_batch": max_batch}
    specs = default_graph(plan.path, out, fast=True, check=check, recorder_parameters=extra)
    result = Launcher(specs, out, env=isolated_env(allocate_domain_id()), timeout_s=600).run()
    summary = result.summary()
    return ThroughputRun(plan.messages, summary["messages_out"], plan.messages - summary["messages_out"],
                         summary["wall_time_s"], result.wall_time_s, summary["stream_time_s"])


@dataclass(frozen=True)
class BenchReport:
    messages_in: int
    messages_out: int
    lost: int
    messages_per_s: float  # median over repeats
    messages_per_s_runs: list[float]  # every repeat: the machine is shared, so they vary
    realtime_factor: float
    run_wall_s: float
    repeats: int
    baseline: str
    baseline_messages_per_s: float
    baseline_lost: int
    ratio: float
    checked_messages_per_s: float  # check:=full, on the baseline's slice
    checked_lost: int

    def as_dict(self) -> dict:
        return asdict(self)


def run_bench(duration_s: float = 60.0, repeat: int = 3, baseline_duration_s: float = 10.0) -> BenchReport:
    with tempfile.TemporaryDirectory(prefix="exo-bench-io-") as tmp:
        workdir = Path(tmp)
        plan = write_recording(workdir / "bench.mcap", duration_s)
        base_plan = write_recording(workdir / "slice.mcap", min(baseline_duration_s, duration_s))
        base = replay(base_plan, workdir, "baseline", max_batch=1)
        checked = replay(base_plan, workdir, "checked", check="full")
        runs = [replay(plan, workdir, f"run{i}") for i in range(repeat)]
    rate = statistics.median(r.messages_per_s for r in runs)
    worst = max(runs, key=lambda r: r.lost)
    return BenchReport(
        messages_in=plan.messages,
        messages_out=min(r.messages_out for r in runs),
        lost=worst.lost,
        messages_per_s=round(rate, 1),
        messages_per_s_runs=[round(r.messages_per_s, 1) for r in runs],
        realtime_factor=round(statistics.median(r.realtime_factor for r in runs), 2),
        run_wall_s=round(statistics.median(r.run_wall_s for r in runs), 2),
        repeats=repeat,
        baseline="same graph, plain rclpy dispatch (max_batch=1), "
                 f"{base_plan.messages} messages",
        baseline_messages_per_s=round(base.messages_per_s, 1),
        baseline_lost=base.lost,
        ratio=round(rate / base.messages_per_s, 2) if base.messages_per_s else 0.0,
        checked_messages_per_s=round(checked.messages_per_s, 1),
        checked_lost=checked.lost,
    )
