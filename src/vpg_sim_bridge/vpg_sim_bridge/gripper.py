"""The RG2-like gripper in PyBullet: two prismatic fingers geared to move together.

Each finger joint's position is half the opening width (metres). A gear constraint ties the right
finger to the left one, so the jaws close symmetrically about the tool axis like the RG2's linkage
and an off-centre object is pushed to the middle instead of one finger stalling on it.
"""
from __future__ import annotations

import logging

from vpg_sim_bridge.robot_urdf import GripperGeometry

LOG = logging.getLogger(__name__)


class Gripper:
    """Width commands and readings for the fingers of ``body`` in client ``bullet``."""

    def __init__(self, bullet, body: int, left_joint: int, right_joint: int,
                 geometry: GripperGeometry, pad_friction: float):
        self._p = bullet
        self._body = body
        self._joints = (left_joint, right_joint)
        self.geometry = geometry
        self.target_width_m = geometry.max_width_m
        gear = bullet.createConstraint(body, left_joint, body, right_joint, bullet.JOINT_GEAR,
                                       [1, 0, 0], [0, 0, 0], [0, 0, 0])
        # Both joints open positive, so the gear keeps q_left - q_right = 0 (ratio -1).
        bullet.changeConstraint(gear, gearRatio=-1, maxForce=10 * geometry.force_n, erp=0.8)
        for joint in self._joints:
            bullet.changeDynamics(body, joint, lateralFriction=pad_friction, spinningFriction=0.005,
                                  frictionAnchor=True)
        self.reset(geometry.max_width_m)

    def reset(self, width_m: float) -> None:
        """Teleport the fingers to ``width_m`` and hold it."""
        width_m = self._clamp(width_m)
        for joint in self._joints:
            self._p.resetJointState(self._body, joint, width_m / 2)
        self.command(width_m)

    def _clamp(self, width_m: float) -> float:
        clamped = min(max(float(width_m), 0.0), self.geometry.max_width_m)
        if abs(clamped - width_m) > 1e-9:
            LOG.warning("gripper width %.4f m outside 0..%.3f m; using %.4f m", width_m,
                        self.geometry.max_width_m, clamped)
        return clamped

    def command(self, width_m: float) -> None:
        """Move the jaws towards ``width_m`` at the finger speed, squeezing with at most the grip force."""
        self.target_width_m = self._clamp(width_m)
        for joint in self._joints:
            self._p.setJointMotorControl2(self._body, joint, self._p.POSITION_CONTROL,
                                          targetPosition=self.target_width_m / 2, force=self.geometry.force_n,
                                          maxVelocity=self.geometry.finger_speed_m_s, positionGain=0.2,
                                          velocityGain=1.0)

    def width_m(self) -> float:
        """Opening between the pads, metres."""
        return float(sum(self._p.getJointState(self._body, j)[0] for j in self._joints))

    def speed_m_s(self) -> float:
        """Rate of change of the opening, m/s."""
        return float(sum(self._p.getJointState(self._body, j)[1] for j in self._joints))
