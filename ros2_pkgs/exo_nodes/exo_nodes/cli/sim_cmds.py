"""`exo simulate` and `exo simulate-demo-bags`: the simulated lab, written as MCAP recordings.

The lab (exo_core.lab) produces plain numpy streams; this module is the one place that turns
them into ROS messages (exo_msgs_py) and writes the bag, with `<stem>.truth.npz` beside it.
Files are reproducible: the same seed gives the same bytes. The writer closes chunks at fixed
steps of recording time (and by size), never by wall-clock time, and every message's CDR is
encoded through rosbags' serializer, which writes zero alignment padding (rclpy's serializer
leaves whatever its buffer held in the padding bytes, so two runs would differ there).
Fixed-layout streams are encoded from a template of that canonical encoding (FixedLayout).
"""

from __future__ import annotations

import struct
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, List, Optional

import numpy as np

import typer
import yaml
from rosbags.typesys import Stores, get_typestore

from exo_core.lab.effects import REGISTRY, EffectError, parse_effects
from exo_core.lab.recording import ImageStream, JointStream, MarkerStream, RecordingStreams, Stream, WrenchStream
from exo_core.lab.scenarios import ScenarioError, ScenarioRequest, demo_recordings, simulate
from exo_core.lab.settings import lab_settings
from exo_core.lab.truth import truth_path
from exo_core.lab.variants import VARIANTS, VariantError
from exo_msgs_py import convert, topics
from exo_msgs_py.cdr import serialize
from exo_msgs_py.marker_cdr import markers_to_cdr
from exo_msgs_py.mcap_io import BagWriter, type_name_of
from exo_nodes.cli.app import app

CHUNK_SPAN_NS = 250_000_000  # close a chunk every 0.25 s of recording time (deterministic)


_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def _canonical(msg: object) -> tuple[str, bytes]:
    """(type name, CDR) of a message with zeroed padding (see the module docstring)."""
    type_name = type_name_of(msg)
    decoded = _TYPESTORE.deserialize_cdr(serialize(msg), type_name)
    return type_name, bytes(_TYPESTORE.serialize_cdr(decoded, type_name))


class LayoutError(RuntimeError):
    """A message type whose CDR layout is not fixed for a stream (cannot be templated)."""


@dataclass(frozen=True)
class FixedLayout:
    """A stream whose messages differ only in the stamp and one contiguous block of numbers
    (a plate's six wrench components, the encoders' positions, a mat's 800 cells): the
    canonical encoding of one message is the template, each frame writes its stamp and its
    numbers into a copy. Derived from `make(stamp_ns, values)` with sentinel values, and
    checked against the canonical encoding of a real frame before use."""

    type_name: str
    template: np.ndarray  # uint8
    stamp_at: int
    values_at: int
    dtype: str
    make: Callable[[int, np.ndarray], object]

    @staticmethod
    def derive(make: Callable[[int, np.ndarray], object], count: int, dtype: str) -> "FixedLayout":
        stamp = 1_234_567_890_987_654_321
        sentinel = (1000.5 + np.arange(count)).astype(dtype)
        type_name, raw = _canonical(make(stamp, sentinel))
        stamp_bytes = struct.pack("<iI", *divmod(stamp, 1_000_000_000))
        values_bytes = sentinel.tobytes()
        if raw.count(stamp_bytes) != 1 or raw.count(values_bytes) != 1:
            raise LayoutError(f"{type_name}: stamp or values not found once in its encoding")
        return FixedLayout(type_name, np.frombuffer(raw, np.uint8), raw.index(stamp_bytes), raw.index(values_bytes),
                           dtype, make)

    def encode(self, stamps: np.ndarray, values: np.ndarray) -> list[bytes]:
        values = values.reshape(stamps.size, -1)
        rows = np.tile(self.template, (stamps.size, 1))
        stamp = np.empty(stamps.size, dtype=[("sec", "<i4"), ("nsec", "<u4")])
        stamp["sec"], stamp["nsec"] = np.divmod(stamps.astype(np.int64), 1_000_000_000)
        rows[:, self.stamp_at:self.stamp_at + 8] = stamp.view(np.uint8).reshape(-1, 8)
        block = np.ascontiguousarray(values, dtype=self.dtype).view(np.uint8)
        rows[:, self.values_at:self.values_at + block.shape[1]] = block
        encoded = [row.tobytes() for row in rows]
        if encoded and encoded[0] != _canonical(self.make(int(stamps[0]), values[0]))[1]:
            raise LayoutError(f"{self.type_name}: templated encoding differs from the canonical one")
        return encoded


