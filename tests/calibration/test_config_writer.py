"""Writing a calibration changes only the camera_pose and depth_scale lines, keeps a backup, and
refuses (file untouched) when the file does not have the expected layout."""
import difflib

import pytest
import yaml

from conftest import CONFIG
from vpg_perception.config_writer import update_calibration_text, write_calibration

POSE = [-0.49, 0.012, 0.705, 0.999, 0.01, -0.02, 0.003]


def changed_lines(old: str, new: str) -> list[str]:
    return [line for line in difflib.ndiff(old.splitlines(), new.splitlines()) if line[:1] in "+-"]


@pytest.mark.parametrize("name", ["sim_cell.yaml", "real_cell.yaml"])
def test_only_the_calibration_lines_change_and_a_backup_is_kept(tmp_path, name):
    path = tmp_path / name
    original = (CONFIG / name).read_bytes()
    path.write_bytes(original)
    backup = write_calibration(path, POSE, 1.0031)
    assert backup.read_bytes() == original
    new = path.read_text()
    changes = changed_lines(original.decode(), new)
    assert len(changes) == 4, changes  # camera_pose and depth_scale, each one line out, one in
    assert all(line[2:].lstrip().startswith(("camera_pose:", "depth_scale:")) for line in changes)
    shared = yaml.safe_load(new)["/**"]["ros__parameters"]
    assert shared["camera_pose"] == pytest.approx(POSE, abs=1e-6)
    assert shared["depth_scale"] == pytest.approx(1.0031)
    assert not list(tmp_path.glob(".*tmp*")), "temporary file left behind"


def test_depth_scale_is_added_with_a_comment_when_missing_and_comments_stay():
    text = ("# head\n/**:\n  ros__parameters:\n    # where the camera is\n"
            "    camera_pose: [0, 0, 1, 1, 0, 0, 0]  # from calibration\n    other: 3\nnode:\n"
            "  ros__parameters:\n    camera_pose: [9, 9, 9, 1, 0, 0, 0]\n")
    new = update_calibration_text(text, POSE, 0.998)
    lines = new.splitlines()
    assert lines[4].startswith("    camera_pose: [-0.490000") and lines[4].endswith("# from calibration")
    assert lines[5].lstrip().startswith("#") and lines[6] == "    depth_scale: 0.998000"
    assert lines[:4] == text.splitlines()[:4] and lines[7:] == text.splitlines()[5:]


def test_a_camera_pose_over_several_lines_is_replaced_whole():
    text = "/**:\n  ros__parameters:\n    camera_pose: [0, 0, 1,\n                  1, 0, 0, 0]\n    other: 3\n"
    new = update_calibration_text(text, POSE)
    assert yaml.safe_load(new)["/**"]["ros__parameters"] == {"camera_pose": pytest.approx(POSE), "other": 3}


@pytest.mark.parametrize("text, message", [
    ("node:\n  ros__parameters:\n    camera_pose: [0, 0, 1, 1, 0, 0, 0]\n", "no '/\\*\\*:' section"),
    ("/**:\n  ros__parameters:\n    workspace: [0, 1, 0, 1, 0, 1]\n", "no camera_pose line"),
])
def test_a_file_without_the_expected_layout_is_left_alone(tmp_path, text, message):
    path = tmp_path / "cell.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        write_calibration(path, POSE, 1.0)
    assert path.read_text() == text
    assert not (tmp_path / "cell.yaml.bak").exists()


def test_a_pose_next_to_a_rounding_boundary_reads_back():
    # qx and qy are just under a 6-place boundary: written at 8 places they round up (0.99904950,
    # 0.01000050), so comparing both sides rounded to 6 places again disagreed on the last digit.
    pose = [-0.49, 0.012, 0.705, 0.99904949999, 0.01000049999, -0.02, 0.003]
    text = "/**:\n  ros__parameters:\n    camera_pose: [0, 0, 1, 1, 0, 0, 0]\n    depth_scale: 1.0\n"
    new = update_calibration_text(text, pose, 1.00000049999)
    shared = yaml.safe_load(new)["/**"]["ros__parameters"]
    assert shared["camera_pose"][3:5] == [0.9990495, 0.0100005]
    assert shared["camera_pose"] == pytest.approx(pose, abs=5e-9)
    assert shared["depth_scale"] == 1.0
