"""Write/read throughput of BagWriter/BagReader on a contract-rate recording; prints JSON.

    python -m exo_msgs_py.bench_io [--seconds 60] [--out /tmp/bench.mcap]

Streams at the contract's rates: two mats at 60 Hz, 40 markers per frame at 100 Hz, two force
plates at 1000 Hz, exoskeleton encoders at 100 Hz. Payloads are serialized beforehand (a cycle
of distinct random messages per stream, so compression sees realistic data), so `write_raw`
msg/s is the recorder's cost; `write` msg/s includes rclpy serialization.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from exo_msgs_py import convert, topics
from exo_msgs_py.cdr import serialize
from exo_msgs_py.mcap_io import BagReader, BagWriter, type_name_of
from exo_msgs_py.protocol import PROTOCOL_LABELS, force_plate_frame, mat_frame

VARIANTS = 32  # distinct payloads per stream


@dataclass(frozen=True)
class Stream:
    topic: str
    rate_hz: float
    messages: list  # rclpy messages, cycled


def _streams(rng: np.random.Generator) -> list[Stream]:
    labels = list(PROTOCOL_LABELS[:40])
    joints = ["exo_knee_r", "exo_knee_l"]

    def mats(side: str) -> Stream:
        return Stream(topics.mat_topic(side), 60.0, [
            convert.image_to_msg(rng.uniform(0, 2e4, (40, 20)), 0, mat_frame(side)) for _ in range(VARIANTS)])

    def plate(name: str) -> Stream:
        return Stream(topics.force_plate_topic(name), 1000.0, [
            convert.wrench_to_msg(rng.normal(size=3), rng.normal(size=3), 0, force_plate_frame(name)) for _ in range(VARIANTS)])

    return [
        mats("right"), mats("left"),
        Stream(topics.MARKERS, 100.0, [convert.markers_to_msg(labels, rng.normal(size=(40, 3)), 0) for _ in range(VARIANTS)]),
        plate("feet"), plate("exo"),
        Stream(topics.EXO_JOINTS, 100.0, [convert.joint_state_to_msg(joints, rng.normal(size=2)) for _ in range(VARIANTS)]),
    ]


def _schedule(streams: list[Stream], seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """(stream index, stamp ns) of every message, in stamp order."""
    index_parts, stamp_parts = [], []
    for i, stream in enumerate(streams):
        stamps = np.arange(0, int(seconds * stream.rate_hz), dtype=np.int64) * int(1e9 / stream.rate_hz)
        index_parts.append(np.full(stamps.size, i))
        stamp_parts.append(stamps)
    index, stamps = np.concatenate(index_parts), np.concatenate(stamp_parts)
    order = np.argsort(stamps, kind="stable")
    return index[order], stamps[order] + 1_000_000_000


@dataclass(frozen=True)
class BenchResult:
    messages: int
    seconds_recorded: float
    write_raw_msg_per_s: float
    write_serialize_msg_per_s: float
    read_raw_msg_per_s: float
    read_decode_msg_per_s: float
    file_mb: float


def run(seconds: float, out: Path) -> BenchResult:
    streams = _streams(np.random.default_rng(0))
    index, stamps = _schedule(streams, seconds)
    cdr = [[serialize(m) for m in s.messages] for s in streams]
    types = [type_name_of(s.messages[0]) for s in streams]
    n = int(index.size)

    t0 = time.perf_counter()
    with BagWriter(out) as writer:
        for k, (i, stamp) in enumerate(zip(index.tolist(), stamps.tolist())):
            writer.write_raw(streams[i].topic, types[i], cdr[i][k % VARIANTS], stamp)
    write_raw_s = time.perf_counter() - t0

    subset = n // 10  # serialize path on a tenth: it is the slow one
    t0 = time.perf_counter()
    with BagWriter(out.with_suffix(".ser.mcap")) as writer:
        for k, (i, stamp) in enumerate(zip(index[:subset].tolist(), stamps[:subset].tolist())):
            writer.write(streams[i].topic, streams[i].messages[k % VARIANTS], stamp)
    write_ser_s = time.perf_counter() - t0
    out.with_suffix(".ser.mcap").unlink()

    reader = BagReader(out, require_info=False)
    t0 = time.perf_counter()
    read_n = sum(1 for _ in reader.messages())
    read_raw_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    decoded = 0
    for message in reader.messages():
        message.decode()
        decoded += 1
        if decoded >= subset:
            break
    read_decode_s = time.perf_counter() - t0
    if read_n != n:
        raise RuntimeError(f"read back {read_n} of {n} messages written")
    return BenchResult(
        messages=n,
        seconds_recorded=seconds,
        write_raw_msg_per_s=n / write_raw_s,
        write_serialize_msg_per_s=subset / write_ser_s,
        read_raw_msg_per_s=n / read_raw_s,
        read_decode_msg_per_s=decoded / read_decode_s,
        file_mb=out.stat().st_size / 1e6,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--out", type=Path, default=Path("/tmp/exo_bench_io.mcap"))
    args = parser.parse_args()
    print(json.dumps(asdict(run(args.seconds, args.out)), indent=2))


if __name__ == "__main__":
    main()
