"""Test-side motion helpers: numeric IK on the published UR5 DH kinematics (the executor team owns
the real kinematics; these tests only need to put the tool somewhere)."""
import math

import numpy as np

from vpg_sim_bridge.robot_urdf import DHParameters

# Arm above the workspace centre with the tool pointing down (seed of the numeric IK).
SEED_Q = np.array([0.0, -1.9, 1.9, -1.57, -1.57, 0.0])


def dh_forward(q, tool_length_m=0.215, dh=DHParameters()):
    """4x4 base_link <- tcp for joint positions q (rad)."""
    transform = np.eye(4)
    for i in range(6):
        ct, st = math.cos(q[i]), math.sin(q[i])
        ca, sa = math.cos(dh.alpha[i]), math.sin(dh.alpha[i])
        transform = transform @ np.array([[ct, -st * ca, st * sa, dh.a[i] * ct], [st, ct * ca, -ct * sa, dh.a[i] * st],
                                          [0, sa, ca, dh.d[i]], [0, 0, 0, 1]])
    tcp = np.eye(4)
    tcp[2, 3] = tool_length_m
    return transform @ tcp


def tool_down_rotation(yaw_rad):
    """R = Rz(yaw) @ Rx(pi): tool z down, jaws closing along (cos yaw, sin yaw)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])


def solve_ik(position, rotation, seed_q=SEED_Q, tool_length_m=0.215):
    """Joint positions (6,) placing the tcp at ``position`` (m) with ``rotation`` (3x3), damped LSQ."""
    q = np.array(seed_q, dtype=np.float64)
    target = np.asarray(position, dtype=np.float64)
    for _ in range(200):
        current = dh_forward(q, tool_length_m)
        error = np.concatenate([target - current[:3, 3],
                                0.5 * sum(np.cross(current[:3, k], rotation[:, k]) for k in range(3))])
        if np.linalg.norm(error) < 1e-9:
            break
        jacobian = np.zeros((6, 6))
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = 1e-6
            moved = dh_forward(q + dq, tool_length_m)
            jacobian[:3, j] = (moved[:3, 3] - current[:3, 3]) / 1e-6
            jacobian[3:, j] = 0.5 * sum(np.cross(current[:3, k], moved[:3, k]) for k in range(3)) / 1e-6
        q = q + jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + 1e-6 * np.eye(6), error)
    q = (q + np.pi) % (2 * np.pi) - np.pi
    return q


def move_tcp(cell, position, yaw_rad, duration_s=1.0, settle_s=0.2):
    q = solve_ik(position, tool_down_rotation(yaw_rad), seed_q=cell.joint_positions())
    cell.follow_trajectory([duration_s], q.reshape(1, 6), settle_s=settle_s)
    return q
