"""MCAP recorder in the rosbag2 layout, as a pure library (no rclpy: callers hand it CDR bytes).

Layout, so that ``ros2 bag``, Foxglove, ``rosbags`` and ``mcap_ros2`` read it: profile ``ros2``;
one schema per type with encoding ``ros2msg`` (the .msg text, then each dependency after a line
of 80 ``=`` and ``MSG: pkg/msg/Type``); message encoding ``cdr``; channel metadata
``offered_qos_profiles`` as complete YAML; a Statistics record in the summary.

Bounded memory: ``write`` only queues (bounded by count and bytes; overload drops the message
and counts it per topic); one thread writes chunks. Chunks are small and closed at least every
``flush_interval_s``, so after a SIGKILL the file is readable up to its last chunk
(``read_messages`` / ``repair`` handle a file without footer).
"""
from __future__ import annotations

import collections
import dataclasses
import logging
import os
import pathlib
import queue
import re
import sys
import threading
import time
from typing import Iterator

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

LOG = logging.getLogger(__name__)

SEPARATOR = "=" * 80
BUILTIN_TYPES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
                 "int64", "uint64", "string", "wstring"}
# rosbag2's QoS YAML; the durations are "infinite" (rmw's default), written in full because
# rosbags refuses profiles with a missing key.
_INFINITE = "    sec: 9223372036\n    nsec: 854775807\n"
_QOS_TEMPLATE = ("- history: {history}\n  depth: {depth}\n  reliability: {reliability}\n  durability: {durability}\n"
                 "  deadline:\n" + _INFINITE + "  lifespan:\n" + _INFINITE + "  liveliness: 1\n"
                 "  liveliness_lease_duration:\n" + _INFINITE + "  avoid_ros_namespace_conventions: false\n")


def qos_profiles_yaml(reliable: bool = True, transient_local: bool = False, depth: int = 10) -> str:
    """``offered_qos_profiles`` YAML for one publisher (rmw enum values: history keep_last = 1,
    reliability reliable = 1 / best_effort = 2, durability transient_local = 1 / volatile = 2)."""
    return _QOS_TEMPLATE.format(history=1, depth=int(depth), reliability=1 if reliable else 2,
                                durability=1 if transient_local else 2)


def _share_dirs() -> list[pathlib.Path]:
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    return [pathlib.Path(p) / "share" for p in prefixes]


def _find_definition(package: str, kind: str, name: str) -> str:
    for share in _share_dirs():
        path = share / package / kind / f"{name}.msg"
        if path.is_file():
            return path.read_text()
    raise FileNotFoundError(f"no {package}/{kind}/{name}.msg under {[str(s) for s in _share_dirs()]}; "
                            "install the package or set AMENT_PREFIX_PATH")


def _dependencies(package: str, text: str) -> list[tuple[str, str]]:
    """(package, Type) of the non-builtin field types in a .msg text, in order of appearance."""
    found = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        field_type = re.split(r"\s+", line)[0]
        field_type = re.sub(r"\[.*\]$", "", field_type)
        field_type = re.sub(r"<=\d+$", "", field_type)
        if field_type in BUILTIN_TYPES:
            continue
        if "/" in field_type:
            parts = field_type.split("/")
            found.append((parts[0], parts[-1]))
        elif field_type == "Header":
            found.append(("std_msgs", "Header"))
        else:
            found.append((package, field_type))
    return found


def message_definition(type_name: str) -> str:
    """rosbag2's ``ros2msg`` schema text for ``pkg/msg/Type``: the type's .msg, then every nested
    type (depth first, each once) after the 80-'=' separator and ``MSG: pkg/msg/Type``."""
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        raise ValueError(f"type name {type_name!r} is not of the form pkg/msg/Type")
    package, _, name = parts
    root = _find_definition(package, "msg", name)
    sections, seen = [], {(package, name)}
    stack = list(reversed(_dependencies(package, root)))
    while stack:
        dep = stack.pop()
        if dep in seen:
            continue
        seen.add(dep)
        text = _find_definition(dep[0], "msg", dep[1])
        sections.append(f"{SEPARATOR}\nMSG: {dep[0]}/msg/{dep[1]}\n{text.rstrip()}\n")
        stack.extend(reversed(_dependencies(dep[0], text)))
    return root.rstrip() + "\n" + "".join(sections)


