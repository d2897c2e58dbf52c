"""BagWriter -> BagReader round trips, other readers, truncation, repair, a simulated kill."""

import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.typesys import Stores, get_typestore
from typer.testing import CliRunner

from exo_msgs_py import convert, topics
from exo_msgs_py.cdr import serialize
from exo_msgs_py.mcap_io import BagReader, BagWriter, InvalidRecording, repair, type_name_of
from exo_msgs_py.samples import INFO_YAML, sample_messages
from exo_nodes.cli import bag_cmds  # noqa: F401  (registers the bag commands)
from exo_nodes.cli.app import app

SAMPLES = sample_messages()
STORE = get_typestore(Stores.ROS2_JAZZY)


def _write_samples(path: Path) -> list[bytes]:
    """Every sample through write_raw (bytes kept, to compare bit for bit) and write."""
    sent = []
    with BagWriter(path) as writer:
        for sample in SAMPLES:
            cdr = serialize(sample.msg)
            writer.write_raw(sample.topic, type_name_of(sample.msg), cdr, sample.stamp_ns)
            sent.append(cdr)
        for sample in SAMPLES:
            writer.write(sample.topic, sample.msg, sample.stamp_ns + 1)
    return sent


def _fields(msg) -> dict:
    """Comparable content of a decoded message (arrays as bytes, NaN-safe)."""
    out = {}
    for name in msg.get_fields_and_field_types():
        value = getattr(msg, name)
        if hasattr(value, "get_fields_and_field_types"):
            out[name] = _fields(value)
        elif isinstance(value, list) and value and hasattr(value[0], "get_fields_and_field_types"):
            out[name] = [_fields(v) for v in value]
        elif isinstance(value, (bytes, str, int, float, bool, list)):
            out[name] = value
        else:
            out[name] = np.asarray(value).tobytes()
    return out


def test_every_type_round_trips_bit_exact(tmp_path):
    path = tmp_path / "all.mcap"
    sent = _write_samples(path)
    reader = BagReader(path)
    messages = list(reader.messages())
    assert not reader.truncated
    assert len(messages) == 2 * len(SAMPLES)
    for sample, cdr, raw, serialized in zip(SAMPLES, sent, messages, messages[len(SAMPLES):]):
        assert (raw.topic, raw.type_name) == (sample.topic, topics.type_of(sample.topic))
        assert raw.data == cdr
        assert raw.log_time_ns == raw.publish_time_ns == sample.stamp_ns
        assert serialized.log_time_ns == sample.stamp_ns + 1
        assert _fields(raw.decode()) == _fields(sample.msg) == _fields(serialized.decode())
    pressure = convert.image_from_msg(messages[1].decode())
    assert np.array_equal(pressure, convert.image_from_msg(SAMPLES[1].msg))
    assert reader.info["subject"]["id"] == "S1"
    assert reader.topics[topics.MARKERS].count == 2


def test_channels_carry_ros2_profile_schemas_and_qos(tmp_path):
    path = tmp_path / "all.mcap"
    _write_samples(path)
    with open(path, "rb") as f:
        mcap = make_reader(f)
        assert mcap.get_header().profile == "ros2"
        summary = mcap.get_summary()
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert (channel.message_encoding, schema.encoding) == ("cdr", "ros2msg")
        assert channel.metadata["offered_qos_profiles"] == topics.offered_qos_yaml(channel.topic)
        assert channel.metadata["topic_type_hash"] == STORE.hash_rihs01(schema.name)


