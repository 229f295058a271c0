"""The cell's frames: robot_frame and camera_frame in both cell files, the calibration's static
transform (the config's numbers, normalised), the camera frame check, and tf2_msgs built with the
upstream type hash."""
import math

import numpy as np
import pytest

from conftest import CONFIG
from vpg_perception.cell_config import (BUILTIN_SIM_CELL, CAMERA_FRAME, ROBOT_FRAME, CellConfig, load_cell_config,
                                        pose_to_matrix)
from vpg_perception.frames import StaticTransform, camera_transform, frame_mismatch


@pytest.mark.parametrize("name", ["sim_cell.yaml", "real_cell.yaml"])
def test_both_cells_name_the_controller_base_and_the_realsense_colour_optical_frame(name):
    cell = load_cell_config(CONFIG / name)
    assert (cell.robot_frame, cell.camera_frame) == ("base", "camera_color_optical_frame")
    assert (ROBOT_FRAME, CAMERA_FRAME) == ("base", "camera_color_optical_frame")


@pytest.mark.parametrize("name", ["sim_cell.yaml", "real_cell.yaml"])
def test_camera_transform_carries_the_config_numbers(name):
    cell = load_cell_config(CONFIG / name)
    transform = camera_transform(cell.camera.pose_xyz_quat, cell.robot_frame, cell.camera_frame)
    assert transform == StaticTransform("base", "camera_color_optical_frame", tuple(cell.camera.pose_xyz_quat[:3]),
                                        tuple(cell.camera.pose_xyz_quat[3:]))


def test_camera_transform_is_the_pose_matrix_with_a_unit_quaternion():
    pose = [0.52, -0.03, 0.45, 0.9, 0.1, -0.05, 0.2]  # not unit length: normalised, sign kept
    transform = camera_transform(pose, "base", "camera_color_optical_frame")
    q = np.array(transform.rotation_xyzw)
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(q, np.array(pose[3:]) / np.linalg.norm(pose[3:]), atol=1e-12)
    rebuilt = pose_to_matrix([*transform.translation, *transform.rotation_xyzw])
    assert np.allclose(rebuilt, pose_to_matrix(pose), atol=1e-12)
    # A point 1 m along the optical axis lands where the heightmap code puts it (R p + t).
    point = rebuilt @ np.array([0.0, 0.0, 1.0, 1.0])
    assert np.allclose(point[:3], pose_to_matrix(pose)[:3, 2] + pose[:3])


@pytest.mark.parametrize("pose, frames, message", [
    ([0.0] * 6, ("base", "cam"), "7 numbers"),
    ([0.0, 0.0, math.nan, 0.0, 0.0, 0.0, 1.0], ("base", "cam"), "non-finite"),
    ([0.0] * 7, ("base", "cam"), "zero length"),
    ([0.0] * 6 + [1.0], ("base", "base"), "its own parent"),
    ([0.0] * 6 + [1.0], ("", "cam"), "robot_frame must be a non-empty"),
    ([0.0] * 6 + [1.0], ("base", "/camera_color_optical_frame"), "no leading '/'"),
    ([0.0] * 6 + [1.0], ("base link", "cam"), "white space"),
])
def test_camera_transform_refuses_bad_input_naming_it(pose, frames, message):
    with pytest.raises(ValueError, match=message):
        camera_transform(pose, *frames)


def test_cell_config_refuses_bad_frame_names():
    with pytest.raises(ValueError, match="camera_frame"):
        CellConfig.from_parameters({**BUILTIN_SIM_CELL, "camera_frame": ""})
    with pytest.raises(ValueError, match="both 'base'"):
        CellConfig.from_parameters({**BUILTIN_SIM_CELL, "camera_frame": "base"})
    # A file written before the frames existed reads as the defaults.
    old = {k: v for k, v in BUILTIN_SIM_CELL.items() if k not in ("robot_frame", "camera_frame")}
    assert CellConfig.from_parameters(old).robot_frame == "base"


def test_frame_check_accepts_the_configured_and_the_empty_frame_only():
    assert frame_mismatch("camera_color_optical_frame", "camera_color_optical_frame") is None
    assert frame_mismatch("", "camera_color_optical_frame") is None
    reason = frame_mismatch("camera_depth_optical_frame", "camera_color_optical_frame")
    assert "'camera_depth_optical_frame' is not camera_frame 'camera_color_optical_frame'" in reason
    assert "align_depth.enable:=true" in reason
    assert "align_depth" not in frame_mismatch("other_color_optical_frame", "camera_color_optical_frame")


@pytest.mark.ros
def test_tf2_msgs_has_the_upstream_type_and_hash(rclpy_node):
    tf2_msgs = pytest.importorskip("tf2_msgs.msg")
    from geometry_msgs.msg import TransformStamped

    msg = tf2_msgs.TFMessage(transforms=[TransformStamped()])
    assert list(msg.get_fields_and_field_types()) == ["transforms"]
    rclpy_node.create_publisher(tf2_msgs.TFMessage, "/vpg_test/tf_hash", 1)
    (info,) = rclpy_node.get_publishers_info_by_topic("/vpg_test/tf_hash")
    # The hash Jazzy's tf2_msgs announces (`ros2 topic info -v /tf` beside robot_state_publisher).
    assert str(info.topic_type_hash) == "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
