"""MCAP recorder: rosbag2 layout read back by rosbags and mcap_ros2, bounded queue, SIGKILL
survival, `vpg bag info` and `vpg bag repair`."""
import json
import pathlib
import signal
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("rclpy")
from rclpy.serialization import serialize_message  # noqa: E402
from sensor_msgs.msg import Image, JointState  # noqa: E402
from vpg_interfaces.msg import Transition  # noqa: E402

from vpg_executor import bag_cli  # noqa: E402
from vpg_executor.recorder import McapRecorder, is_complete, message_definition, read_messages, repair  # noqa: E402


def write_sample_bag(path, joint_states=50, images=3):
    recorder = McapRecorder(path)
    recorder.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    recorder.add_topic("/camera/camera/color/image_raw", "sensor_msgs/msg/Image")
    recorder.add_topic("/vpg/transitions", "vpg_interfaces/msg/Transition")
    t0 = 1_000_000_000_000
    for i in range(joint_states):
        msg = JointState(name=["shoulder_pan_joint"], position=[0.01 * i])
        assert recorder.write("/joint_states", serialize_message(msg), log_time_ns=t0 + i * 8_000_000)
    image = Image(height=480, width=640, encoding="rgb8", step=1920,
                  data=np.random.default_rng(0).integers(0, 255, 640 * 480 * 3, dtype=np.uint8).tobytes())
    for i in range(images):
        recorder.write("/camera/camera/color/image_raw", serialize_message(image), log_time_ns=t0 + i * 33_000_000)
    recorder.write("/vpg/transitions", serialize_message(Transition(reward=0.5)), log_time_ns=t0 + 400_000_000)
    return recorder.close()


def test_schema_text_has_dependencies_after_separators():
    text = message_definition("vpg_interfaces/msg/Transition")
    assert text.startswith("# Outcome of one executed primitive")
    assert "\n" + "=" * 80 + "\nMSG: vpg_interfaces/msg/Action\n" in text
    assert "MSG: geometry_msgs/msg/PoseStamped" in text and "MSG: builtin_interfaces/msg/Time" in text
    assert text.count("MSG: std_msgs/msg/Header") == 1


def test_bag_reads_back_with_rosbags_and_mcap_ros2(tmp_path):
    path = tmp_path / "run.mcap"
    stats = write_sample_bag(path)
    assert stats.total_dropped == 0
    expected = {"/joint_states": 50, "/camera/camera/color/image_raw": 3, "/vpg/transitions": 1}

    from rosbags.rosbag2 import Reader
    with Reader(path) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == expected
        assert all(c.ext.offered_qos_profiles for c in reader.connections)

    from rosbags.highlevel import AnyReader
    with AnyReader([path]) as reader:
        decoded = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()]
    assert len(decoded) == 54
    assert decoded[-1].reward == 0.5

    from mcap_ros2.reader import read_ros2_messages
    counts = {}
    for message in read_ros2_messages(str(path)):
        counts[message.channel.topic] = counts.get(message.channel.topic, 0) + 1
    assert counts == expected

    from mcap.reader import make_reader
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary.statistics.message_count == 54
    assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}


def test_overload_drops_and_counts(tmp_path):
    recorder = McapRecorder(tmp_path / "small.mcap", queue_messages=4, queue_bytes=10_000)
    recorder.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    data = serialize_message(JointState(name=["a"] * 200))
    results = [recorder.write("/joint_states", data) for _ in range(200)]
    stats = recorder.close()
    assert not all(results)
    assert stats.dropped["/joint_states"] == results.count(False)
    assert stats.written["/joint_states"] + stats.dropped["/joint_states"] == 200


