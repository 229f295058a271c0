"""policy_node's weights parameter without ROS: every -p weights value on the command line must
name an existing file and be the value the node got (a parameter file's node section outranks a
plain -p, which used to serve the default weights silently); "" is the seeded initial weights."""
import pytest

from conftest import REPO
from vpg_policy.checkpoint import CheckpointError
from vpg_policy.weights_parameter import check_weights, command_line_weights, node_matches

DEFAULT = "weights/vpg_default.pt"


def test_command_line_weights_are_read_as_rcl_reads_them():
    argv = ["policy_node", "--ros-args", "-r", "__node:=policy_node", "--params-file", "policy.yaml",
            "-p", "weights:=/a.pt", "--param", "policy_node:weights:=''", "-p", "other_node:weights:=/b.pt",
            "-p", "**:weights:=c.pt", "-p", "weights_dir:=/d", "-p", "max_heightmap_age_s:=60.0",
            "--", "-p", "weights:=/after-ros-args.pt"]
    assert command_line_weights(argv, "/policy_node") == [
        ("-p weights:=/a.pt", "/a.pt"), ("-p policy_node:weights:=''", ""), ("-p **:weights:=c.pt", "c.pt")]
    assert command_line_weights(["policy_node", "-p", "weights:=/x.pt"], "/policy_node") == []
    assert node_matches("*", "/policy_node") and node_matches("ns/*", "/ns/policy_node")
    assert not node_matches("*", "/ns/policy_node") and node_matches("**", "/ns/policy_node")


def test_existing_and_seeded_weights_are_accepted(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)     # a relative path is found in the repository too
    assert check_weights(DEFAULT, []) == str(REPO / DEFAULT)
    assert check_weights(DEFAULT, [("-p weights:=" + DEFAULT, DEFAULT)]) == str(REPO / DEFAULT)
    assert check_weights("", [("-p weights:=''", "")]) == ""


@pytest.mark.parametrize("weights, given, expected", [
    ("/nonexistent.pt", [], "/nonexistent.pt does not exist (its value after every parameter file"),
    ("missing.pt", [], "missing.pt (relative to"),
    # The params file's policy_node section won: the node would have served the default.
    (DEFAULT, [("-p weights:=/nonexistent.pt", "/nonexistent.pt")],
     "/nonexistent.pt does not exist (-p weights:=/nonexistent.pt)"),
    (DEFAULT, [("-p weights:=weights/reactive.pt", "weights/reactive.pt")],
     "-p weights:=weights/reactive.pt was overridden by 'weights/vpg_default.pt'"),
    (DEFAULT, [("-p weights:=''", "")], "-p policy_node:weights:='' after the parameter files"),
    ("weights", [], "is a directory, not a checkpoint file"),
])
def test_missing_or_overridden_weights_are_refused(weights, given, expected):
    with pytest.raises(CheckpointError) as refused:
        check_weights(weights, given)
    message = str(refused.value)
    assert message.startswith("parameter weights: ") and expected in message, message
    assert "\n" not in message and message.endswith("not starting")


def test_policy_core_refuses_missing_weights_even_when_resuming(tmp_path):
    from vpg_policy.config import PolicyConfig
    from vpg_policy.policy_core import PolicyCore

    # /vpg/reset_weights would go back to weights_path later: it must exist from the start.
    with pytest.raises(CheckpointError, match="missing.pt does not exist"):
        PolicyCore(PolicyConfig(), weights_path=str(tmp_path / "missing.pt"), checkpoint_dir=str(tmp_path),
                   resume=True)
