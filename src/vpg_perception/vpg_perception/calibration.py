"""Camera-to-robot calibration core: the camera pose from (camera point, robot point) pairs.

Model (as the original VPG's calibration): a target point seen by the camera at ``c`` (metres,
camera_color_optical_frame, from the aligned depth) lies in base at ``b = R (s c) + t``:
``R, t`` is the camera pose (camera -> base) and ``s`` the depth scale, the factor by which
the camera's depth (so the whole back-projected point, along its ray) is too short. ``s`` and
``R, t`` come in closed form from Umeyama's least-squares similarity fit (an SVD); with
``fit_depth_scale=False`` it is the plain Kabsch rigid fit (s = 1). Outliers (a misdetection, a
depth hole) are removed worst first while one lies beyond ``max(k x median, floor)``.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np


class CalibrationError(ValueError):
    """The pairs cannot give a trustworthy pose (too few, degenerate, too large residuals)."""


@dataclasses.dataclass(frozen=True)
class OutlierSettings:
    """Residual threshold ``max(k * median residual, floor_m)``; never fewer than ``min_points`` kept."""

    k: float = 4.0
    floor_m: float = 0.003
    min_points: int = 6


@dataclasses.dataclass(frozen=True)
class CalibrationResult:
    """Camera pose (4x4, camera_color_optical_frame -> base), depth scale, and per pair the
    residual (m, base, of the fitted model) and whether it was kept."""

    camera_pose: np.ndarray
    depth_scale: float
    residuals_m: np.ndarray
    inliers: np.ndarray

    @property
    def rms_m(self) -> float:
        """Root mean square residual of the kept pairs, metres."""
        return float(np.sqrt(np.mean(self.residuals_m[self.inliers] ** 2)))

    @property
    def max_residual_m(self) -> float:
        return float(self.residuals_m[self.inliers].max())

    @property
    def pose_xyz_quat(self) -> list[float]:
        """``[x, y, z, qx, qy, qz, qw]`` as ``camera_pose`` in the config."""
        return [*self.camera_pose[:3, 3].tolist(), *matrix_to_quaternion(self.camera_pose[:3, :3])]


def fit_similarity(camera_points: np.ndarray, base_points: np.ndarray,
                   fit_scale: bool = True) -> tuple[np.ndarray, float]:
    """Least-squares ``b ~ R (s c) + t`` (Umeyama 1991). Points (N, 3) metres, N >= 3 not collinear.

    Returns the 4x4 camera pose [R t] and s (1.0 when ``fit_scale`` is False: the Kabsch fit).
    """
    c = np.asarray(camera_points, dtype=np.float64)
    b = np.asarray(base_points, dtype=np.float64)
    if c.shape != b.shape or c.ndim != 2 or c.shape[1] != 3:
        raise ValueError(f"need two (N, 3) point arrays of one shape, got {c.shape} and {b.shape}")
    if len(c) < 3:
        raise CalibrationError(f"a pose needs at least 3 point pairs, got {len(c)}")
    c_mean, b_mean = c.mean(axis=0), b.mean(axis=0)
    c0, b0 = c - c_mean, b - b_mean
    covariance = b0.T @ c0 / len(c)
    u, singular, vt = np.linalg.svd(covariance)
    if singular[1] < 1e-9 * max(singular[0], 1e-12):
        raise CalibrationError("the points are (nearly) collinear: spread the grid over x, y and z")
    d = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        d[2, 2] = -1.0  # a reflection is no rotation
    rotation = u @ d @ vt
    scale = float(np.trace(np.diag(singular) @ d) / np.mean(np.sum(c0 ** 2, axis=1))) if fit_scale else 1.0
    pose = np.eye(4)
    pose[:3, :3] = rotation
    pose[:3, 3] = b_mean - scale * rotation @ c_mean
    return pose, scale


def residuals(camera_pose: np.ndarray, depth_scale: float, camera_points: np.ndarray,
              base_points: np.ndarray) -> np.ndarray:
    """Distance (N,) metres between each base point and its camera point mapped by the model."""
    mapped = depth_scale * np.asarray(camera_points) @ camera_pose[:3, :3].T + camera_pose[:3, 3]
    return np.linalg.norm(mapped - np.asarray(base_points), axis=1)


def calibrate(camera_points: np.ndarray, base_points: np.ndarray, fit_depth_scale: bool = True,
              outliers: OutlierSettings = OutlierSettings()) -> CalibrationResult:
    """Fit, then drop the worst pair and refit while it lies beyond the threshold.

    Raises CalibrationError when fewer than ``outliers.min_points`` pairs are given or would remain.
    """
    c = np.asarray(camera_points, dtype=np.float64)
    b = np.asarray(base_points, dtype=np.float64)
    if len(c) < outliers.min_points:
        raise CalibrationError(f"only {len(c)} point pairs; need at least {outliers.min_points} "
                               "(the target was not seen often enough: check the grid and the lighting)")
    keep = np.ones(len(c), dtype=bool)
    while True:
        pose, scale = fit_similarity(c[keep], b[keep], fit_depth_scale)
        res = residuals(pose, scale, c, b)
        threshold = max(outliers.k * float(np.median(res[keep])), outliers.floor_m)
        worst = int(np.argmax(np.where(keep, res, -np.inf)))
        if res[worst] <= threshold:
            return CalibrationResult(pose, scale, res, keep)
        if keep.sum() <= outliers.min_points:
            raise CalibrationError(
                f"pair {worst} is off by {res[worst] * 1000:.1f} mm (threshold {threshold * 1000:.1f} mm) but "
                f"only {keep.sum()} pairs are left; the detections disagree: check the target offset and the board")
        keep[worst] = False


def pose_difference(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(translation m, rotation rad) between two 4x4 poses."""
    translation = float(np.linalg.norm(a[:3, 3] - b[:3, 3]))
    cos_angle = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    return translation, float(math.acos(min(1.0, max(-1.0, cos_angle))))


def matrix_to_quaternion(rotation: np.ndarray) -> list[float]:
    """(qx, qy, qz, qw), qw >= 0, of a 3x3 rotation matrix."""
    m = np.asarray(rotation, dtype=np.float64)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = np.array([(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = np.zeros(4)
        q[i], q[j], q[k] = 0.25 * s, (m[j, i] + m[i, j]) / s, (m[k, i] + m[i, k]) / s
        q[3] = (m[k, j] - m[j, k]) / s
    q /= np.linalg.norm(q)
    return (-q if q[3] < 0 else q).tolist()


def perturb_pose(pose: np.ndarray, translation_m: float, rotation_rad: float, seed: int = 0) -> np.ndarray:
    """``pose`` moved by ``translation_m`` and turned by ``rotation_rad`` about random directions
    (for tests and the sim check of a calibration)."""
    rng = np.random.default_rng(seed)
    direction = rng.normal(size=3)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    turn = np.eye(3) + math.sin(rotation_rad) * k + (1 - math.cos(rotation_rad)) * k @ k
    out = np.array(pose, dtype=np.float64)
    out[:3, :3] = turn @ out[:3, :3]
    out[:3, 3] += translation_m * direction / np.linalg.norm(direction)
    return out
