"""MCAP recorder in the rosbag2 layout, as a pure library (no rclpy: callers hand it CDR bytes).

Layout, so that ``ros2 bag``, Foxglove, ``rosbags`` and ``mcap_ros2`` read it: profile ``ros2``;
one schema per type with encoding ``ros2msg`` (the .msg text, then each dependency after a line
of 80 ``=`` and ``MSG: pkg/msg/Type``); message encoding ``cdr``; channel metadata
``offered_qos_profiles`` as complete YAML; a Statistics record in the summary.

Bounded memory: ``write`` only queues (bounded by count and bytes; overload drops the message
and counts it per topic) and never waits; one thread writes chunks. Chunks are small and closed at
least every ``flush_interval_s``, so after a SIGKILL the file is readable up to its last chunk,
about the last quarter second short (see CHUNK_SIZE_BYTES): ``read_messages`` reads such a file,
and ``repair`` (``vpg bag repair``) copies it into a complete bag that every MCAP / rosbag2 reader
takes. ``check_mcap`` tells a bag, even a cut one, from a file that is none.
"""
from __future__ import annotations

import collections
import dataclasses
import logging
import math
import os
import pathlib
import queue
import re
import struct
import sys
import threading
import time
from typing import Iterator

from mcap.exceptions import EndOfFile
from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

LOG = logging.getLogger(__name__)

# What a kill -9 costs is the chunk still open plus what waits in the queue. A chunk is closed when
# it grows past CHUNK_SIZE_BYTES, or FLUSH_INTERVAL_S after the last close, whichever comes first.
# At the sim cell's rates one second is about 19 MB of CDR (measured from executor_node recording
# the sim graph: colour 640x480 rgb8, 922 kB, and aligned depth 16UC1, 614 kB, at 10 Hz; heightmaps,
# 351 kB, at 10 Hz; /joint_states and /onrobot/joint_states at 50 Hz, ~240 B each): so every camera
# frame closes a chunk (one each ~0.1 s) and the interval bounds the quiet stretches (joint states
# alone would take ~20 s to fill a chunk). A kill then loses at most FLUSH_INTERVAL_S plus the queue
# wait: 0.02 to 0.4 s in that graph, up to ~0.6 s with the 2-core machine heavily overloaded.
CHUNK_SIZE_BYTES = 512 * 1024
FLUSH_INTERVAL_S = 0.25
# A queue wait above this is logged: the writer is starved, and a kill would cost more than a second.
QUEUE_WAIT_WARNING_S = 0.5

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
    """Messages written and dropped (queue overload) per topic, and the longest a message waited
    in the queue (s): what a kill costs is that wait plus at most ``flush_interval_s``."""

    written: dict[str, int] = dataclasses.field(default_factory=lambda: collections.defaultdict(int))
    dropped: dict[str, int] = dataclasses.field(default_factory=lambda: collections.defaultdict(int))
    max_queue_wait_s: float = 0.0

    @property
    def total_dropped(self) -> int:
        return sum(self.dropped.values())