def test_files_open_in_rosbags(tmp_path):
    path = tmp_path / "all.mcap"
    _write_samples(path)
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([path], default_typestore=store) as reader:
        by_topic = {c.topic: c for c in reader.connections}
        assert set(by_topic) == {s.topic for s in SAMPLES}
        assert by_topic[topics.INFO].ext.offered_qos_profiles[0].depth == 1
        decoded = [(c.topic, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()]
    assert len(decoded) == 2 * len(SAMPLES)
    images = [m for topic, _, m in decoded if topic == topics.MAT_RIGHT]
    assert bytes(images[0].data) == bytes(SAMPLES[1].msg.data)
    markers = [m for topic, _, m in decoded if topic == topics.MARKERS][0]
    assert markers.markers[3].text == SAMPLES[2].msg.markers[3].text


def test_files_decode_with_mcap_ros2(tmp_path):
    path = tmp_path / "all.mcap"
    _write_samples(path)
    with open(path, "rb") as f:
        decoded = list(make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages())
    assert len(decoded) == 2 * len(SAMPLES)
    by_topic = {channel.topic: msg for _, channel, _, msg in decoded}
    assert by_topic[topics.INFO].data == INFO_YAML
    assert by_topic[topics.force_plate_topic("feet")].header.frame_id == "force_plate_feet"
    assert [(kv.key, kv.value) for kv in by_topic[topics.FLOW].values] == [("sub:/mocap/markers", str(2**63 + 5))]


def _many_chunks(path: Path, n: int = 600) -> list[bytes]:
    """A recording of small (2 kB) chunks, stamps 1 (info), then 10, 11, ...; its CDR, in order."""
    rng = np.random.default_rng(3)
    payloads = [serialize(convert.string_to_msg(INFO_YAML))]
    with BagWriter(path, chunk_size=2048) as writer:
        writer.write_raw(topics.INFO, topics.STRING, payloads[0], 1)
        for k in range(n):
            cdr = serialize(convert.wrench_to_msg(rng.normal(size=3), rng.normal(size=3), 10 + k, "force_plate_feet"))
            writer.write_raw("/force_plate/feet", topics.WRENCH_STAMPED, cdr, 10 + k)
            payloads.append(cdr)
    return payloads


def _chunk_extents(path: Path) -> list[tuple[int, int, int]]:
    """(start offset, end offset, messages up to and with this chunk) from the file's index.
    Stamps rise with write order and are 1, 10, 11, ..., so the count follows from end_time."""
    with open(path, "rb") as f:
        indexes = sorted(make_reader(f).get_summary().chunk_indexes, key=lambda i: i.chunk_start_offset)
    return [
        (i.chunk_start_offset, i.chunk_start_offset + i.chunk_length, i.message_end_time - 10 + 2)
        for i in indexes
    ]


CUTS = {
    "inside chunk 3": lambda chunks, size: ((chunks[2][0] + chunks[2][1]) // 2, chunks[1][2]),
    "right after chunk 10": lambda chunks, size: (chunks[9][1], chunks[9][2]),
    "inside the last chunk": lambda chunks, size: (chunks[-1][1] - 5, chunks[-2][2]),
    "inside the summary": lambda chunks, size: (size - 100, chunks[-1][2]),
}


@pytest.mark.parametrize("where", sorted(CUTS))
def test_truncated_file_reads_to_last_complete_chunk_and_repairs(tmp_path, where):
    full = tmp_path / "full.mcap"
    payloads = _many_chunks(full)
    chunks = _chunk_extents(full)
    assert len(chunks) > 20 and chunks[-1][2] == len(payloads)
    cut_at, expected = CUTS[where](chunks, full.stat().st_size)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full.read_bytes()[:cut_at])

    reader = BagReader(cut)
    recovered = [m.data for m in reader.messages()]
    assert reader.truncated
    assert recovered == payloads[:expected]

    fixed = tmp_path / "fixed.mcap"
    report = repair(cut, fixed)
    assert (report.messages_recovered, report.input_truncated) == (expected, True)
    assert report.last_stamp_ns == 10 + expected - 2
    assert not BagReader(fixed).truncated
    with AnyReader([fixed], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as rosbags_reader:
        assert sum(1 for _ in rosbags_reader.messages()) == expected


def test_repair_keeps_each_channels_schema_text_and_metadata(tmp_path):
    # A source written by another tool, with its own schema text and QoS metadata.
    src, dst = tmp_path / "other.mcap", tmp_path / "fixed.mcap"
    schema_text = b"# written elsewhere\nstring data\n"
    metadata = {"offered_qos_profiles": "- history: keep_last\n  depth: 7\n", "recorder": "other"}
    writer = Writer(str(src))
    writer.start(profile="ros2")
    channel = writer.register_channel(
        topics.INFO, "cdr", writer.register_schema("std_msgs/msg/String", "ros2msg", schema_text), metadata)
    writer.add_message(channel, 1, serialize(convert.string_to_msg(INFO_YAML)), 1)
    writer.finish()
    report = repair(src, dst)
    assert report.messages_recovered == 1 and not report.input_truncated
    with open(dst, "rb") as f:
        summary = make_reader(f).get_summary()
    (channel_out,) = summary.channels.values()
    assert dict(channel_out.metadata) == metadata
    assert summary.schemas[channel_out.schema_id].data == schema_text


def test_file_cut_before_its_first_chunk_has_no_info(tmp_path):
    full = tmp_path / "full.mcap"
    _many_chunks(full, n=50)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full.read_bytes()[: _chunk_extents(full)[0][1] - 1])
    with pytest.raises(InvalidRecording, match="no /recording/info"):
        BagReader(cut)
    assert list(BagReader(cut, require_info=False).messages()) == []


def test_kill_loses_only_the_last_second(tmp_path):
    path = tmp_path / "killed.mcap"
    writer = BagWriter(path)  # default flush interval 0.5 s
    before = []
    writer.write_raw(topics.INFO, topics.STRING, serialize(convert.string_to_msg(INFO_YAML)), 1)
    for k in range(200):
        cdr = serialize(convert.wrench_to_msg([0, 0, k], [0, 0, 0], 100 + k, "force_plate_feet"))
        writer.write_raw("/force_plate/feet", topics.WRENCH_STAMPED, cdr, 100 + k)
        before.append(cdr)
    size_before_pause = path.stat().st_size
    time.sleep(1.2)  # the flusher thread closes the chunk while no write arrives
    assert path.stat().st_size > size_before_pause
    for k in range(50):
        writer.write_raw("/force_plate/feet", topics.WRENCH_STAMPED, before[0], 1000 + k)
    # What a SIGKILL leaves: the bytes on disk now, no summary, no footer.
    killed = tmp_path / "as_left.mcap"
    killed.write_bytes(path.read_bytes()[: path.stat().st_size])
    reader = BagReader(killed)
    recovered = [m.data for m in reader.messages(["/force_plate/feet"])]
    writer.close()
    assert reader.truncated
    assert recovered[: len(before)] == before
    assert reader.info["format"] == "exo-recording/1"


def test_write_path_flushes_a_chunk_once_its_oldest_message_is_due(tmp_path):
    path = tmp_path / "busy.mcap"
    with BagWriter(path, flush_interval_s=0.05, background_flush=False) as writer:
        writer.write_raw("/force_plate/feet", topics.WRENCH_STAMPED, b"\x00\x01\x00\x00", 1)
        writer.write_raw("/force_plate/feet", topics.WRENCH_STAMPED, b"\x00\x01\x00\x00", 2)
        size_while_fresh = path.stat().st_size
        time.sleep(0.1)
        writer.write_raw("/force_plate/feet", topics.WRENCH_STAMPED, b"\x00\x01\x00\x00", 3)
        size_after_due_write = path.stat().st_size
    assert size_after_due_write > size_while_fresh
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:size_after_due_write])
    assert [m.log_time_ns for m in BagReader(cut, require_info=False).messages()] == [1, 2, 3]


