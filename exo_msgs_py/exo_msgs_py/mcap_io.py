"""MCAP recordings as `ros2 bag record -s mcap` writes them (CONTRACT.md "The file").

Writing: `BagWriter` wraps mcap's `Writer` (profile `ros2`, schemas `ros2msg`, messages `cdr`,
channel metadata `offered_qos_profiles`). mcap closes a chunk only when it exceeds
`chunk_size`, so a slow stream would sit in memory for minutes; BagWriter closes the open
chunk and flushes the file once its oldest message is `flush_interval_s` old, both on the next
write and from a small background thread (so an idle recorder flushes too). A process killed
with SIGKILL therefore loses at most about `flush_interval_s` of messages: what was flushed is in
the OS page cache, which outlives the process.

Reading: `BagReader` reads with mcap's stream reader, chunk by chunk, so a file cut short
(no summary, no footer) is read up to its last complete chunk, and `.truncated` says so.
`repair` rewrites such a file as a complete, indexed one.
"""

from __future__ import annotations

import struct
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import yaml
import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer
from rclpy.serialization import deserialize_message

from exo_msgs_py import topics
from exo_msgs_py.cdr import serialize
from exo_msgs_py.definitions import UnknownMessageType, message_class, msg_definition, type_hash

PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"
QOS_METADATA_KEY = "offered_qos_profiles"
TYPE_HASH_METADATA_KEY = "topic_type_hash"
RECORDING_FORMAT = "exo-recording/1"
LIBRARY = "exo_msgs_py/0.1 (mcap-python)"
MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_RECORD_SIZE = 1 + 8 + 20  # opcode, length, summary_start + summary_offset_start + crc
_FOOTER_OPCODE = 0x02

# What reading past the end of a cut file raises, in mcap's reader or the decompressor.
_TRUNCATION_ERRORS = (McapError, struct.error, EOFError, ValueError, zstandard.ZstdError)


class InvalidRecording(Exception):
    """A file that is not a valid recording; str() is one line naming the file and the problem."""

    def __init__(self, path: str | Path, problem: str) -> None:
        super().__init__(str(path), problem)
        self.path = str(path)
        self.problem = problem

    def __str__(self) -> str:
        return f"{self.path}: {self.problem}"


# --- writing ----------------------------------------------------------------------------------
def type_name_of(msg: object) -> str:
    """`sensor_msgs/msg/Image` for an rclpy message instance (from its generated module)."""
    cls = type(msg)
    return f"{cls.__module__.split('.', 1)[0]}/msg/{cls.__name__}"


def default_qos_yaml(topic: str) -> str:
    """The contract's offered QoS for a contract topic, the stream profile for any other."""
    try:
        return topics.offered_qos_yaml(topic)
    except topics.UnknownTopic:
        return topics.offered_qos_yaml(topics.MARKERS)


def _default_metadata(topic: str, type_name: str) -> dict[str, str]:
    """Channel metadata as rosbag2 Jazzy writes it: offered QoS and the RIHS01 type hash."""
    metadata = {QOS_METADATA_KEY: default_qos_yaml(topic)}
    digest = type_hash(type_name)
    if digest is not None:
        metadata[TYPE_HASH_METADATA_KEY] = digest
    return metadata


@dataclass
class _OpenChannel:
    channel_id: int
    type_name: str
    sequence: int = 0