class McapRecorder:
    """Writes CDR messages to ``path`` (a ``.mcap``) from a background thread.

    chunk_size_bytes: chunk closed when it grows past this; flush_interval_s: and at least this
    often (so a killed recorder loses at most that much, plus the queue wait); queue_messages /
    queue_bytes: bounds of the pending queue (a message that does not fit is dropped and counted).
    ``error`` is set (and later writes dropped) once the file cannot be written.
    """

    def __init__(self, path: str | os.PathLike, chunk_size_bytes: int = CHUNK_SIZE_BYTES,
                 flush_interval_s: float = FLUSH_INTERVAL_S,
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
        # On disk at once: a bag killed before its first chunk still starts with the MCAP magic.
        self._file.flush()
        self._flush_interval_s = flush_interval_s
        self._queue: queue.Queue = queue.Queue(maxsize=queue_messages)
        self._queue_bytes_limit = queue_bytes
        self._queued_bytes = 0
        self._lock = threading.Lock()
        self._register_lock = threading.Lock()
        # The mcap Writer is not thread-safe: registrations (callers) and writes (thread) share it.
        self._writer_lock = threading.Lock()
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._topic_types: dict[str, str] = {}
        # rclpy's serialize_message pads its buffer with up to a few stray bytes past the CDR end;
        # rosbags refuses such messages, so each is cut to its exact CDR length before writing.
        self._typestore = get_typestore(Stores.EMPTY)
        self.stats = RecorderStats()
        # Set when the bag can no longer be written (disk full, file gone): writes are then
        # dropped and counted, and the bag keeps what reached the disk before (repair reads it).
        self.error: OSError | None = None
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="mcap-recorder", daemon=True)
        self._thread.start()

    def add_topic(self, topic: str, type_name: str, qos_yaml: str | None = None) -> None:
        """Register a topic of ``pkg/msg/Type`` (idempotent)."""
        # Parsing a type and generating its deserializer takes tens of ms (more on a loaded
        # machine): done here, under a lock of its own, so neither ``write`` nor the writer thread
        # (whose chunks bound what a kill loses) ever waits for a new topic.
        with self._register_lock:
            if topic in self._channels:
                return
            if type_name not in self._schemas:
                definition = message_definition(type_name)
                self._typestore.register(get_types_from_msg(definition, type_name))
                self._typestore.get_msgdef(type_name)
                with self._writer_lock:
                    self._schemas[type_name] = self._writer.register_schema(
                        name=type_name, encoding="ros2msg", data=definition.encode())
            with self._writer_lock:
                channel = self._writer.register_channel(
                    topic=topic, message_encoding="cdr", schema_id=self._schemas[type_name],
                    metadata={"offered_qos_profiles": qos_yaml or qos_profiles_yaml()})
            with self._lock:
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
            if self.error is not None or self._queued_bytes + len(data) > self._queue_bytes_limit:
                self.stats.dropped[topic] += 1
                return False
            try:
                self._queue.put_nowait((topic, bytes(data), now, now if publish_time_ns is None else int(publish_time_ns),
                                        time.monotonic()))
            except queue.Full:
                self.stats.dropped[topic] += 1
                return False
            self._queued_bytes += len(data)
        return True

    def _run(self) -> None:
        try:
            self._write_loop()
        except OSError as error:
            with self._lock:
                self.error = error
            LOG.error("recording to %s stopped: %s; the bag holds what was written before (vpg bag repair "
                      "makes it complete)", self.path, error)

    def _write_loop(self) -> None:
        last_flush = time.monotonic()
        last_lag_warning = -math.inf
        pending = False
        while True:
            try:
                item = self._queue.get(timeout=min(0.1, self._flush_interval_s))
            except queue.Empty:
                item = None
            if item is not None:
                if item is StopIteration:
                    break
                topic, data, log_time, publish_time, queued_at = item
                wait = time.monotonic() - queued_at
                self.stats.max_queue_wait_s = max(self.stats.max_queue_wait_s, wait)
                if wait > QUEUE_WAIT_WARNING_S and queued_at - last_lag_warning > 10.0:
                    LOG.warning("the recorder is %.1f s behind its input (CPU starved?): a kill now loses that "
                                "much more than the %.2f s flush interval", wait, self._flush_interval_s)
                    last_lag_warning = queued_at
                with self._lock:
                    self._queued_bytes -= len(data)
                    channel = self._channels[topic]
                try:
                    data = self._exact_cdr(self._topic_types[topic], data)
                except Exception as error:  # a malformed payload must not stop the recording
                    LOG.warning("dropping a message on %s that is not valid CDR: %s", topic, error)
                    self.stats.dropped[topic] += 1
                    continue
                with self._writer_lock:
                    self._writer.add_message(channel_id=channel, log_time=log_time, data=data,
                                             publish_time=publish_time)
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
        while self._thread.is_alive():  # a writer stopped by an error no longer takes the sentinel
            try:
                self._queue.put(StopIteration, timeout=0.1)
                break
            except queue.Full:
                continue
        self._thread.join()
        if self.error is None:
            try:
                with self._writer_lock:
                    self._writer.finish()
            except OSError as error:
                self.error = error
                LOG.error("closing %s failed: %s; vpg bag repair makes a complete copy", self.path, error)
        try:
            self._file.close()
        except OSError as error:
            LOG.error("closing %s failed: %s", self.path, error)
        while True:  # what was still queued when the writer stopped counts as dropped
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if item is not StopIteration:
                self.stats.dropped[item[0]] += 1
        if self.stats.total_dropped:
            LOG.warning("recorder dropped %d messages on overload: %s", self.stats.total_dropped, dict(self.stats.dropped))
        return self.stats

    def __enter__(self) -> "McapRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


MCAP_MAGIC = b"\x89MCAP0\r\n"


class NotMcapError(ValueError):
    """The file does not start with the MCAP magic bytes, so it is no bag (not even a cut one)."""


def check_mcap(path: str | os.PathLike) -> pathlib.Path:
    """``path`` as a Path once it is a file that starts with the MCAP magic; FileNotFoundError
    (missing or not a file) or NotMcapError otherwise. A recorder killed at any point has already
    written the magic, so a file without it was never a bag."""
    path = pathlib.Path(path)
    if not path.is_file():
        what = "is a directory" if path.is_dir() else "does not exist"
        raise FileNotFoundError(f"{path} {what}; give the .mcap file of a recorded run (bags/<run>.mcap)")
    with open(path, "rb") as stream:
        head = stream.read(len(MCAP_MAGIC))
    if not head:
        raise NotMcapError(f"{path} is not an MCAP file: it is empty (a recorder stopped before it wrote "
                           "anything leaves such a file); give a .mcap bag recorded by executor_node")
    if head != MCAP_MAGIC:
        raise NotMcapError(f"{path} is not an MCAP file: it does not start with the MCAP magic bytes "
                           f"(first bytes {head!r}); give a .mcap bag recorded by executor_node")
    return path


@dataclasses.dataclass
class RecordedMessage:
    topic: str
    type_name: str
    log_time_ns: int
    data: bytes


