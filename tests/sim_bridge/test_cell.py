"""SimCell: kinematics, trajectory following, gripper, scenes, camera (in-process, no ROS)."""
import time

import numpy as np
import pytest

from motion import SEED_Q, dh_forward, move_tcp
from vpg_sim_bridge.cell import TrajectoryRejected
from vpg_sim_bridge.ground_truth import quaternion_to_matrix
from sim_fixtures import cell, lone_cube_case  # noqa: F401 (fixtures)


def test_tool_frames_follow_the_published_ur5_kinematics(cell):
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-3.0, 3.0, size=6)
        cell.set_joint_positions_now(q)
        position, quaternion = cell.tcp_pose()
        expected = dh_forward(q, cell.config.tool_length)
        np.testing.assert_allclose(position, expected[:3, 3], atol=1e-6)
        np.testing.assert_allclose(quaternion_to_matrix(quaternion), expected[:3, :3], atol=1e-6)
        np.testing.assert_allclose(cell.tool0_pose()[0], dh_forward(q, 0.0)[:3, 3], atol=1e-6)


def test_home_pose_keeps_the_arm_out_of_the_workspace(cell):
    np.testing.assert_allclose(cell.joint_positions(), cell.home_positions, atol=1e-9)
    x, y, _ = cell.tcp_pose()[0]
    assert not cell.config.workspace.contains_xy(x, y, margin_m=0.1)


def test_commanded_trajectory_is_tracked_within_0_01_rad(cell):
    cell.set_joint_positions_now(SEED_Q)
    target = SEED_Q + np.array([0.4, -0.3, 0.5, 0.3, -0.4, 1.0])
    times = np.linspace(0.5, 2.0, 4)
    waypoints = SEED_Q + np.outer(times / 2.0, target - SEED_Q)
    start = cell.sim_time_s
    cell.start_trajectory(times, waypoints)
    worst_midway = 0.0
    while cell.trajectory_active:
        cell.step()
        if cell.sim_time_s - start > 0.55:
            expected = SEED_Q + (cell.sim_time_s - start) / 2.0 * (target - SEED_Q)
            worst_midway = max(worst_midway, np.abs(cell.joint_positions() - expected).max())
    assert cell.sim_time_s - start == pytest.approx(2.0, abs=2 * cell.time_step_s)
    assert np.abs(cell.joint_positions() - target).max() < 0.01
    assert worst_midway < 0.05
    cell.step(48)
    assert np.abs(cell.joint_positions() - target).max() < 0.002


@pytest.mark.parametrize("times, positions, why", [
    ([1.0, 0.5], np.zeros((2, 6)), "increase strictly"),
    ([1.0], np.array([[0.0, 0.0, 3.5, 0.0, 0.0, 0.0]]), "elbow_joint"),
])
def test_bad_trajectory_is_rejected_and_nothing_moves(cell, times, positions, why):
    before = cell.joint_positions()
    with pytest.raises(TrajectoryRejected, match=why):
        cell.start_trajectory(times, positions)
    assert not cell.trajectory_active
    cell.step(120)
    np.testing.assert_allclose(cell.joint_positions(), before, atol=1e-4)


def test_gripper_opens_closes_and_reports_width(cell):
    assert cell.gripper_width() == pytest.approx(0.110, abs=1e-4)
    cell.command_gripper(0.03)
    assert cell.wait_gripper() == pytest.approx(0.03, abs=5e-4)
    cell.command_gripper(0.0)
    assert cell.wait_gripper() == pytest.approx(0.0, abs=5e-4)
    cell.command_gripper(0.5)  # clamped to the stroke
    assert cell.wait_gripper() == pytest.approx(0.110, abs=5e-4)


def grasp_and_carry(cell, case, yaw, rest_s=0.0):
    cell.reset_scene(test_case=str(case))
    cell.step(int(rest_s / cell.time_step_s))
    cell.set_joint_positions_now(SEED_Q)
    move_tcp(cell, [-0.5, 0.0, 0.15], yaw, 1.0)
    cell.command_gripper(0.11)
    cell.wait_gripper()
    move_tcp(cell, [-0.5, 0.0, 0.02], yaw, 0.8)
    cell.command_gripper(0.0)
    width = cell.wait_gripper()
    move_tcp(cell, [-0.5, 0.0, 0.25], yaw, 1.0)
    move_tcp(cell, [-0.4, 0.1, 0.25], yaw, 1.0)
    tcp = cell.tcp_pose()[0]
    cube = cell.object_states()[0]
    return width, cube.position - tcp


def test_grasped_cube_is_lifted_and_carried(cell, lone_cube_case):
    # After 2.5 s at rest the cube sleeps: the closing fingers must wake it.
    width, offset = grasp_and_carry(cell, lone_cube_case, yaw=0.3, rest_s=2.5)
    assert 0.045 < width < 0.075
    assert np.linalg.norm(offset[:2]) < 0.01 and abs(offset[2]) < 0.03


@pytest.mark.slow
def test_grasps_hold_at_20_yaws(cell, lone_cube_case):
    failures = []
    for yaw in np.linspace(-np.pi / 2, np.pi / 2, 20, endpoint=False) + 0.05:
        width, offset = grasp_and_carry(cell, lone_cube_case, yaw)
        if not (width > 0.045 and np.linalg.norm(offset) < 0.03):
            failures.append((round(float(yaw), 2), round(width, 4), offset.round(3).tolist()))
    assert not failures