def _encoded_stream(stream: Stream) -> tuple[str, list[bytes]]:
    """(type name, CDR of every frame) of one stream."""
    if isinstance(stream, MarkerStream):
        frames = []
        for k in range(stream.stamps.size):
            keep = stream.present[k]
            labels = [label for label, shown in zip(stream.labels, keep) if shown]
            frames.append(markers_to_cdr(labels, stream.positions[k][keep], int(stream.stamps[k])))
        return topics.MARKER_ARRAY, frames
    if isinstance(stream, ImageStream):
        layout = FixedLayout.derive(lambda t, v: convert.image_to_msg(v.reshape(40, 20), t, stream.frame_id), 800, "<f4")
        return layout.type_name, layout.encode(stream.stamps, stream.images)
    if isinstance(stream, WrenchStream):
        layout = FixedLayout.derive(lambda t, v: convert.wrench_to_msg(v[:3], v[3:], t, stream.frame_id), 6, "<f8")
        return layout.type_name, layout.encode(stream.stamps, np.column_stack([stream.force, stream.torque]))
    if isinstance(stream, JointStream):
        layout = FixedLayout.derive(lambda t, v: convert.joint_state_to_msg(stream.names, v, stamp_ns=t),
                                    len(stream.names), "<f8")
        return layout.type_name, layout.encode(stream.stamps, stream.position)
    raise TypeError(f"no message conversion for {type(stream).__name__}")


def write_recording(streams: RecordingStreams, path: Path) -> int:
    """Write the recording: /recording/info first, then every message in stamp order."""
    info_text = yaml.safe_dump(streams.info, sort_keys=False)
    encoded = {topic: _encoded_stream(stream) for topic, stream in streams.streams.items()}
    written = 0
    with BagWriter(path, flush_interval_s=1.0, background_flush=False) as writer:
        writer.write_raw(topics.INFO, *_canonical(convert.string_to_msg(info_text)), streams.start_ns)
        chunk_end = streams.start_ns + CHUNK_SPAN_NS
        for topic, k in streams.write_order():
            stamp = int(streams.streams[topic].stamps[k])
            if stamp >= chunk_end:
                writer.flush()
                chunk_end += CHUNK_SPAN_NS * ((stamp - chunk_end) // CHUNK_SPAN_NS + 1)
            type_name, frames = encoded[topic]
            writer.write_raw(topic, type_name, frames[k], stamp)
            written += 1
    return written + 1


def run_simulation(request: ScenarioRequest, out: Path) -> tuple[Path, Path, int]:
    recording = simulate(request)
    out.parent.mkdir(parents=True, exist_ok=True)
    count = write_recording(recording.streams, out)
    return out, recording.truth.save(truth_path(out)), count


def _error(message: str) -> typer.Exit:
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(code=2)


@app.command("simulate")
def simulate_command(
    scenario: str = typer.Argument(..., help="chairless_chair or spinal_lift (when its lab module is installed)."),
    out: Path = typer.Option(..., "--out", help="Output MCAP; <stem>.truth.npz is written beside it."),
    condition: Optional[str] = typer.Option(None, "--condition", help="chairless_chair: low | comfort | high; "
                                                                      "spinal_lift: stoop | squat | free."),
    subject: Optional[str] = typer.Option(None, "--subject", help="Built-in subject id (default: the scenario's)."),
    effect: Optional[List[str]] = typer.Option(None, "--effect", help="Hidden effect NAME=VALUE (repeatable): "
                                                                   f"{', '.join(REGISTRY)}."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Random seed (default: config/lab.yaml)."),
    duration: Optional[float] = typer.Option(None, "--duration", help="Trial length in s."),
    exo: bool = typer.Option(True, "--exo/--no-exo", help="spinal_lift: with or without the exoskeleton."),
    lab: Optional[str] = typer.Option(None, "--lab", help="Record in a lab variant instead of the project's lab: "
                                      f"{', '.join(VARIANTS)} (exo_core.lab.variants)."),
) -> None:
    """Simulate one trial in the lab and write it as a recording (CONTRACT.md) plus its truth."""
    started = time.perf_counter()
    try:
        request = ScenarioRequest(scenario, condition, subject, parse_effects(effect or ()),
                                  lab_settings().seed if seed is None else seed, duration, exo, lab)
        bag, truth, count = run_simulation(request, out)
    except (EffectError, ScenarioError, VariantError, KeyError, ValueError) as err:
        # str(KeyError) is the repr of its argument: quote marks around the whole message.
        raise _error(str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)) from err
    typer.echo(f"{bag}: {count} messages, {bag.stat().st_size / 1e6:.1f} MB; truth {truth} "
               f"({time.perf_counter() - started:.1f} s)")


@app.command("simulate-demo-bags")
def simulate_demo_bags_command(
    out: Path = typer.Option(Path("bags"), "--out", help="Folder for the demo recordings."),
) -> None:
    """(Re)make every demo recording bit-identically (fixed seeds) in OUT."""
    total = 0
    for demo in demo_recordings():
        bag, truth, count = run_simulation(demo.request, out / f"{demo.name}.mcap")
        size = bag.stat().st_size + truth.stat().st_size
        total += size
        typer.echo(f"{bag}: {count} messages; with truth {size / 1e6:.1f} MB")
    typer.echo(f"{len(demo_recordings())} recordings, {total / 1e6:.1f} MB in {out}")
