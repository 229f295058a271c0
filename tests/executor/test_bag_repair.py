"""Bags that survive a kill -9, as a user meets them: executor_node recording the sim graph is
SIGKILLed, ``vpg bag repair`` (a real process) writes a copy that mcap's indexed reader and
rosbags read, holding everything but about the last second; ``vpg bag info`` / ``repair`` refuse
a file that is no MCAP with exit 1, and a missing one with exit 2."""
import collections
import hashlib
import os
import pathlib
import random
import signal
import subprocess
import sys
import time

import pytest

from conftest import CONFIG, node_env, spin_until

rclpy = pytest.importorskip("rclpy")
from sensor_msgs.msg import JointState  # noqa: E402

from vpg_executor.recorder import is_complete  # noqa: E402

VPG = pathlib.Path(sys.executable).parent / "vpg"
JOINT_STATES = "/joint_states"
COLOR = "/camera/camera/color/image_raw"
DEPTH = "/camera/camera/aligned_depth_to_color/image_raw"
HEIGHTMAP = "/vpg/heightmap"
# "About a second": what a kill may cost, in the sim's own clock (which never runs faster than
# the wall clock, so the recorder's wall-clock flush bound holds in it too). Measured 0.02-0.4 s,
# 0.64 s at load 12-15; the bound leaves room for a loaded CI machine and still catches a
# recorder that keeps seconds in memory (64 MiB chunks: 3.8 s).
MAX_LOSS_S = 1.5
# The transport itself loses a few samples on a loaded machine, in bursts of up to ~140 ms that hit
# every fast topic at once, the test's own subscriber too (`vpg bench recording` beside two busy
# processes: 0-10 of ~1450 joint states in 20 s, 99.3-100 % complete; the CI run of 2026-12-16
# missed 8 of 126). That is not what a kill costs: what repair must keep is checked against what
# the recorder had put on disk; the subscriber's view only bounds the transport's loss.
MIN_TRANSPORT_COMPLETENESS = 0.95


def run_vpg(*args, timeout_s=120.0):
    return subprocess.run([str(VPG), *map(str, args)], capture_output=True, text=True, timeout=timeout_s,
                          env=node_env())


