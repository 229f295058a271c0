"""Primitives on the in-process SimCell: grasps of a lone 5 cm cube at 20 yaw angles, a push of
10 cm, safety refusals before anything moves, and limits on every executed trajectory."""
import math

import numpy as np
import pytest

pytest.importorskip("pybullet")
from vpg_perception.cell_config import find_config_dir, load_cell_config, read_node_parameters  # noqa: E402
from vpg_sim_bridge.cell import SimCell  # noqa: E402

from vpg_executor import primitives  # noqa: E402
from vpg_executor.config import ExecutorConfig  # noqa: E402
from vpg_executor.kinematics import UR5Kinematics  # noqa: E402
from vpg_executor.motion import Arm, SafetyError  # noqa: E402
from vpg_executor.sim_motion import SimCellBackend  # noqa: E402
from vpg_executor.trajectory import check_limits  # noqa: E402

CONFIG_PATH = find_config_dir() / "sim_cell.yaml"
CELL_CONFIG = load_cell_config(CONFIG_PATH)
EXECUTOR_CONFIG = ExecutorConfig.from_parameters(read_node_parameters(CONFIG_PATH, "executor_node"))
CUBE_HALF_M = 0.025


@pytest.fixture(scope="module")
def cell():
    sim = SimCell(CELL_CONFIG)
    yield sim
    sim.close()


def place_lone_cube(cell, tmp_path, x, y, yaw=0.0):
    """A test-case file with one cube (4.obj) resting on the table: the cell's own scene loader."""
    path = tmp_path / "lone_cube.txt"
    path.write_text(f"4.obj 0.35 0.63 0.31 {x} {y} {CUBE_HALF_M + 0.001} 0 0 {yaw}\n")
    assert cell.reset_scene(test_case=str(path)) == 1
    return cell.object_states()[0].position


def make_arm(cell):
    backend = SimCellBackend(cell, EXECUTOR_CONFIG)
    phases = []
    return Arm(backend, CELL_CONFIG, EXECUTOR_CONFIG, on_phase=phases.append), backend, phases


def assert_trajectories_safe(arm, backend):
    kin = UR5Kinematics(CELL_CONFIG.tool_length, EXECUTOR_CONFIG.joint_position_limits)
    ws, margin = CELL_CONFIG.workspace, EXECUTOR_CONFIG.workspace_margin_m
    for trajectory in backend.executed:
        assert check_limits(trajectory.times_s, trajectory.positions_rad, EXECUTOR_CONFIG.limits).ok, trajectory.label
        tcp = kin.forward_tool0_batch(trajectory.positions_rad)
        tcp_z = tcp[:, 2, 3] + kin.tool_length_m * tcp[:, 2, 2]
        assert tcp_z.min() >= CELL_CONFIG.table_height + EXECUTOR_CONFIG.min_tcp_height_m - 1e-6, trajectory.label
    for record in arm.history:
        if record.tcp_target is not None and record.label != "drop":
            assert ws.contains_xy(record.tcp_target[0], record.tcp_target[1], margin), record.label


@pytest.mark.slow
def test_grasp_lone_cube_succeeds_at_20_yaw_angles(cell, tmp_path):
    failures = []
    for k in range(20):
        yaw = k * math.pi / 20
        centre = place_lone_cube(cell, tmp_path, -0.5, 0.05)
        arm, backend, phases = make_arm(cell)
        outcome = primitives.grasp(arm, centre[0], centre[1], centre[2] + CUBE_HALF_M, yaw)
        cube = cell.object_states()[0]
        if not (outcome.grasp_success and not cube.in_workspace):
            failures.append((round(yaw, 3), outcome.gripper_width_m, cube.position.round(3).tolist()))
        assert phases == ["approach", "open", "descend", "close", "lift", "drop", "retreat"] or not outcome.grasp_success
        assert_trajectories_safe(arm, backend)
        np.testing.assert_allclose(cell.joint_positions(), EXECUTOR_CONFIG.home, atol=0.02)
    assert not failures, f"failed grasps (yaw, width, cube position): {failures}"


def test_empty_grasp_is_judged_a_failure(cell, tmp_path):
    place_lone_cube(cell, tmp_path, -0.65, -0.15)
    arm, backend, _ = make_arm(cell)
    outcome = primitives.grasp(arm, -0.4, 0.15, CELL_CONFIG.table_height, 0.0)
    assert not outcome.grasp_success and outcome.gripper_width_m < EXECUTOR_CONFIG.grasp_success_min_width_m
    assert cell.object_states()[0].in_workspace


