"""Scoring as in the original VPG: grasp success from the finger width, scene change from the
heightmaps before and after, and the ``PrimitiveScore`` the executor publishes as a Transition.
The reward values themselves are ``vpg_perception.task``'s, shared with the learner.

Heightmaps are (rows, cols) float arrays, metres above the workspace floor (0 where unseen).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from vpg_perception.task import Primitive, reward


@dataclasses.dataclass(frozen=True)
class ChangeThresholds:
    """A cell changed when its height moved by more than ``min_delta_m`` and less than
    ``max_delta_m`` (larger jumps are sensor noise / occlusion); the scene changed when more than
    ``min_cells`` cells did."""

    min_delta_m: float = 0.01
    max_delta_m: float = 0.3
    min_cells: int = 300


def grasp_succeeded(gripper_width_m: float, closed_threshold_m: float) -> bool:
    """A grasp holds something when the closed fingers stay apart by more than the threshold."""
    return gripper_width_m > closed_threshold_m


def changed_cells(before_m: np.ndarray, after_m: np.ndarray, thresholds: ChangeThresholds = ChangeThresholds()) -> int:
    """Number of heightmap cells whose height changed within the thresholds' band."""
    before = np.asarray(before_m, dtype=np.float32)
    after = np.asarray(after_m, dtype=np.float32)
    if before.shape != after.shape:
        raise ValueError(f"heightmaps before {before.shape} and after {after.shape} differ in shape")
    delta = np.abs(after - before)
    delta[~np.isfinite(delta)] = 0.0
    return int(np.count_nonzero((delta > thresholds.min_delta_m) & (delta < thresholds.max_delta_m)))


def change_detected(before_m: np.ndarray, after_m: np.ndarray, grasp_success: bool,
                    thresholds: ChangeThresholds = ChangeThresholds()) -> tuple[bool, int]:
    """(changed, changed cell count): a successful grasp always counts as a change."""
    cells = changed_cells(before_m, after_m, thresholds)
    return bool(grasp_success or cells > thresholds.min_cells), cells


@dataclasses.dataclass
class PrimitiveScore:
    """How one executed primitive scored (the library form of vpg_interfaces/Transition).

    pixel_row/pixel_col: heightmap cell; angle_rad: action angle in base_link; stamps are
    seconds (ROS time) of the heightmaps before and after; gripper_width_m is 0 for pushes;
    max_force_n the largest filtered flange force of the primitive (N), contact_stop whether a
    guarded motion stopped on contact.
    """

    primitive: Primitive
    pixel_row: int
    pixel_col: int
    rotation_index: int
    angle_rad: float
    reward: float
    grasp_success: bool
    change_detected: bool
    changed_cells: int
    gripper_width_m: float
    heightmap_before_stamp_s: float
    heightmap_after_stamp_s: float
    max_force_n: float = 0.0
    contact_stop: bool = False


def score_primitive(primitive: Primitive, pixel_row: int, pixel_col: int, rotation_index: int, angle_rad: float,
                    grasp_success: bool, gripper_width_m: float, before_m: np.ndarray, after_m: np.ndarray,
                    before_stamp_s: float, after_stamp_s: float,
                    thresholds: ChangeThresholds = ChangeThresholds(), max_force_n: float = 0.0,
                    contact_stop: bool = False) -> PrimitiveScore:
    """Score one primitive from its grasp outcome and the heightmaps around it."""
    primitive = Primitive.parse(primitive)
    changed, cells = change_detected(before_m, after_m, grasp_success, thresholds)
    return PrimitiveScore(primitive, int(pixel_row), int(pixel_col), int(rotation_index), float(angle_rad),
                          reward(primitive, grasp_success, changed), bool(grasp_success), changed, cells,
                          float(gripper_width_m) if primitive == Primitive.GRASP else 0.0, float(before_stamp_s),
                          float(after_stamp_s), float(max_force_n), bool(contact_stop))