def test_a_failed_background_flush_is_raised_on_the_next_write(tmp_path):
    writer = BagWriter(tmp_path / "full_disk.mcap", flush_interval_s=0.05)
    real_flush = writer._writer.flush

    def disk_full():
        raise OSError(28, "No space left on device")

    writer._writer.flush = disk_full
    writer.write_raw("/force_plate/feet", topics.WRENCH_STAMPED, b"\x00\x01\x00\x00", 1)
    deadline = time.monotonic() + 5.0
    while writer._flusher.is_alive() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not writer._flusher.is_alive()  # the thread stopped on the error ...
    with pytest.raises(OSError, match="background flush failed: .*No space left"):
        writer.write_raw("/force_plate/feet", topics.WRENCH_STAMPED, b"\x00\x01\x00\x00", 2)
    writer._writer.flush = real_flush  # ... and said so once; the file still closes cleanly
    writer.close()
    assert [m.log_time_ns for m in BagReader(tmp_path / "full_disk.mcap", require_info=False).messages()] == [1]


def _plain_mcap(path: Path, profile="ros2", schema_encoding="ros2msg", message_encoding="cdr", info=INFO_YAML,
                info_cdr: bytes | None = None):
    """A one-channel MCAP written with plain mcap, to break one rule at a time."""
    writer = Writer(str(path))
    writer.start(profile=profile)
    schema = writer.register_schema("std_msgs/msg/String", schema_encoding, b"string data\n")
    channel = writer.register_channel(topics.INFO, message_encoding, schema)
    if info is not None:
        writer.add_message(channel, 1, info_cdr or serialize(convert.string_to_msg(info)), 1)
    writer.finish()