class BagWriter:
    """Writes a ros2-profile MCAP; a context manager. Thread-safe: one lock around the Writer."""

    def __init__(
        self,
        path: str | Path,
        *,
        flush_interval_s: float = 0.5,
        chunk_size: int = 1024 * 1024,
        compression: CompressionType = CompressionType.ZSTD,
        background_flush: bool = True,
    ) -> None:
        """`background_flush=False` leaves flushing to the writes alone (a caller that writes
        steadily, or a test of that path); the timer thread is what covers an idle stream."""
        if not 0.0 < flush_interval_s <= 1.0:
            raise ValueError(f"flush_interval_s must be in (0, 1] s, got {flush_interval_s}")
        self.path = Path(path)
        self._file: BinaryIO = open(self.path, "wb")
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=compression)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._channels: dict[str, _OpenChannel] = {}
        self._schemas: dict[str, int] = {}
        self._lock = threading.Lock()
        self._flush_interval_s = flush_interval_s
        self._oldest_unflushed: float | None = None  # monotonic time of the open chunk's first message
        self.messages_written = 0
        self._closed = False
        self._flush_error: BaseException | None = None  # what the flusher thread hit, raised on the next call
        self._stop = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, name=f"BagWriter flush {self.path.name}", daemon=True)
        if background_flush:
            self._flusher.start()

    # channels
    def add_channel(
        self,
        topic: str,
        type_name: str,
        definition: str | None = None,
        metadata: dict[str, str] | None = None,
    ) -> None:
        """Register `topic` (done on first write otherwise). `definition` and `metadata`
        default to the installed .msg closure and the contract's offered QoS; repair passes the
        source file's own, so a rewrite keeps them."""
        with self._lock:
            self._add_channel_locked(topic, type_name, definition, metadata)

    def _add_channel_locked(
        self, topic: str, type_name: str, definition: str | None, metadata: dict[str, str] | None
    ) -> _OpenChannel:
        if topic in self._channels:
            existing = self._channels[topic]
            if existing.type_name != type_name:
                raise ValueError(f"{topic}: already written as {existing.type_name}, not {type_name}")
            return existing
        schema_id = self._schemas.get(type_name)
        if schema_id is None:
            text = definition if definition is not None else msg_definition(type_name)
            schema_id = self._writer.register_schema(type_name, SCHEMA_ENCODING, text.encode())
            self._schemas[type_name] = schema_id
        channel_metadata = metadata if metadata is not None else _default_metadata(topic, type_name)
        channel_id = self._writer.register_channel(topic, MESSAGE_ENCODING, schema_id, channel_metadata)
        opened = _OpenChannel(channel_id, type_name)
        self._channels[topic] = opened
        return opened

    # messages
    def write(self, topic: str, msg: object, log_time_ns: int) -> None:
        """Serialize `msg` to CDR (exact length, see cdr.py) and write it with
        log_time = publish_time = `log_time_ns`."""
        self.write_raw(topic, type_name_of(msg), serialize(msg), log_time_ns)

    def write_raw(self, topic: str, type_name: str, cdr: bytes, log_time_ns: int) -> None:
        """Write CDR bytes as received (the recorder's path: no decode, no re-encode)."""
        now = time.monotonic()
        with self._lock:
            if self._closed:
                raise ValueError(f"{self.path}: BagWriter is closed")
            self._raise_flush_error_locked()
            channel = self._channels.get(topic)
            if channel is None or channel.type_name != type_name:
                channel = self._add_channel_locked(topic, type_name, None, None)
            channel.sequence += 1
            self._writer.add_message(channel.channel_id, log_time_ns, cdr, log_time_ns, channel.sequence)
            self.messages_written += 1
            if self._oldest_unflushed is None:
                self._oldest_unflushed = now
            elif now - self._oldest_unflushed >= self._flush_interval_s:
                self._flush_locked()

    # flushing
    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS now."""
        with self._lock:
            if not self._closed:
                self._raise_flush_error_locked()
                self._flush_locked()

    def _flush_locked(self) -> None:
        self._writer.flush()  # finalizes the chunk, writes its message indexes, flushes the file
        self._oldest_unflushed = None

    def _raise_flush_error_locked(self) -> None:
        """A failed background flush (disk full, file gone) is not silent: the caller's next
        write, flush or close raises it, once; the thread has stopped flushing by then."""
        error, self._flush_error = self._flush_error, None
        if error is not None:
            raise OSError(f"{self.path}: background flush failed: {error}") from error

    def _flush_loop(self) -> None:
        # Wakes ten times per interval, so data waits at most 1.1 intervals when writes stop.
        tick = self._flush_interval_s / 10.0
        while not self._stop.wait(tick):
            with self._lock:
                due = (
                    not self._closed
                    and self._oldest_unflushed is not None
                    and time.monotonic() - self._oldest_unflushed >= self._flush_interval_s
                )
                if due:
                    try:
                        self._flush_locked()
                    except Exception as err:  # noqa: BLE001 - handed to the writing thread, see above
                        self._flush_error = err
                        return

    def close(self) -> None:
        """Write the summary (schemas, channels, statistics, chunk indexes) and the footer."""
        self._stop.set()
        if self._flusher.is_alive() and self._flusher is not threading.current_thread():
            self._flusher.join()
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.finish()
            finally:
                self._file.close()
            self._raise_flush_error_locked()

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --- reading ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ChannelInfo:
    topic: str
    type_name: str
    definition: str
    metadata: dict[str, str]


@dataclass(frozen=True, slots=True)
class BagMessage:
    channel: ChannelInfo
    log_time_ns: int
    publish_time_ns: int
    data: bytes  # CDR, as recorded

    @property
    def topic(self) -> str:
        return self.channel.topic

    @property
    def type_name(self) -> str:
        return self.channel.type_name

    def decode(self) -> object:
        return deserialize_message(self.data, message_class(self.type_name))


@dataclass(frozen=True)
class TopicInfo:
    topic: str
    type_name: str
    count: int


@dataclass(frozen=True)
class BagSummary:
    topics: dict[str, TopicInfo]
    message_count: int
    start_ns: int | None
    end_ns: int | None
    truncated: bool

    @property
    def duration_s(self) -> float:
        if self.start_ns is None or self.end_ns is None:
            return 0.0
        return (self.end_ns - self.start_ns) / 1e9


def _has_footer(path: Path) -> bool:
    """A complete MCAP ends with a Footer record and the magic."""
    size = path.stat().st_size
    tail_size = _FOOTER_RECORD_SIZE + len(MCAP_MAGIC)
    if size < len(MCAP_MAGIC) + tail_size:
        return False
    with open(path, "rb") as f:
        f.seek(size - tail_size)
        tail = f.read(tail_size)
    opcode, length = struct.unpack_from("<BQ", tail)
    return tail.endswith(MCAP_MAGIC) and opcode == _FOOTER_OPCODE and length == 20


def _chunk_records(chunk: Chunk) -> list:
    # A chunk cut short has fewer data bytes than its header promises: an uncompressed one would
    # otherwise be parsed as shorter messages, silently.
    if chunk.compression == "" and len(chunk.data) != chunk.uncompressed_size:
        raise EOFError("chunk data cut short")
    return breakup_chunk(chunk, validate_crc=True)


class BagReader:
    """Reads a ros2-profile MCAP recording, also one cut short. Each `.messages()` call
    streams the file anew, in file order (the order messages were written)."""

    def __init__(self, path: str | Path, *, require_info: bool = True) -> None:
        self.path = Path(path)
        self._check_start()
        # Without a footer the file was cut short; reading may also find it broken inside.
        self.truncated = not _has_footer(self.path)
        self._summary: BagSummary | None = None if self.truncated else self._summary_from_index()
        self.info: dict | None = self._read_info(require_info)

    # opening checks
    def _invalid(self, problem: str) -> InvalidRecording:
        return InvalidRecording(self.path, problem)

    def _check_start(self) -> None:
        try:
            with open(self.path, "rb") as f:
                magic = f.read(len(MCAP_MAGIC))
                if magic != MCAP_MAGIC:
                    raise self._invalid("not an MCAP file (bad magic bytes)")
                header = next(iter(StreamReader(f, skip_magic=True).records), None)
        except OSError as err:
            raise self._invalid(f"cannot read ({err.strerror})") from err
        except _TRUNCATION_ERRORS as err:
            raise self._invalid(f"MCAP header unreadable ({err.__class__.__name__})") from err
        if not isinstance(header, Header):
            raise self._invalid("MCAP file without a header record")
        if header.profile != PROFILE:
            raise self._invalid(f"MCAP profile {header.profile!r}, expected {PROFILE!r} (a ROS 2 bag)")

    def _summary_from_index(self) -> BagSummary | None:
        """Topics, counts and time span from the summary section, without reading the data."""
        try:
            with open(self.path, "rb") as f:
                summary = make_reader(f).get_summary()
        except _TRUNCATION_ERRORS:
            return None
        if summary is None or summary.statistics is None:
            return None
        for channel in summary.channels.values():
            self._check_channel(channel, summary.schemas.get(channel.schema_id))
        stats = summary.statistics
        topics_info = {
            c.topic: TopicInfo(c.topic, summary.schemas[c.schema_id].name, stats.channel_message_counts.get(c.id, 0))
            for c in summary.channels.values()
        }
        has_messages = stats.message_count > 0
        return BagSummary(
            topics_info,
            stats.message_count,
            stats.message_start_time if has_messages else None,
            stats.message_end_time if has_messages else None,
            truncated=False,
        )

    def _check_channel(self, channel: Channel, schema: Schema | None) -> None:
        if channel.message_encoding != MESSAGE_ENCODING:
            raise self._invalid(
                f"channel {channel.topic}: message encoding {channel.message_encoding!r}, expected {MESSAGE_ENCODING!r}")
        if schema is None or schema.encoding != SCHEMA_ENCODING:
            found = schema.encoding if schema is not None else "none"
            raise self._invalid(f"channel {channel.topic}: schema encoding {found!r}, expected {SCHEMA_ENCODING!r}")

    def _read_info(self, require_info: bool) -> dict | None:
        if self._summary is not None and topics.INFO not in self._summary.topics:
            info_message = None
        else:
            info_message = next(self.messages([topics.INFO]), None)
        if info_message is None:
            if require_info:
                raise self._invalid(f"no {topics.INFO} message: not an exo recording")
            return None
        return self._parse_info(info_message)

    def _parse_info(self, message: BagMessage) -> dict:
        try:
            text = message.decode().data
        except RuntimeError as err:  # rclpy's RMWError: the bytes are not a CDR std_msgs/String
            raise self._invalid(f"{topics.INFO} is not a CDR std_msgs/String") from err
        try:
            info = yaml.safe_load(text)
        except (yaml.YAMLError, AttributeError, TypeError) as err:
            raise self._invalid(f"{topics.INFO} is not YAML ({err.__class__.__name__})") from err
        if not isinstance(info, dict) or "format" not in info:
            raise self._invalid(f"{topics.INFO} has no 'format' key")
        if info["format"] != RECORDING_FORMAT:
            raise self._invalid(f"unknown recording format {info['format']!r}, expected {RECORDING_FORMAT!r}")
        return info

    # streaming
    def _records(self) -> Iterator[object]:
        """Every record of the file in order; chunk contents in place of each whole chunk."""
        with open(self.path, "rb") as f:
            records = StreamReader(f, emit_chunks=True).records
            while True:
                try:
                    record = next(records)
                    if isinstance(record, Chunk):
                        yield from _chunk_records(record)
                    else:
                        yield record
                except StopIteration:
                    return
                except _TRUNCATION_ERRORS:
                    # Everything before the broken record was read; the rest is lost.
                    self.truncated = True
                    return
                if isinstance(record, Footer):
                    return

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[BagMessage]:
        wanted = None if topics is None else set(topics)
        schemas: dict[int, Schema] = {}
        channels: dict[int, ChannelInfo] = {}
        for record in self._records():
            if isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is not None:
                    yield BagMessage(channel, record.log_time, record.publish_time, record.data)
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                self._register(record, schemas, channels, wanted)

    def _register(
        self, record: Channel, schemas: dict[int, Schema], channels: dict[int, ChannelInfo], wanted: set[str] | None
    ) -> None:
        schema = schemas.get(record.schema_id)
        self._check_channel(record, schema)
        if wanted is None or record.topic in wanted:
            channels[record.id] = ChannelInfo(record.topic, schema.name, schema.data.decode(), dict(record.metadata))

    # summary
    def summary(self) -> BagSummary:
        """Topics, counts, time span: from the index when complete, else by reading it all."""
        if self._summary is None:
            self._summary = self._scan_summary()
        return self._summary

    def _scan_summary(self) -> BagSummary:
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        start = end = None
        total = 0
        for message in self.messages():
            counts[message.topic] = counts.get(message.topic, 0) + 1
            types[message.topic] = message.type_name
            t = message.log_time_ns
            start = t if start is None else min(start, t)
            end = t if end is None else max(end, t)
            total += 1
        topics_info = {t: TopicInfo(t, types[t], n) for t, n in counts.items()}
        return BagSummary(topics_info, total, start, end, self.truncated)

    @property
    def topics(self) -> dict[str, TopicInfo]:
        return self.summary().topics


# --- repair -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class RepairReport:
    src: str
    dst: str
    messages_recovered: int
    last_stamp_ns: int | None
    input_truncated: bool
    per_topic: dict[str, int] = field(default_factory=dict)


def repair(src: str | Path, dst: str | Path) -> RepairReport:
    """Copy every readable message of `src` into a complete, indexed MCAP at `dst`, keeping
    each channel's schema text and QoS metadata."""
    if Path(src).resolve() == Path(dst).resolve():
        raise InvalidRecording(src, "repair needs a destination other than the source")
    reader = BagReader(src, require_info=False)
    per_topic: dict[str, int] = {}
    last_stamp: int | None = None
    with BagWriter(dst) as writer:
        for message in reader.messages():
            channel = message.channel
            if channel.topic not in per_topic:
                writer.add_channel(channel.topic, channel.type_name, channel.definition, channel.metadata)
                per_topic[channel.topic] = 0
            writer.write_raw(channel.topic, channel.type_name, message.data, message.log_time_ns)
            per_topic[channel.topic] += 1
            last_stamp = message.log_time_ns if last_stamp is None else max(last_stamp, message.log_time_ns)
    return RepairReport(
        src=str(src),
        dst=str(dst),
        messages_recovered=sum(per_topic.values()),
        last_stamp_ns=last_stamp,
        input_truncated=reader.truncated,
        per_topic=per_topic,
    )


__all__ = [
    "BagMessage", "BagReader", "BagSummary", "BagWriter", "ChannelInfo", "InvalidRecording",
    "RepairReport", "TopicInfo", "UnknownMessageType", "repair", "type_name_of",
]