def test_same_seed_gives_the_same_scene(cell):
    cell.reset_scene(8, seed=7)
    first = [(s.mesh, s.position.copy()) for s in cell.object_states()]
    cell.reset_scene(8, seed=8)
    other = [(s.mesh, s.position.copy()) for s in cell.object_states()]
    cell.reset_scene(8, seed=7)
    again = [(s.mesh, s.position.copy()) for s in cell.object_states()]
    assert [m for m, _ in first] == [m for m, _ in again]
    np.testing.assert_allclose([p for _, p in first], [p for _, p in again], atol=1e-9)
    assert not np.allclose([p for _, p in first], [p for _, p in other])


def test_random_drop_settles_inside_the_workspace(cell):
    count = cell.reset_scene(10, seed=3)
    assert count == cell.objects_in_workspace() >= 9
    for state in cell.object_states():
        linear, angular = cell.bullet.getBaseVelocity(cell.object_bodies()[state.name])
        assert np.linalg.norm(linear) < 0.02, state


@pytest.mark.slow
def test_random_scene_of_30_objects_resets_within_5_s(cell):
    # CPU time of this process: on the shared 2-core machine wall time also counts other people's jobs
    # (about 1.5 s of CPU; wall 1.1-2.5 s when the machine is quiet, 6-8 s at a load of 10).
    start = time.process_time()
    count = cell.reset_scene(30, seed=11)
    elapsed = time.process_time() - start
    assert elapsed <= 5.0, f"reset took {elapsed:.2f} s of CPU"
    assert count >= 25


def test_object_leaving_the_workspace_stops_counting(cell):
    cell.reset_scene(3, seed=1)
    assert cell.objects_in_workspace() == 3
    body = cell.object_bodies()["object_0"]
    drop = cell.config.drop_position
    cell.bullet.resetBasePositionAndOrientation(body, list(drop), [0, 0, 0, 1])
    cell.step(240)
    states = {s.name: s for s in cell.object_states()}
    assert not states["object_0"].in_workspace
    assert cell.objects_in_workspace() == 2


def test_camera_sees_the_table_at_true_metric_depth(cell):
    rgb, depth = cell.render_camera()
    assert rgb.shape == (480, 640, 3) and rgb.dtype == np.uint8
    assert depth.shape == (480, 640) and depth.dtype == np.float32
    camera_z = cell.config.camera.pose_xyz_quat[2]
    np.testing.assert_allclose(depth[200:280, 280:360], camera_z - cell.config.table_height, atol=1e-4)


def test_camera_projects_like_the_pinhole_model(cell, lone_cube_case):
    cell.reset_scene(test_case=str(lone_cube_case))
    cube = cell.object_states()[0]
    _, depth = cell.render_camera()
    top = cube.position + np.array([0.0, 0.0, 0.025])
    cam = cell.config.camera
    in_camera = np.linalg.inv(cam.pose_matrix) @ np.append(top, 1.0)
    u = cam.fx * in_camera[0] / in_camera[2] + cam.cx
    v = cam.fy * in_camera[1] / in_camera[2] + cam.cy
    # The cube top (5 cm wide) appears where the pinhole model puts it, at its true depth.
    assert depth[int(round(v)), int(round(u))] == pytest.approx(in_camera[2], abs=1e-3)
    rows, cols = np.nonzero(np.abs(depth - in_camera[2]) < 2e-3)
    assert abs(rows.mean() - v) < 1.0 and abs(cols.mean() - u) < 1.0
    side_px = cam.fx * 0.05 / in_camera[2]
    assert abs((cols.max() - cols.min() + 1) - side_px) < 3


def test_push_moves_a_block_that_has_come_to_rest(cell, lone_cube_case):
    cell.reset_scene(test_case=str(lone_cube_case))
    cell.step(int(3.0 / cell.time_step_s))  # long enough for the resting block to fall asleep
    start = cell.object_states()[0].position
    cell.set_joint_positions_now(SEED_Q)
    cell.command_gripper(0.0)
    cell.wait_gripper()
    move_tcp(cell, [-0.58, 0.0, 0.10], 0.0, 1.0)
    move_tcp(cell, [-0.58, 0.0, 0.015], 0.0, 0.8)
    move_tcp(cell, [-0.48, 0.0, 0.015], 0.0, 1.5)
    end = cell.object_states()[0].position
    assert end[0] - start[0] > 0.03, (start, end)
    assert abs(end[2] - start[2]) < 0.005


def test_oblique_camera_looks_at_the_workspace_from_45_degrees():
    from vpg_perception.cell_config import pose_to_matrix
    from vpg_sim_bridge.camera import oblique_camera_pose

    pose = pose_to_matrix(oblique_camera_pose(target_xyz=(-0.5, 0.0, 0.0), distance_m=0.9, elevation_deg=45.0))
    optical_z = pose[:3, 2]
    np.testing.assert_allclose(optical_z, [np.sqrt(0.5), 0.0, -np.sqrt(0.5)], atol=1e-9)
    np.testing.assert_allclose(pose[:3, 3] + 0.9 * optical_z, [-0.5, 0.0, 0.0], atol=1e-9)
    assert pose[2, 1] < 0  # image y (down in the picture) points down in the world


def test_arm_never_exceeds_the_speed_limit(cell):
    cell.set_joint_positions_now(SEED_Q)
    target = SEED_Q + np.array([1.5, 0.0, 0.0, 0.0, 0.0, 1.5])
    cell.start_trajectory([0.05], target.reshape(1, 6))  # asks for 30 rad/s
    fastest = 0.0
    for _ in range(int(1.0 / cell.time_step_s)):
        cell.step()
        fastest = max(fastest, np.abs(cell.joint_velocities()).max())
    assert fastest <= cell.limits.velocity_rad_s * 1.02
    assert np.abs(cell.joint_positions() - target).max() < 0.01  # 1.5 rad at pi rad/s takes 0.48 s
