"""The cell's frames and the calibration's static transform (pure: no rclpy, no message types).

Every position of the cell is in ``robot_frame`` (default ``base``: the UR controller's base, the DH
base frame of the kinematics; ur_description's ``base_link`` is ``base`` turned pi about z, so a
point (x, y, z) in ``base`` is (-x, -y, z) in ``base_link``). ``camera_pose`` places the camera's
optical frame ``camera_frame`` in it; heightmap_node publishes that as the one transform
``robot_frame -> camera_frame`` on ``/tf_static``, so RViz shows the calibration against the robot
model, and refuses camera frames stamped in another frame.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Sequence

from .cell_config import CAMERA_FRAME, ROBOT_FRAME, check_frame_name

__all__ = ["CAMERA_FRAME", "ROBOT_FRAME", "StaticTransform", "camera_transform", "frame_mismatch"]


@dataclasses.dataclass(frozen=True)
class StaticTransform:
    """``child`` in ``parent``: ``translation`` (x, y, z) metres, ``rotation_xyzw`` a unit quaternion
    (the layout of geometry_msgs/TransformStamped: a point p in ``child`` is R p + t in ``parent``)."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation_xyzw: tuple[float, float, float, float]


def camera_transform(camera_pose: Sequence[float], robot_frame: str = ROBOT_FRAME,
                     camera_frame: str = CAMERA_FRAME) -> StaticTransform:
    """The transform ``robot_frame -> camera_frame`` of ``camera_pose`` ``[x, y, z, qx, qy, qz, qw]``
    (the optical frame in the robot frame, as ``vpg calibrate`` writes it). The quaternion is
    normalised (tf2 warns about and RViz misdraws one that is not) with its sign kept, so the numbers
    are the config's. ValueError names what is wrong."""
    values = [float(v) for v in camera_pose]
    if len(values) != 7:
        raise ValueError(f"camera_pose needs 7 numbers (x y z qx qy qz qw), got {len(values)}")
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"camera_pose {values} holds a non-finite number")
    norm = math.sqrt(sum(v * v for v in values[3:]))
    if norm < 1e-9:
        raise ValueError("camera_pose quaternion has zero length")
    parent = check_frame_name("robot_frame", robot_frame)
    child = check_frame_name("camera_frame", camera_frame)
    if parent == child:
        raise ValueError(f"robot_frame and camera_frame are both {parent!r}: a frame cannot be its own parent")
    x, y, z = values[:3]
    qx, qy, qz, qw = (v / norm for v in values[3:])
    return StaticTransform(parent, child, (x, y, z), (qx, qy, qz, qw))


def frame_mismatch(received: str, expected: str) -> str | None:
    """Why a camera message stamped ``received`` cannot be used where ``expected`` is configured, or
    None when it can. An empty frame id (a source that stamps none) is taken as the expected frame,
    as the executor takes an empty pose frame as the robot frame."""
    if received == "" or received == expected:
        return None
    hint = ""
    if received.endswith("_depth_optical_frame"):
        hint = " (unaligned depth: start realsense2_camera with align_depth.enable:=true)"
    return (f"frame_id {received!r} is not camera_frame {expected!r}: camera_pose places {expected!r}, so this "
            f"frame's pixels would land in the wrong place{hint}; fix the camera's frame or set camera_frame")