# Writes 200 messages, waits until all 200 can be read back from the file (a flush, the event the
# test needs before its SIGKILL), says so, and goes on writing at about 1 kHz until killed.
KILLED_WRITER = """
import sys, time
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from vpg_executor.recorder import McapRecorder, read_messages
recorder = McapRecorder(sys.argv[1], flush_interval_s=0.1)
recorder.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
i = 0
while True:
    recorder.write('/joint_states', serialize_message(JointState(name=['a'], position=[float(i)])))
    i += 1
    if i == 200:
        deadline = time.monotonic() + 30.0
        while sum(1 for _ in read_messages(sys.argv[1])) < 200 and time.monotonic() < deadline:
            time.sleep(0.01)
        readable = sum(1 for _ in read_messages(sys.argv[1]))
        print('flushed' if readable >= 200 else f'only {readable} of 200 messages readable after 30 s', flush=True)
    time.sleep(0.001)
"""


def test_bag_survives_sigkill_up_to_its_last_chunk(tmp_path):
    path = killed_bag(tmp_path / "killed.mcap")
    positions = [m for m in read_messages(path)]
    assert len(positions) >= 200
    info = bag_cli.bag_info(path)
    assert info["complete"] is False and info["topics"][0]["count"] == len(positions)

    from mcap.reader import NonSeekingReader
    from mcap.exceptions import EndOfFile
    from mcap_ros2.decoder import DecoderFactory
    decoded = []
    with open(path, "rb") as stream:
        try:
            for _, _, _, msg in NonSeekingReader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                    log_time_order=False):
                decoded.append(msg.position[0])
        except EndOfFile:
            pass
    assert decoded[:200] == [float(i) for i in range(200)]

    repaired = tmp_path / "repaired.mcap"
    assert repair(path, repaired).messages == len(positions)
    from rosbags.rosbag2 import Reader
    with Reader(repaired) as reader:
        assert reader.message_count == len(positions)
    check_readable(repaired, len(positions))


def check_readable(path, count):
    """mcap's indexed reader (summary and messages) and rosbags read ``path`` whole."""
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    with open(path, "rb") as stream:
        assert make_reader(stream).get_summary().statistics.message_count == count
    with open(path, "rb") as stream:
        assert sum(1 for _ in make_reader(stream).iter_messages()) == count
    with AnyReader([pathlib.Path(path)]) as reader:
        positions = [reader.deserialize(raw, c.msgtype).position[0] for c, _, raw in reader.messages()]
    assert positions == [float(i) for i in range(count)]


def killed_bag(path):
    proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "flushed"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert not is_complete(path)
    return path


VPG = pathlib.Path(sys.executable).parent / "vpg"


def vpg(*args):
    return subprocess.run([str(VPG), *map(str, args)], capture_output=True, text=True, timeout=120)


def test_vpg_bag_repair_of_a_killed_writer_never_overwrites_unless_asked(tmp_path):
    path = killed_bag(tmp_path / "killed.mcap")
    original = path.read_bytes()
    count = sum(1 for _ in read_messages(path))

    result = vpg("bag", "repair", path)
    assert result.returncode == 0, result.stderr
    default = tmp_path / "killed.repaired.mcap"
    assert f"-> {default}: {count} messages" in result.stdout and "cut" in result.stdout
    check_readable(default, count)
    assert path.read_bytes() == original

    # An existing output is kept, and so is the input named as output, unless asked.
    default.write_bytes(b"keep me")
    result = vpg("bag", "repair", path)
    assert result.returncode == 2 and "exists" in result.stderr and "--force" in result.stderr
    assert default.read_bytes() == b"keep me"
    for extra in ([], ["--force"]):
        result = vpg("bag", "repair", path, "-o", path, *extra)
        assert result.returncode == 2 and "is the input bag" in result.stderr and "--in-place" in result.stderr
        assert path.read_bytes() == original
    assert vpg("bag", "repair", path, "--force").returncode == 0
    check_readable(default, count)

    result = vpg("bag", "repair", path, "--in-place")
    assert result.returncode == 0, result.stderr
    assert is_complete(path)
    check_readable(path, count)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["killed.mcap", "killed.repaired.mcap"]