@pytest.mark.slow
@pytest.mark.parametrize("angle", [0.0, 2.0, -2.4])
def test_push_moves_a_lone_cube_10_cm_along_the_direction(cell, tmp_path, angle):
    # The cube turned square to the push, so the fingers descend clear of it.
    centre = place_lone_cube(cell, tmp_path, -0.5, 0.0, yaw=angle)
    direction = np.array([math.cos(angle), math.sin(angle)])
    # Start with the closed fingers' leading face 3 mm behind the cube's face.
    pad_face_m = 0.012
    start = centre[:2] - direction * (CUBE_HALF_M + pad_face_m + 0.003)
    arm, backend, phases = make_arm(cell)
    primitives.push(arm, start[0], start[1], CELL_CONFIG.table_height, angle)
    moved = cell.object_states()[0].position[:2] - centre[:2]
    assert moved @ direction == pytest.approx(0.10, abs=0.02)
    assert abs(direction[0] * moved[1] - direction[1] * moved[0]) < 0.02
    assert phases == ["close", "approach", "descend", "push", "lift", "retreat"]
    assert_trajectories_safe(arm, backend)


def test_push_end_is_clamped_to_the_workspace(cell):
    arm, _, _ = make_arm(cell)
    end = primitives.push_end((-0.3, 0.2), math.pi / 4, 0.1, arm)
    assert end[0] == pytest.approx(CELL_CONFIG.workspace.x_max) and end[1] == pytest.approx(CELL_CONFIG.workspace.y_max)


@pytest.mark.parametrize("x, y, surface_z, words", [(-0.9, 0.0, 0.03, "outside the workspace"),
                                                    (-0.5, 0.0, 0.6, "outside the workspace")])
def test_unsafe_targets_are_refused_before_anything_moves(cell, x, y, surface_z, words):
    arm, backend, phases = make_arm(cell)
    before = cell.joint_positions()
    for primitive in (primitives.grasp, primitives.push):
        with pytest.raises(SafetyError, match=words):
            primitive(arm, x, y, surface_z, 0.0)
    assert backend.executed == [] and phases == []
    np.testing.assert_allclose(cell.joint_positions(), before, atol=1e-6)


def test_grasp_height_never_goes_below_table_plus_2_cm():
    assert primitives.grasp_height(0.05, 0.0, 0.04, 0.02) == pytest.approx(0.02)
    assert primitives.grasp_height(0.10, 0.0, 0.04, 0.02) == pytest.approx(0.06)


def test_local_top_is_the_window_maximum():
    height = np.zeros((224, 224), np.float32)
    height[100, 103] = 0.05
    assert primitives.local_top(height, 100, 100, 5) == pytest.approx(0.05)
    assert primitives.local_top(height, 100, 100, 2) == 0.0


def test_home_pose_keeps_the_arm_out_of_the_camera_view(cell, tmp_path):
    place_lone_cube(cell, tmp_path, -0.5, 0.0)
    cell.set_joint_positions_now(EXECUTOR_CONFIG.home)
    _, depth = cell.render_camera()
    camera_z = CELL_CONFIG.camera.pose_matrix[2, 3]
    # The nearest thing the camera sees is the cube's top: no arm link in the picture.
    assert depth[depth > 0].min() == pytest.approx(camera_z - 2 * CUBE_HALF_M, abs=0.003)


def test_cancel_mid_motion_brakes_the_arm_to_rest(cell, tmp_path):
    from vpg_executor.motion import Cancelled

    centre = place_lone_cube(cell, tmp_path, -0.5, 0.05)
    backend = SimCellBackend(cell, EXECUTOR_CONFIG)
    start = cell.sim_time_s
    arm = Arm(backend, CELL_CONFIG, EXECUTOR_CONFIG, should_stop=lambda: cell.sim_time_s - start > 0.5)
    with pytest.raises(Cancelled):
        primitives.grasp(arm, centre[0], centre[1], centre[2] + CUBE_HALF_M, 0.0)
    assert np.abs(cell.joint_velocities()).max() < 0.02
    stop = backend.executed[-1]
    assert stop.label == "stop" and check_limits(stop.times_s, stop.positions_rad, EXECUTOR_CONFIG.limits).ok