@pytest.mark.parametrize("make, problem", [
    (lambda p: p.write_bytes(b"PK\x03\x04 not a bag"), "not an MCAP file"),
    (lambda p: _plain_mcap(p, profile="ros1"), "profile 'ros1'"),
    (lambda p: _plain_mcap(p, schema_encoding="jsonschema"), "schema encoding 'jsonschema'"),
    (lambda p: _plain_mcap(p, message_encoding="json"), "message encoding 'json'"),
    (lambda p: _plain_mcap(p, info=None), "no /recording/info"),
    (lambda p: _plain_mcap(p, info="format: exo-recording/9"), "unknown recording format 'exo-recording/9'"),
    (lambda p: _plain_mcap(p, info_cdr=b"\x00\x01\x00\x00\xff\xff\xff\x7f"), "not a CDR std_msgs/String"),
])
def test_invalid_recordings_get_one_clear_line(tmp_path, make, problem):
    path = tmp_path / "bad.mcap"
    make(path)
    with pytest.raises(InvalidRecording) as err:
        BagReader(path)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and problem in message and "\n" not in message
    assert err.value.path == str(path)


def test_output_bags_open_without_info(tmp_path):
    path = tmp_path / "out.mcap"
    with BagWriter(path) as writer:
        writer.write(topics.EXO_SUPPORT, convert.wrench_to_msg([0, 0, 1], [0, 0, 0], 5, "world"), 5)
    reader = BagReader(path, require_info=False)
    assert reader.info is None and reader.topics[topics.EXO_SUPPORT].count == 1


def test_cli_info_and_repair(tmp_path):
    full = tmp_path / "full.mcap"
    _many_chunks(full, n=300)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full.read_bytes()[: full.stat().st_size // 2])
    runner = CliRunner()
    info = runner.invoke(app, ["bag", "info", str(cut)])
    assert info.exit_code == 0, info.output
    assert "truncated: yes" in info.output and "/force_plate/feet" in info.output
    fixed = tmp_path / "fixed.mcap"
    result = runner.invoke(app, ["bag", "repair", str(cut), str(fixed)])
    assert result.exit_code == 0, result.output
    assert "messages recovered from a truncated" in result.output
    assert "truncated: no" in runner.invoke(app, ["bag", "info", str(fixed)]).output
    not_a_bag = tmp_path / "x.mcap"
    not_a_bag.write_text("hello")
    bad = runner.invoke(app, ["bag", "info", str(not_a_bag)])
    assert bad.exit_code == 2


def test_reads_a_recording_written_by_rosbags(tmp_path):
    string_type, wrench_type = "std_msgs/msg/String", "geometry_msgs/msg/WrenchStamped"
    wrench = STORE.types[wrench_type](
        header=STORE.types["std_msgs/msg/Header"](
            stamp=STORE.types["builtin_interfaces/msg/Time"](sec=2, nanosec=5), frame_id="force_plate_feet"),
        wrench=STORE.types["geometry_msgs/msg/Wrench"](
            force=STORE.types["geometry_msgs/msg/Vector3"](x=1.0, y=2.0, z=3.0),
            torque=STORE.types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)),
    )
    with RosbagsWriter(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        info = writer.add_connection(topics.INFO, string_type, typestore=STORE)
        plate = writer.add_connection("/force_plate/feet", wrench_type, typestore=STORE)
        writer.write(info, 1, STORE.serialize_cdr(STORE.types[string_type](data=INFO_YAML), string_type))
        writer.write(plate, 2_000_000_005, STORE.serialize_cdr(wrench, wrench_type))
    (path,) = (tmp_path / "bag").glob("*.mcap")
    reader = BagReader(path)
    assert reader.info["scenario"] == "chairless_chair"
    (message,) = reader.messages(["/force_plate/feet"])
    force, _ = convert.wrench_from_msg(message.decode())
    assert force.tolist() == [1.0, 2.0, 3.0] and message.log_time_ns == 2_000_000_005