def test_bag_info_cli(tmp_path, capsys):
    path = tmp_path / "info.mcap"
    write_sample_bag(path, joint_states=10, images=1)
    assert bag_cli.main([str(path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["message_count"] == 12 and info["complete"]
    assert {t["topic"]: (t["type"], t["count"]) for t in info["topics"]}["/joint_states"] == ("sensor_msgs/msg/JointState", 10)
    assert info["duration_s"] == pytest.approx(0.4)
    assert bag_cli.main([str(path)]) == 0
    assert "/vpg/transitions" in capsys.readouterr().out
    # --bandwidth: each topic's serialized bytes, over the bag's duration.
    assert bag_cli.main([str(path), "--json", "--bandwidth"]) == 0
    rates = {t["topic"]: t for t in json.loads(capsys.readouterr().out)["topics"]}
    joint_bytes = sum(len(m.data) for m in read_messages(path) if m.topic == "/joint_states")
    assert rates["/joint_states"]["bytes"] == joint_bytes > 0
    assert rates["/joint_states"]["bytes_per_s"] == pytest.approx(joint_bytes / 0.4)
    assert bag_cli.main([str(path), "--bandwidth"]) == 0
    assert "MB/s" in capsys.readouterr().out
    assert bag_cli.main([str(tmp_path / "missing.mcap")]) == 2
    noise = tmp_path / "noise.mcap"
    noise.write_bytes(bytes(range(256)) * 100)
    capsys.readouterr()
    assert bag_cli.main([str(noise)]) == 1
    assert "not an MCAP file" in capsys.readouterr().err
    with pytest.raises(ValueError, match="not an MCAP file"):
        list(read_messages(noise))


def test_repair_keeps_every_whole_chunk_of_a_bag_cut_anywhere(tmp_path):
    # Every cut point a kill can leave (inside the header, a chunk, a message index or the
    # summary): the copy is complete and holds exactly the messages of the whole chunks before it.
    path = tmp_path / "whole.mcap"
    recorder = McapRecorder(path, chunk_size_bytes=600)
    recorder.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    for i in range(40):
        recorder.write("/joint_states", serialize_message(JointState(name=["a"], position=[float(i)])),
                       log_time_ns=1_000 + i)
    recorder.close()
    data = path.read_bytes()
    cut, out = tmp_path / "cut.mcap", tmp_path / "out.mcap"
    previous = 0
    from mcap.reader import make_reader
    for n, length in enumerate(range(8, len(data) + 1, max(1, len(data) // 80))):
        cut.write_bytes(data[:length])
        report = repair(cut, out, overwrite=True)
        assert report.messages >= previous  # a longer prefix never holds fewer messages
        previous = report.messages
        assert is_complete(out)
        if n % 8 == 0:  # rosbags too, on a sample (it is the slow reader)
            check_readable(out, report.messages)
        else:
            with open(out, "rb") as stream:
                reader = make_reader(stream)
                assert reader.get_summary().statistics.message_count == report.messages
                assert [m.log_time for _, _, m in reader.iter_messages()] == list(range(1_000, 1_000 + report.messages))
    assert previous == 40


@pytest.mark.skipif(not pathlib.Path("/dev/full").exists(), reason="needs /dev/full (a disk that is always full)")
def test_a_full_disk_stops_the_recording_with_a_reason_and_keeps_what_was_written(tmp_path):
    import os
    import time

    path = tmp_path / "full.mcap"
    recorder = McapRecorder(path, flush_interval_s=0.01)
    recorder.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    for i in range(20):
        assert recorder.write("/joint_states", serialize_message(JointState(name=["a"], position=[float(i)])))
    deadline = time.monotonic() + 30.0
    while sum(1 for _ in read_messages(path)) < 20 and time.monotonic() < deadline:  # on disk
        time.sleep(0.01)
    full = os.open("/dev/full", os.O_WRONLY)
    os.dup2(full, recorder._file.fileno())  # from here every write of the bag fails with ENOSPC
    os.close(full)
    data = serialize_message(JointState(name=["b"] * 50))
    while recorder.error is None and time.monotonic() < deadline:
        recorder.write("/joint_states", data)
        time.sleep(0.01)
    assert recorder.error is not None and "No space left" in str(recorder.error)
    assert recorder.write("/joint_states", data) is False
    stats = recorder.close()
    assert stats.dropped["/joint_states"] >= 1
    assert sum(1 for _ in read_messages(path)) >= 20  # what reached the disk before stays readable