def digest(path: pathlib.Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


class LiveBag:
    """Reads what a bag has on disk while its recorder still writes it (messages per topic, joint
    state stamps): each poll goes on from the end of the last whole top-level record (a chunk)."""

    def __init__(self, path: pathlib.Path):
        self.path, self.offset, self.topics, self.stamps = path, 8, {}, []
        self.counts = collections.Counter()

    def poll(self) -> None:
        from mcap.records import Channel, Message
        from mcap.stream_reader import StreamReader
        from rclpy.serialization import deserialize_message

        if not self.path.exists():
            return
        with open(self.path, "rb") as stream:
            stream.seek(self.offset)
            try:
                for record in StreamReader(stream, skip_magic=True).records:
                    if isinstance(record, Channel):
                        self.topics[record.id] = record.topic
                    elif isinstance(record, Message):
                        topic = self.topics.get(record.channel_id)
                        self.counts[topic] += 1
                        if topic == JOINT_STATES:
                            self.stamps.append(stamp_s(deserialize_message(record.data, JointState)))
                    self.offset = stream.tell()
            except Exception:  # the record still being written: the next poll reads it whole
                pass


def wait_for_lines(proc, texts, timeout_s=90.0):
    """Read the node's output until every one of ``texts`` was printed (its log is the only signal
    that a topic is subscribed)."""
    missing, seen = set(texts), []
    deadline = time.monotonic() + timeout_s
    while missing and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        missing = {t for t in missing if t not in line}
    assert not missing, f"{sorted(missing)} not printed within {timeout_s} s; output:\n{''.join(seen)}"


@pytest.mark.ros
@pytest.mark.slow
def test_a_kill_9_of_the_recording_executor_leaves_a_bag_that_repairs_to_all_but_the_last_second(
        node_processes, rclpy_node, tmp_path):
    # The executor records the sim cell (camera, heightmaps, joint states: ~19 MB/s of CDR).
    params = ["--ros-args", "--params-file", str(CONFIG / "sim_cell.yaml")]
    node_processes.start(node_processes.executable("sim_node"), *params, "-p", "default_num_objects:=2")
    node_processes.start(node_processes.executable("heightmap_node"), *params)
    executor = node_processes.start(node_processes.executable("executor_node"), *params, "-p", "record:=true",
                                    "-p", "record_name:=killed", "-p", f"record_dir:={tmp_path}")
    bag = tmp_path / "killed.mcap"
    wait_for_lines(executor, [f"recording {t} " for t in (JOINT_STATES, COLOR, DEPTH, HEIGHTMAP)])

    joints = []
    rclpy_node.create_subscription(JointState, JOINT_STATES, lambda m: joints.append(stamp_s(m)), 50)
    # A few seconds of the cell's full data rate (camera, heightmaps, joint states). Meanwhile the
    # bag on disk never lags what the test sees by more than the second a kill may cost (before
    # anything is on disk, the lag counts from the first joint state the test saw).
    live, lags, next_poll = LiveBag(bag), [], [0.0]

    def recorded_enough():
        if joints and time.monotonic() >= next_poll[0]:
            newest = max(joints)
            live.poll()
            lags.append(newest - max(live.stamps, default=joints[0]))
            next_poll[0] = time.monotonic() + 0.2
        return (joints and joints[-1] - joints[0] >= 4.0
                and all(live.counts[topic] >= 2 for topic in (COLOR, DEPTH, HEIGHTMAP)))

    assert spin_until(rclpy_node, recorded_enough, 90.0), \
        f"{len(joints)} joint states seen; on disk {dict(live.counts)}"
    assert live.stamps and max(lags) <= MAX_LOSS_S, \
        f"the bag on disk lagged the joint states by up to {max(lags):.2f} s (sim) while recording"
    last_seen = max(joints)
    os.killpg(executor.pid, signal.SIGKILL)
    executor.wait(timeout=30.0)
    assert not is_complete(bag)
    killed_digest = digest(bag)

    repaired = tmp_path / "repaired.mcap"
    result = run_vpg("bag", "repair", bag, "-o", repaired)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f"-> {repaired}" in result.stdout
    assert digest(bag) == killed_digest, "repair changed its input"

    from mcap.reader import make_reader
    with open(repaired, "rb") as stream:
        summary = make_reader(stream).get_summary()
    counts = {summary.channels[i].topic: n for i, n in summary.statistics.channel_message_counts.items()}
    with open(repaired, "rb") as stream:
        assert sum(1 for _ in make_reader(stream).iter_messages()) == summary.statistics.message_count

    from rosbags.highlevel import AnyReader
    bag_joints = []
    with AnyReader([repaired]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections if c.msgcount} == counts
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)  # every message decodes
            if connection.topic == JOINT_STATES:
                bag_joints.append(stamp_s(msg))
    assert bag_joints and max(bag_joints) >= last_seen - MAX_LOSS_S, \
        f"the repaired bag ends {last_seen - max(bag_joints, default=joints[0]):.2f} s (sim) or more before the " \
        f"last joint state seen at the kill; it holds {counts}"
    assert all(counts.get(topic, 0) >= live.counts[topic] for topic in live.counts), (counts, live.counts)
    recorded = set(bag_joints)
    on_disk = [s for s in live.stamps if s <= last_seen - MAX_LOSS_S]
    assert on_disk and all(s in recorded for s in on_disk), \
        f"repair lost {sum(s not in recorded for s in on_disk)} of the {len(on_disk)} joint states on disk before the kill"
    expected = [s for s in joints if min(bag_joints) <= s <= last_seen - MAX_LOSS_S]
    missing = sum(s not in recorded for s in expected)
    assert expected and missing <= (1.0 - MIN_TRANSPORT_COMPLETENESS) * len(expected), \
        f"{missing} of {len(expected)} joint states the test received are missing from the bag before the last second"


def test_bag_commands_refuse_a_file_that_is_not_mcap(tmp_path):
    noise = tmp_path / "noise.mcap"
    noise.write_bytes(random.Random(15).randbytes(200_000))
    before = sorted(p.name for p in tmp_path.iterdir())

    info = run_vpg("bag", "info", noise)
    assert info.returncode == 1, info.stdout + info.stderr
    assert "not an MCAP file" in info.stderr and str(noise) in info.stderr
    assert "truncated" not in info.stdout + info.stderr

    repair = run_vpg("bag", "repair", noise)
    assert repair.returncode == 1, repair.stdout + repair.stderr
    assert "not an MCAP file" in repair.stderr and "nothing written" in repair.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before

    empty = tmp_path / "empty.mcap"
    empty.touch()
    info = run_vpg("bag", "info", empty)
    assert info.returncode == 1 and "not an MCAP file" in info.stderr and "empty" in info.stderr

    for command in ("info", "repair"):
        missing = run_vpg("bag", command, tmp_path / "missing.mcap")
        assert missing.returncode == 2, missing.stdout + missing.stderr
        assert "does not exist" in missing.stderr
    assert not (tmp_path / "missing.repaired.mcap").exists()
