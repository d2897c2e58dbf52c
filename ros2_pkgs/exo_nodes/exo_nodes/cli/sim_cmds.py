"""`exo simulate` and `exo simulate-demo-bags`: the simulated lab, written as MCAP recordings.

The lab (exo_core.lab) produces plain numpy streams; this module is the one place that turns
them into ROS messages (exo_msgs_py) and writes the bag, with `<stem>.truth.npz` beside it.
Files are reproducible: the same seed gives the same bytes. The writer closes chunks at fixed
steps of recording time (and by size), never by wall-clock time, and every message's CDR is
re-encoded by rosbags' serializer, which writes zero alignment padding (rclpy's serializer
leaves whatever its buffer held in the padding bytes, so two runs would differ there).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import List, Optional

import typer
import yaml

from exo_core.lab.effects import EffectError, parse_effects
from exo_core.lab.recording import ImageStream, JointStream, MarkerStream, RecordingStreams, WrenchStream
from exo_core.lab.scenarios import ScenarioError, ScenarioRequest, demo_recordings, simulate
from exo_core.lab.settings import lab_settings
from exo_core.lab.truth import truth_path
from rosbags.typesys import Stores, get_typestore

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


def _message(streams: RecordingStreams, topic: str, k: int) -> tuple[str, bytes]:
    """(type name, CDR bytes) of frame k of a topic."""
    stream = streams.streams[topic]
    stamp = int(stream.stamps[k])
    if isinstance(stream, MarkerStream):
        keep = stream.present[k]
        labels = [label for label, shown in zip(stream.labels, keep) if shown]
        return topics.MARKER_ARRAY, markers_to_cdr(labels, stream.positions[k][keep], stamp)
    if isinstance(stream, ImageStream):
        return _canonical(convert.image_to_msg(stream.images[k], stamp, stream.frame_id))
    if isinstance(stream, WrenchStream):
        return _canonical(convert.wrench_to_msg(stream.force[k], stream.torque[k], stamp, stream.frame_id))
    if isinstance(stream, JointStream):
        return _canonical(convert.joint_state_to_msg(stream.names, stream.position[k], stamp_ns=stamp))
    raise TypeError(f"{topic}: no message conversion for {type(stream).__name__}")


def write_recording(streams: RecordingStreams, path: Path) -> int:
    """Write the recording: /recording/info first, then every message in stamp order."""
    info_text = yaml.safe_dump(streams.info, sort_keys=False)
    written = 0
    with BagWriter(path, flush_interval_s=1.0, background_flush=False) as writer:
        writer.write_raw(topics.INFO, *_canonical(convert.string_to_msg(info_text)), streams.start_ns)
        chunk_end = streams.start_ns + CHUNK_SPAN_NS
        for topic, k in streams.write_order():
            stamp = int(streams.streams[topic].stamps[k])
            if stamp >= chunk_end:
                writer.flush()
                chunk_end += CHUNK_SPAN_NS * ((stamp - chunk_end) // CHUNK_SPAN_NS + 1)
            writer.write_raw(topic, *_message(streams, topic, k), stamp)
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
    scenario: str = typer.Argument(..., help="chairless_chair (spinal_lift once its module is in)."),
    out: Path = typer.Option(..., "--out", help="Output MCAP; <stem>.truth.npz is written beside it."),
    condition: Optional[str] = typer.Option(None, "--condition", help="chairless_chair: low | comfort | high."),
    subject: Optional[str] = typer.Option(None, "--subject", help="Built-in subject id (default: the scenario's)."),
    effect: Optional[List[str]] = typer.Option(None, "--effect", help="Hidden effect NAME=VALUE (repeatable)."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Random seed (default: config/lab.yaml)."),
    duration: Optional[float] = typer.Option(None, "--duration", help="Trial length in s."),
) -> None:
    """Simulate one trial in the lab and write it as a recording (CONTRACT.md) plus its truth."""
    started = time.perf_counter()
    try:
        request = ScenarioRequest(scenario, condition, subject, parse_effects(effect or ()),
                                  lab_settings().seed if seed is None else seed, duration)
        bag, truth, count = run_simulation(request, out)
    except (EffectError, ScenarioError, KeyError, ValueError) as err:
        raise _error(str(err)) from err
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
