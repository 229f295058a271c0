"""A learner killed with SIGKILL resumes from its last checkpoint with its replay (issue 17's fault
handling): policy_node as a real process learns from Transition messages, is killed between two
checkpoints, and restarted with resume: its next checkpoint continues the count, and the replay
holds at least what the checkpoint before the kill held, plus what it learnt since.

The learner talks UDP only (config/fastdds_udp.xml), as a learner on another host than its cells
does. Over shared memory the restarted node received nothing in 2 of 5 full-suite runs (it passed
alone 8 of 8): a restart after SIGKILL on one machine is not covered here."""
import signal

import pytest

rclpy = pytest.importorskip("rclpy")
from vpg_interfaces.msg import Heightmap, Transition as TransitionMsg  # noqa: E402
from vpg_interfaces.srv import SelectAction  # noqa: E402

from conftest import CONFIG, node_env, spin_until  # noqa: E402
from test_policy_node import heightmap_msg  # noqa: E402
from vpg_policy.checkpoint import read_checkpoint  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
SAVE_INTERVAL = 3


def saved(checkpoint) -> tuple[int, int]:
    """(iteration, replay entries) of the checkpoint on disk; (-1, -1) while there is none."""
    if not checkpoint.exists():
        return -1, -1
    payload = read_checkpoint(checkpoint)
    return int(payload["iteration"]), int(payload["replay"]["ints"].shape[0])


class Feeder:
    """Publishes the two heightmaps of a transition and then the Transition that names them."""

    def __init__(self, node):
        self.node = node
        self.heightmaps = node.create_publisher(Heightmap, "/vpg/heightmap", 10)
        self.transitions = node.create_publisher(TransitionMsg, "/vpg/transitions", 10)
        self.sent = 0

    def connected(self) -> bool:
        return self.heightmaps.get_subscription_count() > 0 and self.transitions.get_subscription_count() > 0

    def send(self) -> None:
        before, after = 100 + 2 * self.sent, 101 + 2 * self.sent
        self.heightmaps.publish(heightmap_msg(before, seed=self.sent))
        self.heightmaps.publish(heightmap_msg(after, seed=self.sent + 1))
        msg = TransitionMsg(reward=0.5, change_detected=True)
        msg.action.primitive, msg.action.pixel_row, msg.action.pixel_col = 0, 100 + self.sent, 120
        msg.action.rotation_index = self.sent % 16
        msg.heightmap_before_stamp.sec, msg.heightmap_after_stamp.sec = before, after
        self.transitions.publish(msg)
        self.sent += 1


def start_policy(node_processes, *params, log):
    """policy_node with ``params``, its output in the file ``log`` (read on failure)."""
    argv = [node_processes.executable("policy_node"), "--ros-args", "-p", "max_heightmap_age_s:=60.0"]
    for param in params:
        argv += ["-p", param]
    return node_processes.start(*argv, stdout=open(log, "w"),
                                env=node_env(FASTRTPS_DEFAULT_PROFILES_FILE=CONFIG / "fastdds_udp.xml"))


def learn_until_saved(node, feeder, checkpoint, iteration, log, timeout_s=120.0) -> tuple[int, int]:
    """Feed transitions until a checkpoint of at least ``iteration`` is on disk."""
    def reached():
        if saved(checkpoint)[0] >= iteration:
            return True
        feeder.send()
        return False

    assert spin_until(node, reached, timeout_s=timeout_s, step_s=0.5), \
        f"no checkpoint of iteration {iteration} (on disk: {saved(checkpoint)}); policy_node said:\n" \
        f"{log.read_text()[-3000:]}"
    return saved(checkpoint)


def test_a_killed_learner_resumes_from_its_checkpoint_and_replay(node_processes, rclpy_node, tmp_path):
    checkpoint = tmp_path / "latest.pt"
    params = ["weights:=''", "training:=true", f"checkpoint_dir:={tmp_path}", f"save_interval:={SAVE_INTERVAL}"]
    learner = start_policy(node_processes, *params, log=tmp_path / "learner.log")
    feeder = Feeder(rclpy_node)
    assert spin_until(rclpy_node, feeder.connected, timeout_s=60.0), "policy_node did not subscribe"
    iteration, replay = learn_until_saved(rclpy_node, feeder, checkpoint, 2 * SAVE_INTERVAL, log=tmp_path / "learner.log")
    assert iteration % SAVE_INTERVAL == 0 and replay >= iteration > 0

    # Killed without warning, between two checkpoints (what it learnt since the last one is lost).
    feeder.send()
    learner.send_signal(signal.SIGKILL)
    learner.wait(timeout=30.0)
    assert saved(checkpoint)[0] >= iteration   # what is on disk still reads back whole
    # DDS forgets a killed participant only when its lease runs out; until then its endpoints
    # still count, and "connected" below would be about the dead node.
    assert spin_until(rclpy_node, lambda: not feeder.connected(), timeout_s=90.0), "the killed node is still matched"

    resumed = start_policy(node_processes, *params, "resume:=true", log=tmp_path / "resumed.log")
    client = rclpy_node.create_client(SelectAction, "/vpg/select_action")
    assert client.wait_for_service(timeout_sec=60.0)
    assert spin_until(rclpy_node, feeder.connected, timeout_s=60.0)
    on_disk = saved(checkpoint)
    after_iteration, after_replay = learn_until_saved(rclpy_node, feeder, checkpoint, on_disk[0] + SAVE_INTERVAL,
                                                      log=tmp_path / "resumed.log")
    # The count goes on from the checkpoint, not from 0, and the replay kept what it held (each
    # iteration adds its sample).
    assert after_iteration % SAVE_INTERVAL == 0 and after_iteration > on_disk[0], (on_disk, after_iteration)
    assert after_replay >= on_disk[1] + (after_iteration - on_disk[0]), (on_disk, after_replay)
    assert resumed.poll() is None
