"""Message conversions at the sim node's edge (the cell itself knows no ROS types)."""
from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Pose, WrenchStamped
from sensor_msgs.msg import CameraInfo, JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory

from vpg_interfaces.msg import ContactState, ObjectState, SceneState
from vpg_perception.cell_config import CAMERA_FRAME, ROBOT_FRAME, CameraModel
from vpg_sim_bridge.trajectory_follower import TrajectoryRejected, reorder_to

OPTICAL_FRAME = CAMERA_FRAME
# The frame the UR driver's force_torque_sensor_broadcaster stamps its wrench in (the flange).
WRENCH_FRAME = "tool0"


def sim_time_msg(sim_time_s: float) -> Time:
    ns = int(round(sim_time_s * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def header(stamp: Time, frame_id: str) -> Header:
    return Header(stamp=stamp, frame_id=frame_id)


def joint_state(stamp: Time, names, positions, velocities=()) -> JointState:
    return JointState(header=header(stamp, "base_link"), name=list(names), position=[float(v) for v in positions],
                      velocity=[float(v) for v in velocities])


def camera_info(stamp: Time, camera: CameraModel, frame_id: str = OPTICAL_FRAME) -> CameraInfo:
    """Pinhole, no distortion (the simulated RealSense); K, P from the cell config."""
    info = CameraInfo(header=header(stamp, frame_id), height=camera.height, width=camera.width,
                      distortion_model="plumb_bob")
    info.d = [0.0] * 5
    info.k = camera.intrinsics.reshape(-1).tolist()
    info.r = np.eye(3).reshape(-1).tolist()
    info.p = np.hstack([camera.intrinsics, np.zeros((3, 1))]).reshape(-1).tolist()
    return info


def trajectory_from_msg(msg: JointTrajectory, expected_names) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(times_s (N,), positions (N, 6), velocities (N, 6) or None) in ``expected_names`` order.

    Velocities are used only when every point has one per joint. Raises TrajectoryRejected.
    """
    names = list(msg.joint_names)
    if not msg.points:
        raise TrajectoryRejected("trajectory has no points")
    bad = [k for k, point in enumerate(msg.points) if len(point.positions) != len(names)]
    if bad:
        raise TrajectoryRejected(f"point {bad[0]} has {len(msg.points[bad[0]].positions)} positions "
                                 f"for {len(names)} joint names")
    times = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points])
    positions = reorder_to(names, expected_names, np.array([list(p.positions) for p in msg.points], dtype=np.float64))
    velocities = None
    if all(len(p.velocities) == len(names) for p in msg.points):
        velocities = reorder_to(names, expected_names,
                                np.array([list(p.velocities) for p in msg.points], dtype=np.float64))
    return times, positions, velocities


def scene_state(stamp: Time, states, count: int) -> SceneState:
    msg = SceneState(header=header(stamp, ROBOT_FRAME), objects_in_workspace=int(count))
    for s in states:
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = (float(v) for v in s.position)
        q = s.quaternion_xyzw
        pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = (float(v) for v in q)
        msg.objects.append(ObjectState(name=s.name, mesh=s.mesh, color=[float(c) for c in s.color_rgb],
                                       pose=pose, in_workspace=bool(s.in_workspace)))
    return msg


def wrench_stamped(stamp: Time, wrench) -> WrenchStamped:
    """(fx, fy, fz, tx, ty, tz), N and N m in tool0 axes -> WrenchStamped in ``tool0``."""
    fx, fy, fz, tx, ty, tz = (float(v) for v in wrench)
    msg = WrenchStamped(header=header(stamp, WRENCH_FRAME))
    force, torque = msg.wrench.force, msg.wrench.torque
    force.x, force.y, force.z, torque.x, torque.y, torque.z = fx, fy, fz, tx, ty, tz
    return msg


def contact_state(stamp: Time, samples) -> ContactState:
    """``vpg_sim_bridge.contacts.ContactSample``s -> ContactState, one entry per (link, body) pair."""
    return ContactState(header=header(stamp, ROBOT_FRAME), body_names=[s.body_name for s in samples],
                        robot_links=[s.robot_link for s in samples],
                        normal_force=[float(s.normal_force_n) for s in samples])


def diagnostics(stamp: Time, name: str, values: dict) -> DiagnosticArray:
    """One OK status of ``name`` with ``values`` as key-value pairs."""
    status = DiagnosticStatus(level=DiagnosticStatus.OK, name=name, message="running", hardware_id="pybullet",
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    return DiagnosticArray(header=header(stamp, ""), status=[status])
