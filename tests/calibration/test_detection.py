"""The simulated checkerboard on the tool: drawn only when asked for, found in a rendered frame, and
its centre's camera point lands on the robot's target point through the true camera pose."""
import numpy as np
import pytest

from conftest import CONFIG
from vpg_executor.kinematics import UR5Kinematics
from vpg_perception.calibration_target import (CheckerboardTarget, DetectionError, depth_at, detect_target,
                                               target_point_in_base)
from vpg_perception.cell_config import load_cell_config
from vpg_sim_bridge.cell import SimCell
from vpg_sim_bridge.robot_urdf import ur5_rg2_urdf

CONFIG_SIM = load_cell_config(CONFIG / "sim_cell.yaml")
TARGET = CheckerboardTarget()


@pytest.fixture
def target_cell():
    cell = SimCell(CONFIG_SIM, calibration_target=TARGET)
    yield cell
    cell.close()


def pose_tool(cell, tcp, yaw=1.5708):
    kinematics = UR5Kinematics(CONFIG_SIM.tool_length, (6.283185,) * 2 + (3.141593,) + (6.283185,) * 3, 0.06)
    cell.set_joint_positions_now(kinematics.solve_top_down(tcp, yaw, cell.joint_positions()))
    return kinematics.forward_tool0(cell.joint_positions())


def test_the_target_is_drawn_only_when_asked_for():
    assert "calibration_target" not in ur5_rg2_urdf()
    assert "calibration_target" in ur5_rg2_urdf(calibration_target=TARGET)
    plain = SimCell(CONFIG_SIM)
    try:
        links = {plain.bullet.getJointInfo(plain.robot_body, j)[12].decode()
                 for j in range(plain.bullet.getNumJoints(plain.robot_body))}
        assert "calibration_target" not in links
    finally:
        plain.close()


@pytest.mark.parametrize("tcp", [(-0.44, -0.12, 0.05), (-0.3, -0.12, 0.2), (-0.37, 0.12, 0.125)])
def test_detected_centre_maps_onto_the_robot_point(target_cell, tcp):
    tool0 = pose_tool(target_cell, tcp)
    rgb, depth = target_cell.render_camera()
    found = detect_target(rgb, depth, CONFIG_SIM.camera.intrinsics, TARGET)
    in_base = CONFIG_SIM.camera.pose_matrix[:3, :3] @ found.camera_point_m + CONFIG_SIM.camera.pose_matrix[:3, 3]
    # Sub-pixel corners and exact depth: within 1.5 mm at 0.45-0.6 m.
    assert np.linalg.norm(in_base - target_point_in_base(tool0, TARGET)) < 0.0015
    assert found.corners_px.shape == (TARGET.inner_corners[0] * TARGET.inner_corners[1], 2)


def test_no_board_and_no_depth_are_clear_errors(target_cell):
    plain = SimCell(CONFIG_SIM)
    try:
        pose_tool(plain, (-0.37, 0.0, 0.125))
        rgb, depth = plain.render_camera()
    finally:
        plain.close()
    with pytest.raises(DetectionError, match="not found"):
        detect_target(rgb, depth, CONFIG_SIM.camera.intrinsics, TARGET)
    with pytest.raises(DetectionError, match="no depth"):
        depth_at(np.zeros((480, 640), np.float32), 320.0, 240.0)


def test_true_camera_pose_moves_only_the_rendering():
    moved = [-0.45, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0]
    cell = SimCell(CONFIG_SIM, calibration_target=TARGET, true_camera_pose=moved)
    try:
        assert cell.config.camera.pose_xyz_quat == CONFIG_SIM.camera.pose_xyz_quat
        tool0 = pose_tool(cell, (-0.37, 0.0, 0.125))
        rgb, depth = cell.render_camera()
        found = detect_target(rgb, depth, CONFIG_SIM.camera.intrinsics, TARGET)
    finally:
        cell.close()
    # Seen from 5 cm further along base +x, the board sits 5 cm further along -x in the camera frame.
    expected = target_point_in_base(tool0, TARGET) - np.array(moved[:3])
    assert found.camera_point_m[0] == pytest.approx(expected[0], abs=0.0015)
