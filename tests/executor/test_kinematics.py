"""UR5 kinematics: FK(IK(pose)) round trips, solution choice, refusals."""
import math

import numpy as np
import pytest

from vpg_executor.kinematics import IKError, UR5Kinematics, rotation_angle_between, top_down_rotation

KIN = UR5Kinematics(0.215)


def test_fk_matches_published_zero_pose():
    # At DH zeros the UR5 lies stretched along -x: tool0 at x = a2 + a3, y = -(d4 + d6), z = d1 - d5.
    t = KIN.forward_tool0(np.zeros(6))
    np.testing.assert_allclose(t[:3, 3], [-0.425 - 0.39225, -0.10915 - 0.0823, 0.089159 - 0.09465], atol=1e-12)
    # The TCP lies tool_length along tool0 +z.
    np.testing.assert_allclose(KIN.forward(np.zeros(6))[:3, 3], t[:3, 3] + 0.215 * t[:3, 2], atol=1e-12)


@pytest.mark.slow
def test_fk_of_ik_round_trips_over_10000_random_reachable_poses():
    rng = np.random.default_rng(1)
    limits = np.asarray(KIN.position_limits_rad)
    worst_position, worst_angle, failures = 0.0, 0.0, 0
    for _ in range(10_000):
        q = rng.uniform(-limits, limits)
        pose = KIN.forward(q)
        try:
            solution = KIN.solve(pose[:3, 3], pose[:3, :3], q + rng.normal(0.0, 0.3, 6))
        except IKError:
            failures += 1
            continue
        back = KIN.forward(solution)
        worst_position = max(worst_position, float(np.abs(back[:3, 3] - pose[:3, 3]).max()))
        worst_angle = max(worst_angle, rotation_angle_between(back[:3, :3], pose[:3, :3]))
    assert failures == 0
    assert worst_position < 1e-6
    assert worst_angle < 1e-6


def test_solution_nearest_current_joints_is_chosen():
    q = np.array([0.4, -1.2, 1.4, -1.8, -1.5, 0.3])
    pose = KIN.forward(q)
    np.testing.assert_allclose(KIN.solve(pose[:3, 3], pose[:3, :3], q + 0.01), q, atol=1e-8)
    # A 2 pi-equivalent wrist start keeps the wrist where it is instead of unwinding it.
    start = q.copy()
    start[5] -= 2 * math.pi
    assert abs(KIN.solve(pose[:3, 3], pose[:3, :3], start)[5] - start[5]) < 1e-6


def test_top_down_orientation_and_half_turn_symmetry():
    home = np.array([1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
    q = KIN.solve_top_down([-0.5, 0.1, 0.05], 0.3, home)
    pose = KIN.forward(q)
    np.testing.assert_allclose(pose[:3, 3], [-0.5, 0.1, 0.05], atol=1e-9)
    assert pose[2, 2] == pytest.approx(-1.0)
    # Jaws close along (cos a, sin a) or its opposite (a parallel gripper is symmetric).
    assert abs(abs(pose[:3, 0] @ [math.cos(0.3), math.sin(0.3), 0.0]) - 1.0) < 1e-9


@pytest.mark.parametrize("position, words", [([2.0, 0.0, 0.2], "out of reach"), ([0.0, 0.0, 0.2], "base z axis")])
def test_unreachable_pose_is_refused_with_a_reason(position, words):
    with pytest.raises(IKError, match=words):
        KIN.solve(position, top_down_rotation(0.0), np.zeros(6))


def test_joint_limits_refuse_solutions():
    tight = UR5Kinematics(0.215, (0.1,) * 6)
    with pytest.raises(IKError, match="outside the joint limits"):
        tight.solve([-0.5, 0.1, 0.05], top_down_rotation(0.0), np.zeros(6))


def test_every_top_down_workspace_target_is_reached_from_home():
    # How fast IK is, is a benchmark (`vpg bench executor`, docs/benchmarks.md), not a test.
    rng = np.random.default_rng(2)
    home = np.array([1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0])
    targets = [(rng.uniform(-0.72, -0.28), rng.uniform(-0.22, 0.22), rng.uniform(0.0, 0.3), rng.uniform(-3, 3))
               for _ in range(300)]
    for x, y, z, yaw in targets:
        rotation = top_down_rotation(yaw)
        pose = KIN.forward(KIN.solve([x, y, z], rotation, home))
        np.testing.assert_allclose(pose[:3, 3], [x, y, z], atol=1e-9)
        assert rotation_angle_between(pose[:3, :3], rotation) < 1e-9