@dataclasses.dataclass
class RecorderStats:
    """Messages written and dropped (queue overload) per topic."""

    written: dict[str, int] = dataclasses.field(default_factory=lambda: collections.defaultdict(int))
    dropped: dict[str, int] = dataclasses.field(default_factory=lambda: collections.defaultdict(int))

    @property
    def total_dropped(self) -> int:
        return sum(self.dropped.values())


class McapRecorder:
    """Writes CDR messages to ``path`` (a ``.mcap``) from a background thread.

    chunk_size_bytes: chunk closed when it grows past this; flush_interval_s: and at least this
    often (so a killed recorder loses at most that much); queue_messages / queue_bytes: bounds of
    the pending queue (a message that does not fit is dropped and counted).
    """

    def __init__(self, path: str | os.PathLike, chunk_size_bytes: int = 512 * 1024, flush_interval_s: float = 0.5,
                 queue_messages: int = 2000, queue_bytes: int = 128 * 1024 * 1024,
                 compression: str = "zstd"):
        self.path = pathlib.Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        kinds = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
        if compression not in kinds:
            raise ValueError(f"compression must be one of {sorted(kinds)}, got {compression!r}")
        self._writer = Writer(self._file, chunk_size=chunk_size_bytes, compression=kinds[compression])
        self._writer.start(profile="ros2", library="vpg_executor.recorder")
        self._flush_interval_s = flush_interval_s
        self._queue: queue.Queue = queue.Queue(maxsize=queue_messages)
        self._queue_bytes_limit = queue_bytes
        self._queued_bytes = 0
        self._lock = threading.Lock()
        # The mcap Writer is not thread-safe: registrations (callers) and writes (thread) share it.
        self._writer_lock = threading.Lock()
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._topic_types: dict[str, str] = {}
        # rclpy's serialize_message pads its buffer with up to a few stray bytes past the CDR end;
        # rosbags refuses such messages, so each is cut to its exact CDR length before writing.
        self._typestore = get_typestore(Stores.EMPTY)
        self.stats = RecorderStats()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="mcap-recorder", daemon=True)
        self._thread.start()

    def add_topic(self, topic: str, type_name: str, qos_yaml: str | None = None) -> None:
        """Register a topic of ``pkg/msg/Type`` (idempotent)."""
        with self._lock:
            if topic in self._channels:
                return
            with self._writer_lock:
                if type_name not in self._schemas:
                    definition = message_definition(type_name)
                    self._typestore.register(get_types_from_msg(definition, type_name))
                    self._schemas[type_name] = self._writer.register_schema(
                        name=type_name, encoding="ros2msg", data=definition.encode())
                channel = self._writer.register_channel(
                    topic=topic, message_encoding="cdr", schema_id=self._schemas[type_name],
                    metadata={"offered_qos_profiles": qos_yaml or qos_profiles_yaml()})
            self._topic_types[topic] = type_name
            self._channels[topic] = channel

    @property
    def topics(self) -> list[str]:
        return list(self._channels)

    def write(self, topic: str, data: bytes, log_time_ns: int | None = None, publish_time_ns: int | None = None) -> bool:
        """Queue one serialized message; False (and counted as dropped) when the queue is full.
        Never blocks."""
        if self._closed:
            return False
        if topic not in self._channels:
            raise KeyError(f"topic {topic} was not registered: call add_topic first")
        now = time.time_ns() if log_time_ns is None else int(log_time_ns)
        with self._lock:
            if self._queued_bytes + len(data) > self._queue_bytes_limit:
                self.stats.dropped[topic] += 1
                return False
            try:
                self._queue.put_nowait((topic, bytes(data), now, now if publish_time_ns is None else int(publish_time_ns)))
            except queue.Full:
                self.stats.dropped[topic] += 1
                return False
            self._queued_bytes += len(data)
        return True

    def _run(self) -> None:
        last_flush = time.monotonic()
        pending = False
        while True:
            try:
                item = self._queue.get(timeout=min(0.1, self._flush_interval_s))
            except queue.Empty:
                item = None
            if item is not None:
                if item is StopIteration:
                    break
                topic, data, log_time, publish_time = item
                with self._lock:
                    self._queued_bytes -= len(data)
                    channel = self._channels[topic]
                try:
                    with self._writer_lock:
                        data = self._exact_cdr(self._topic_types[topic], data)
                        self._writer.add_message(channel_id=channel, log_time=log_time, data=data,
                                                 publish_time=publish_time)
                except Exception as error:  # a malformed payload must not stop the recording
                    LOG.warning("dropping a message on %s that is not valid CDR: %s", topic, error)
                    self.stats.dropped[topic] += 1
                    continue
                self.stats.written[topic] += 1
                pending = True
            if pending and time.monotonic() - last_flush >= self._flush_interval_s:
                with self._writer_lock:
                    self._writer.flush()
                last_flush, pending = time.monotonic(), False

    def _exact_cdr(self, type_name: str, data: bytes) -> bytes:
        msgdef = self._typestore.get_msgdef(type_name)
        little_endian = data[1] == 1
        decode = msgdef.deserialize_cdr_le if little_endian else msgdef.deserialize_cdr_be
        _, end = decode(data[4:], 0, msgdef.cls, self._typestore)
        return data[:4 + end]

    def close(self) -> RecorderStats:
        """Write what is queued, the summary (with Statistics) and the footer; idempotent."""
        if self._closed:
            return self.stats
        self._closed = True
        self._queue.put(StopIteration)
        self._thread.join()
        with self._writer_lock:
            self._writer.finish()
        self._file.close()
        if self.stats.total_dropped:
            LOG.warning("recorder dropped %d messages on overload: %s", self.stats.total_dropped, dict(self.stats.dropped))
        return self.stats

    def __enter__(self) -> "McapRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclasses.dataclass
