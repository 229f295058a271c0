"""Rewards as in the original VPG: grasp success from the finger width, scene change from the
heightmaps before and after, and the Transition record handed to the learner.

Heightmaps are (rows, cols) float arrays, metres above the workspace floor (0 where unseen).
"""
from __future__ import annotations

import dataclasses

import numpy as np

GRASP_REWARD = 1.0
PUSH_REWARD = 0.5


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


def reward(primitive: str, grasp_success: bool, changed: bool) -> float:
    """1.0 for a successful grasp, 0.5 for a push that changed the scene, else 0.0."""
    if primitive == "grasp":
        return GRASP_REWARD if grasp_success else 0.0
    if primitive == "push":
        return PUSH_REWARD if changed else 0.0
    raise ValueError(f"unknown primitive {primitive!r}: expected 'push' or 'grasp'")


@dataclasses.dataclass
class Transition:
    """One executed primitive for Q-learning (the library form of vpg_interfaces/Transition).

    pixel_row/pixel_col: heightmap cell; angle_rad: action angle in base_link; stamps are
    seconds (ROS time) of the heightmaps before and after; gripper_width_m is 0 for pushes.
    """

    primitive: str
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


def make_transition(primitive: str, pixel_row: int, pixel_col: int, rotation_index: int, angle_rad: float,
                    grasp_success: bool, gripper_width_m: float, before_m: np.ndarray, after_m: np.ndarray,
                    before_stamp_s: float, after_stamp_s: float,
                    thresholds: ChangeThresholds = ChangeThresholds()) -> Transition:
    """Score one primitive from its grasp outcome and the heightmaps around it."""
    changed, cells = change_detected(before_m, after_m, grasp_success, thresholds)
    return Transition(primitive, int(pixel_row), int(pixel_col), int(rotation_index), float(angle_rad),
                      reward(primitive, grasp_success, changed), bool(grasp_success), changed, cells,
                      float(gripper_width_m) if primitive == "grasp" else 0.0, float(before_stamp_s),
                      float(after_stamp_s))
