"""ruckig joint motions, straight tool lines, limit checks and the execution watch."""
import numpy as np
import pytest

from vpg_executor.config import ExecutorConfig
from vpg_executor.kinematics import UR5Kinematics, top_down_rotation
from vpg_executor.trajectory import (ExecutionWatch, TrajectoryError, check_limits, plan_joint_motion,
                                     plan_tool_line)

CONFIG = ExecutorConfig()
KIN = UR5Kinematics(0.215, CONFIG.joint_position_limits)
HOME = CONFIG.home


def test_joint_motion_is_sampled_at_125_hz_within_limits():
    goal = KIN.solve_top_down([-0.5, 0.1, 0.15], 0.3, HOME)
    trajectory = plan_joint_motion(HOME, goal, CONFIG.limits, CONFIG.joint_names, CONFIG.sample_period_s, "approach")
    np.testing.assert_allclose(trajectory.positions_rad[0], HOME)
    np.testing.assert_allclose(trajectory.positions_rad[-1], goal)
    np.testing.assert_allclose(np.diff(trajectory.times_s)[:-1], 0.008)
    assert check_limits(trajectory.times_s, trajectory.positions_rad, CONFIG.limits).ok
    # Time-optimal: some joint runs close to a velocity or acceleration limit.
    report = check_limits(trajectory.times_s, trajectory.positions_rad, CONFIG.limits, tolerance=0.0)
    assert max(report.velocity_ratio, report.acceleration_ratio) > 0.8


def test_speed_scaling_slows_the_same_motion():
    goal = HOME + 0.8
    fast = plan_joint_motion(HOME, goal, CONFIG.limits, CONFIG.joint_names)
    slow_config = ExecutorConfig(speed_scaling=0.5)
    slow = plan_joint_motion(HOME, goal, slow_config.limits, CONFIG.joint_names)
    assert slow.duration_s > 1.8 * fast.duration_s
    assert check_limits(slow.times_s, slow.positions_rad, slow_config.limits).ok


def test_goal_outside_the_position_limits_is_refused():
    goal = HOME.copy()
    goal[2] = 3.5
    with pytest.raises(TrajectoryError, match="outside the limits"):
        plan_joint_motion(HOME, goal, CONFIG.limits, CONFIG.joint_names)


def test_tool_line_is_straight_and_within_limits():
    rotation = top_down_rotation(0.5)
    start = KIN.solve([-0.45, -0.1, 0.15], rotation, HOME)
    trajectory = plan_tool_line(KIN, start, [-0.6, 0.05, 0.02], rotation, CONFIG.limits, CONFIG.joint_names, 0.2, 1.0)
    tcp = np.array([KIN.tcp_position(q) for q in trajectory.positions_rad])
    a, b = np.array([-0.45, -0.1, 0.15]), np.array([-0.6, 0.05, 0.02])
    direction = (b - a) / np.linalg.norm(b - a)
    off_line = np.linalg.norm(np.cross(tcp - a, direction), axis=1)
    assert off_line.max() < 1e-3
    np.testing.assert_allclose(tcp[-1], b, atol=1e-6)
    speeds = np.linalg.norm(np.diff(tcp, axis=0), axis=1) / np.diff(trajectory.times_s)
    assert speeds.max() < 0.2 * 1.05
    assert check_limits(trajectory.times_s, trajectory.positions_rad, CONFIG.limits).ok


def test_check_limits_flags_a_jump():
    times = np.arange(10) * 0.008
    positions = np.zeros((10, 6))
    positions[5:, 0] = 0.2  # 0.2 rad in 8 ms = 25 rad/s
    assert not check_limits(times, positions, CONFIG.limits).ok


def test_execution_watch_succeeds_then_aborts_when_blocked():
    trajectory = plan_joint_motion(HOME, HOME + 0.1, CONFIG.limits, CONFIG.joint_names, label="probe")
    watch = ExecutionWatch(trajectory, 10.0, goal_tolerance_rad=0.01, goal_time_tolerance_s=1.0)
    assert watch.update(10.0, HOME).state == "running"
    assert watch.update(10.0 + trajectory.duration_s, HOME + 0.1).state == "succeeded"
    blocked = watch.update(10.0 + trajectory.duration_s + 1.5, HOME + 0.05)
    assert blocked.state == "aborted" and "probe did not reach its goal" in blocked.reason
    assert watch.update(10.0 + trajectory.duration_s + 1.5, None).state == "aborted"


def test_stop_brakes_within_the_limits():
    from vpg_executor.trajectory import plan_stop

    velocity = np.array([2.0, -1.5, 1.0, 0.0, 0.5, -3.0])
    stop = plan_stop(HOME, velocity, CONFIG.limits, CONFIG.joint_names)
    np.testing.assert_allclose(stop.velocities_rad_s[0], velocity)
    np.testing.assert_allclose(stop.velocities_rad_s[-1], 0.0, atol=1e-9)
    assert np.abs(stop.accelerations_rad_s2).max() <= CONFIG.joint_acceleration_limit + 1e-9
    # From rest: a short hold where the arm is.
    hold = plan_stop(HOME, np.zeros(6), CONFIG.limits, CONFIG.joint_names)
    np.testing.assert_allclose(hold.positions_rad, np.tile(HOME, (len(hold.times_s), 1)))


def test_descents_and_push_strokes_are_plannable_across_the_workspace():
    """The arm's IK settings (elbow up, links above the table) give every grasp descent and push
    stroke a continuous joint path: no branch switch half way, anywhere in the workspace."""
    from vpg_perception.cell_config import load_cell_config
    from conftest import CONFIG as CONFIG_DIR

    cell = load_cell_config(CONFIG_DIR / "sim_cell.yaml")
    ws = cell.workspace
    kin = UR5Kinematics(0.215, CONFIG.joint_position_limits, cell.table_height + CONFIG.min_link_height_m,
                        elbow_up=True)
    rng = np.random.default_rng(7)
    for _ in range(60):
        x, y = rng.uniform(ws.x_min, ws.x_max), rng.uniform(ws.y_min, ws.y_max)
        yaw = rng.uniform(-np.pi, np.pi)
        above = kin.solve_top_down([x, y, 0.17], yaw, HOME)
        rotation = kin.forward(above)[:3, :3]
        descent = plan_tool_line(kin, above, [x, y, 0.02], rotation, CONFIG.limits, CONFIG.joint_names, 0.2, 1.0)
        end = np.clip([x + 0.1 * np.cos(yaw), y + 0.1 * np.sin(yaw)], [ws.x_min, ws.y_min], [ws.x_max, ws.y_max])
        plan_tool_line(kin, descent.final_positions, [end[0], end[1], 0.02], rotation, CONFIG.limits,
                       CONFIG.joint_names, 0.2, 1.0)