class RecordedMessage:
    topic: str
    type_name: str
    log_time_ns: int
    data: bytes


def read_messages(path: str | os.PathLike) -> Iterator[RecordedMessage]:
    """Every message of a bag in file order, also from a bag whose writer was killed (no footer):
    reading stops cleanly after the last complete chunk."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with open(path, "rb") as stream:
        reader = StreamReader(stream, skip_magic=False, emit_chunks=False)
        try:
            for record in reader.records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    channel = channels[record.channel_id]
                    schema = schemas.get(channel.schema_id)
                    yield RecordedMessage(channel.topic, schema.name if schema else "", record.log_time, record.data)
        except Exception as error:  # a truncated tail raises inside the stream reader
            LOG.info("%s ends without a complete record (%s): read up to the last whole chunk", path, error)


def is_complete(path: str | os.PathLike) -> bool:
    """True when the bag ends with an MCAP footer and magic (it was closed cleanly)."""
    with open(path, "rb") as stream:
        stream.seek(0, os.SEEK_END)
        if stream.tell() < 45:
            return False
        stream.seek(-8, os.SEEK_END)
        return stream.read(8) == b"\x89MCAP0\r\n"


def repair(src: str | os.PathLike, dst: str | os.PathLike) -> int:
    """Copy every readable message of ``src`` (e.g. a bag whose recorder was killed) into a
    complete bag ``dst``, schemas and channel metadata kept; returns the message count."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    count = 0
    with open(src, "rb") as stream, open(dst, "wb") as out:
        writer = Writer(out)
        writer.start(profile="ros2", library="vpg_executor.recorder.repair")
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        reader = StreamReader(stream, skip_magic=False, emit_chunks=False)
        try:
            for record in reader.records:
                if isinstance(record, Schema) and record.id not in schema_ids:
                    schemas[record.id] = record
                    schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                elif isinstance(record, Channel) and record.id not in channel_ids:
                    channels[record.id] = record
                    channel_ids[record.id] = writer.register_channel(
                        topic=record.topic, message_encoding=record.message_encoding,
                        schema_id=schema_ids.get(record.schema_id, 0), metadata=record.metadata)
                elif isinstance(record, Message):
                    writer.add_message(channel_id=channel_ids[record.channel_id], log_time=record.log_time,
                                       data=record.data, publish_time=record.publish_time, sequence=record.sequence)
                    count += 1
        except Exception as error:
            LOG.info("%s: stopped at a truncated record (%s)", src, error)
        writer.finish()
    return count


__all__ = ["McapRecorder", "RecordedMessage", "RecorderStats", "is_complete", "message_definition",
           "qos_profiles_yaml", "read_messages", "repair"]
