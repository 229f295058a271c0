"""Trajectory validation and interpolation (pure NumPy)."""
import math

import numpy as np
import pytest

from vpg_sim_bridge.trajectory_follower import JointLimits, TrajectoryRejected, make_trajectory, reorder_to

NAMES = ("a", "b", "c")
LIMITS = JointLimits(NAMES, (2 * math.pi, 2 * math.pi, math.pi), math.pi)
START = np.zeros(3)


def test_linear_interpolation_from_start_state():
    traj = make_trajectory(START, [1.0, 2.0], np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]]), LIMITS)
    q, qd = traj.sample(0.5)
    np.testing.assert_allclose(q, [0.5, 0.0, 0.0])
    np.testing.assert_allclose(qd, [1.0, 0.0, 0.0])
    np.testing.assert_allclose(traj.sample(1.5)[0], [1.0, 0.5, 0.0])
    q_end, qd_end = traj.sample(5.0)
    np.testing.assert_allclose(q_end, [1.0, 1.0, 0.0])
    np.testing.assert_allclose(qd_end, 0.0)
    assert traj.duration_s == 2.0


def test_hermite_interpolation_hits_points_and_velocities():
    positions = np.array([[0.5, 0.0, 0.0], [1.0, 0.0, 0.0]])
    velocities = np.array([[0.5, 0.0, 0.0], [0.0, 0.0, 0.0]])
    traj = make_trajectory(START, [1.0, 2.0], positions, LIMITS, velocities)
    q, qd = traj.sample(1.0)
    np.testing.assert_allclose(q, positions[0], atol=1e-12)
    np.testing.assert_allclose(qd, velocities[0], atol=1e-12)
    assert 0.5 < traj.sample(1.5)[0][0] < 1.0


@pytest.mark.parametrize("times, positions, why", [
    ([], np.zeros((0, 3)), "no points"),
    ([1.0, 1.0], np.zeros((2, 3)), "increase strictly"),
    ([2.0, 1.0], np.zeros((2, 3)), "increase strictly"),
    ([-1.0], np.zeros((1, 3)), ">= 0"),
    ([1.0], np.array([[0.0, 0.0, 3.2]]), "past its limit"),
    ([1.0], np.array([[7.0, 0.0, 0.0]]), "past its limit"),
    ([1.0], np.array([[np.nan, 0.0, 0.0]]), "NaN"),
    ([1.0], np.zeros((1, 2)), "must be 1 x 3"),
])
def test_bad_trajectories_are_rejected_with_a_reason(times, positions, why):
    with pytest.raises(TrajectoryRejected, match=why):
        make_trajectory(START, times, positions, LIMITS)


def test_joint_names_are_reordered_and_unknown_names_rejected():
    values = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(reorder_to(["c", "a", "b"], NAMES, values), [[2.0, 3.0, 1.0]])
    with pytest.raises(TrajectoryRejected, match="unknown joint names"):
        reorder_to(["a", "b", "elbow"], NAMES, values)
    with pytest.raises(TrajectoryRejected, match="exactly once"):
        reorder_to(["a", "a", "b"], NAMES, values)


def test_single_point_at_time_zero_holds_that_point():
    traj = make_trajectory(np.ones(3), [0.0], np.zeros((1, 3)), LIMITS)
    np.testing.assert_allclose(traj.sample(1.0)[0], 0.0)
