"""The calibration target on the tool: a planar checkerboard, found in a colour image with OpenCV,
its centre's 3-D point in the camera frame read from the aligned depth.

Frames: the board lies in the tool0 x/y plane, ``offset_tool0_m`` (x y z, metres, tool0 frame) is
the centre of its camera-facing surface; with the tool pointing down that surface faces up.
Camera points are in camera_color_optical_frame (z forward, x right, y down), metres; pixels
follow the pinhole convention used everywhere here (pixel index i has its centre at i).
"""
from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np


@dataclasses.dataclass(frozen=True)
class CheckerboardTarget:
    """A checkerboard of ``squares_x`` x ``squares_y`` squares of ``square_m`` (inner corners one
    fewer each way), centred at ``offset_tool0_m`` in tool0. The defaults are the simulated cell's
    plate (vpg_sim_bridge draws this very board); a real board needs its own numbers."""

    squares_x: int = 5
    squares_y: int = 4
    square_m: float = 0.02
    # Beside the gripper body (tool0 -y side) and 8 cm down it, so the wrist does not hide it.
    offset_tool0_m: tuple[float, float, float] = (0.0, -0.085, 0.17)

    def __post_init__(self):
        if self.squares_x < 3 or self.squares_y < 3:
            raise ValueError(f"a checkerboard needs at least 3 x 3 squares, got {self.squares_x} x {self.squares_y}")
        if self.square_m <= 0:
            raise ValueError(f"square_m must be positive, got {self.square_m}")
        if len(self.offset_tool0_m) != 3:
            raise ValueError(f"offset_tool0_m needs x y z, got {self.offset_tool0_m}")

    @property
    def inner_corners(self) -> tuple[int, int]:
        """(columns, rows) of inner corners, OpenCV's ``patternSize``."""
        return self.squares_x - 1, self.squares_y - 1

    def corner_grid_m(self) -> np.ndarray:
        """(N, 2) inner-corner positions in the board plane, metres, centred on the board centre,
        in OpenCV's row-major order (x fastest)."""
        cols, rows = self.inner_corners
        xs = (np.arange(cols) - (cols - 1) / 2) * self.square_m
        ys = (np.arange(rows) - (rows - 1) / 2) * self.square_m
        return np.array([(x, y) for y in ys for x in xs])

    def centre_in_tool0(self) -> np.ndarray:
        return np.asarray(self.offset_tool0_m, dtype=np.float64)


@dataclasses.dataclass(frozen=True)
class Detection:
    """The target in one frame: centre pixel (u, v), its camera point (m), the inner corners."""

    centre_px: tuple[float, float]
    camera_point_m: np.ndarray  # (3,), camera_color_optical_frame
    corners_px: np.ndarray  # (N, 2)
    depth_m: float


class DetectionError(ValueError):
    """The target is not in the frame, or its depth is missing; says which."""


def find_board_centre(rgb: np.ndarray, target: CheckerboardTarget) -> tuple[tuple[float, float], np.ndarray]:
    """Centre pixel (u, v) of the board and its (N, 2) sub-pixel inner corners; DetectionError when
    the board is not found. The centre is the board-plane origin mapped through the homography of
    all corners, exact under perspective and the same whichever way round OpenCV orders them."""
    import cv2  # here, so the board geometry (used by the sim's URDF) imports without OpenCV

    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"colour image must be HxWx3 uint8, got {image.shape} {image.dtype}")
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    pattern = target.inner_corners
    found, corners = cv2.findChessboardCorners(gray, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH
                                               | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not found:
        raise DetectionError(f"checkerboard with {pattern[0]} x {pattern[1]} inner corners not found in the image")
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
    corners = cv2.cornerSubPix(gray, corners, (5, 5), (-1, -1), criteria).reshape(-1, 2).astype(np.float64)
    homography, _ = cv2.findHomography(target.corner_grid_m(), corners, 0)
    if homography is None:
        raise DetectionError("the detected corners do not form a plane's image (degenerate homography)")
    centre = homography @ np.array([0.0, 0.0, 1.0])
    return (float(centre[0] / centre[2]), float(centre[1] / centre[2])), corners


def depth_at(depth_m: np.ndarray, u: float, v: float, window_px: int = 5) -> float:
    """Median of the valid (finite, > 0) depths in a ``window_px`` square around (u, v), metres."""
    depth = np.asarray(depth_m)
    h, w = depth.shape
    r = window_px // 2
    col, row = int(round(u)), int(round(v))
    patch = depth[max(0, row - r):min(h, row + r + 1), max(0, col - r):min(w, col + r + 1)]
    valid = patch[np.isfinite(patch) & (patch > 0)]
    if valid.size < max(1, patch.size // 2):
        raise DetectionError(f"no depth at the target centre (pixel {u:.1f}, {v:.1f}): "
                             f"{valid.size} of {patch.size} pixels have a return")
    return float(np.median(valid))


def back_project(u: float, v: float, z_m: float, intrinsics: np.ndarray) -> np.ndarray:
    """Camera-frame point (3,) metres of pixel (u, v) at depth ``z_m`` (3x3 K)."""
    k = np.asarray(intrinsics, dtype=np.float64)
    return np.array([(u - k[0, 2]) * z_m / k[0, 0], (v - k[1, 2]) * z_m / k[1, 1], z_m])


def detect_target(rgb: np.ndarray, depth_m: np.ndarray, intrinsics: np.ndarray, target: CheckerboardTarget,
                  window_px: int = 5) -> Detection:
    """Find the board in an aligned colour/depth pair and return its centre's camera point."""
    if np.asarray(depth_m).shape != np.asarray(rgb).shape[:2]:
        raise ValueError(f"depth {np.asarray(depth_m).shape} is not aligned to colour {np.asarray(rgb).shape[:2]}")
    (u, v), corners = find_board_centre(rgb, target)
    z = depth_at(depth_m, u, v, window_px)
    return Detection((u, v), back_project(u, v, z, intrinsics), corners, z)


def target_point_in_base(tool0_pose: np.ndarray, target: CheckerboardTarget) -> np.ndarray:
    """The board centre (3,) in base from a 4x4 tool0 pose (forward kinematics)."""
    pose = np.asarray(tool0_pose, dtype=np.float64)
    return pose[:3, :3] @ target.centre_in_tool0() + pose[:3, 3]


def target_from_parameters(params: dict, default: CheckerboardTarget = CheckerboardTarget()) -> CheckerboardTarget:
    """A target from ``calibration_squares`` [x, y], ``calibration_square_m`` and
    ``calibration_target_offset`` [x y z] (tool0, m); missing names keep ``default``'s values."""
    squares: Sequence[int] = params.get("calibration_squares", (default.squares_x, default.squares_y))
    return CheckerboardTarget(int(squares[0]), int(squares[1]),
                              float(params.get("calibration_square_m", default.square_m)),
                              tuple(float(v) for v in params.get("calibration_target_offset", default.offset_tool0_m)))
