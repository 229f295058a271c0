"""What the simulated robot touches: the ground-truth contact list, and the wrench a UR's
force/torque sensing would report at the flange.

A UR estimates the wrench on its tool from the joint currents; it feels every contact beyond the
flange (gripper body, fingers) and, less cleanly, on the wrist. Here the wrench is the sum of the
PyBullet contact forces that other bodies (objects, table, floor) exert on any robot link, taken
about the tool0 origin and expressed in tool0 axes: the frame the UR driver's
force_torque_sensor_broadcaster stamps (``tool0``). The jaws squeezing a block cancel in the sum,
as on the real sensor; gravity of the tool does not appear (a real sensor is zeroed with it).

Forces in newtons, torques in newton metres, positions in base_link (= PyBullet world).
"""
from __future__ import annotations

import dataclasses
from typing import Mapping

import numpy as np

__all__ = ["ContactSample", "robot_contacts", "flange_wrench", "force_magnitude"]


@dataclasses.dataclass(frozen=True)
class ContactSample:
    """One robot link touching one other body, normal forces summed over its contact points."""

    body_name: str
    robot_link: str
    normal_force_n: float


def _robot_points(bullet, robot_body: int):
    # Self-contacts (robot against robot) are the arm's own business, not an external load.
    return [c for c in bullet.getContactPoints(bodyA=robot_body) if c[2] != robot_body]


def robot_contacts(bullet, robot_body: int, link_names: Mapping[int, str],
                   body_names: Mapping[int, str]) -> list[ContactSample]:
    """Every (robot link, other body) pair in contact now; names from ``link_names`` (link index ->
    name, -1 the base) and ``body_names`` (body id -> name; unknown ids read ``body_<id>``)."""
    summed: dict[tuple[str, str], float] = {}
    for c in _robot_points(bullet, robot_body):
        key = (body_names.get(c[2], f"body_{c[2]}"), link_names.get(c[3], f"link_{c[3]}"))
        summed[key] = summed.get(key, 0.0) + float(c[9])
    return [ContactSample(body, link, force) for (body, link), force in sorted(summed.items())]


def flange_wrench(bullet, robot_body: int, tool0_link: int) -> np.ndarray:
    """(fx, fy, fz, tx, ty, tz) of the contact forces on the robot about the tool0 origin, in
    tool0 axes. PyBullet's normal points from the other body to the robot (B to A), so normal
    force times it pushes the robot; the two friction directions are applied as reported."""
    points = _robot_points(bullet, robot_body)
    if not points:
        return np.zeros(6)
    state = bullet.getLinkState(robot_body, tool0_link, computeForwardKinematics=True)
    origin = np.asarray(state[4])
    rotation = np.asarray(bullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
    positions = np.array([c[5] for c in points])
    forces = (np.array([c[9] for c in points])[:, None] * np.array([c[7] for c in points])
              + np.array([c[10] for c in points])[:, None] * np.array([c[11] for c in points])
              + np.array([c[12] for c in points])[:, None] * np.array([c[13] for c in points]))
    force = forces.sum(axis=0)
    torque = np.cross(positions - origin, forces).sum(axis=0)
    return np.concatenate([rotation.T @ force, rotation.T @ torque])


def force_magnitude(wrench) -> float:
    """|F| of a wrench (fx, fy, fz, ...), newtons."""
    return float(np.linalg.norm(np.asarray(wrench, dtype=float)[:3]))
