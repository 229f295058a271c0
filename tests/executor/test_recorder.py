"""MCAP recorder: rosbag2 layout read back by rosbags and mcap_ros2, bounded queue, SIGKILL
survival, and `vpg bag info`."""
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
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "flushed"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert not is_complete(path)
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
    assert repair(path, repaired) == len(positions)
    from rosbags.rosbag2 import Reader
    with Reader(repaired) as reader:
        assert reader.message_count == len(positions)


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
    assert bag_cli.main([str(tmp_path / "missing.mcap")]) == 2