def read_messages(path: str | os.PathLike) -> Iterator[RecordedMessage]:
    """Every message of a bag in file order, also from a bag whose writer was killed (no footer):
    reading stops cleanly after the last complete chunk. NotMcapError for a file that is no bag."""
    check_mcap(path)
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
        return stream.read(8) == MCAP_MAGIC


@dataclasses.dataclass
class RepairReport:
    """What ``repair`` copied: messages per topic, whether the input was already complete, and
    how many bytes at its end held no whole record (the chunk the kill cut off) and why."""

    path: str
    messages: int
    topics: dict[str, int]
    input_complete: bool
    unreadable_tail_bytes: int
    stop_reason: str | None


def _same_file(a: pathlib.Path, b: pathlib.Path) -> bool:
    try:
        return a.samefile(b)
    except OSError:
        return a.resolve() == b.resolve()


def repair(src: str | os.PathLike, dst: str | os.PathLike, overwrite: bool = False,
           replace_input: bool = False) -> RepairReport:
    """Copy every readable message of ``src`` (e.g. a bag whose recorder was killed) into a
    complete bag ``dst`` (summary, Statistics and footer), schemas and channel metadata kept.

    ``dst`` is written beside itself under a temporary name and moved into place only when
    finished, so a failure leaves any existing file as it was. An existing ``dst`` is replaced
    only with ``overwrite``, and ``src`` itself only with ``replace_input``. Raises
    FileNotFoundError / NotMcapError for a bad ``src``, FileExistsError for a refused ``dst``."""
    src = check_mcap(src)
    dst = pathlib.Path(dst)
    if dst.exists() and _same_file(src, dst):
        if not replace_input:
            raise FileExistsError(f"the output {dst} is the input bag; choose another output, or ask to "
                                  "replace the input (vpg bag repair --in-place)")
    elif dst.exists() and not overwrite:
        raise FileExistsError(f"the output {dst} exists; choose another output or allow replacing it (--force)")
    if dst.is_dir():
        raise FileExistsError(f"the output {dst} is a directory; give a file name")
    if not dst.parent.is_dir():
        raise FileNotFoundError(f"the output directory {dst.parent} does not exist; create it first")
    size = src.stat().st_size
    input_complete = is_complete(src)
    topics: dict[str, int] = collections.Counter()
    good_offset, stop_reason = len(MCAP_MAGIC), None
    tmp = dst.parent / f".{dst.name}.repair-{os.getpid()}"
    try:
        with open(src, "rb") as stream, open(tmp, "wb") as out:
            writer = Writer(out)
            started = False
            schema_ids: dict[int, int] = {}
            channel_ids: dict[int, int] = {}
            channel_topics: dict[int, str] = {}
            # CRCs checked, so a chunk damaged rather than cut ends the copy instead of entering it.
            reader = StreamReader(stream, skip_magic=False, emit_chunks=False, validate_crcs=True)
            try:
                for record in reader.records:
                    if not started:  # the profile of the input's Header (always its first record)
                        writer.start(profile=record.profile if isinstance(record, Header) else "ros2",
                                     library="vpg_executor.recorder.repair")
                        started = True
                    if isinstance(record, Schema) and record.id not in schema_ids:
                        schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                    elif isinstance(record, Channel) and record.id not in channel_ids:
                        channel_ids[record.id] = writer.register_channel(
                            topic=record.topic, message_encoding=record.message_encoding,
                            schema_id=schema_ids.get(record.schema_id, 0), metadata=record.metadata)
                        channel_topics[record.id] = record.topic
                    elif isinstance(record, Message):
                        writer.add_message(channel_id=channel_ids[record.channel_id], log_time=record.log_time,
                                           data=record.data, publish_time=record.publish_time,
                                           sequence=record.sequence)
                        topics[channel_topics[record.channel_id]] += 1
                    elif isinstance(record, Metadata):
                        writer.add_metadata(record.name, record.metadata)
                    elif isinstance(record, Attachment):
                        writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type,
                                              record.data)
                    # The reader yields a chunk's records only once the whole chunk is read.
                    good_offset = stream.tell()
            except (EndOfFile, struct.error):
                stop_reason = "the file ends inside a record, cut while it was written"
            except Exception as error:  # a damaged tail: everything before it is copied
                stop_reason = f"a damaged record ({type(error).__name__}: {error})"
            if stop_reason is not None:
                LOG.info("%s: copied up to byte %d: %s", src, good_offset, stop_reason)
            if not started:
                writer.start(profile="ros2", library="vpg_executor.recorder.repair")
            writer.finish()
        os.replace(tmp, dst)
    finally:
        tmp.unlink(missing_ok=True)
    return RepairReport(str(dst), int(sum(topics.values())), dict(topics), input_complete,
                        0 if stop_reason is None else max(0, size - good_offset), stop_reason)


__all__ = ["MCAP_MAGIC", "McapRecorder", "NotMcapError", "RecordedMessage", "RecorderStats", "RepairReport",
           "check_mcap", "is_complete", "message_definition", "qos_profiles_yaml", "read_messages", "repair"]
