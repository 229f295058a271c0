"""Simulated RealSense: OpenGL view/projection matrices from a pinhole CameraModel, metric depth.

Frames: the camera pose is camera_color_optical_frame (z forward, x right, y down) in base_link;
OpenGL's camera looks down its -z with y up, i.e. the optical frame turned by pi about x.
Depth is the z distance along the optical axis in metres (what an aligned RealSense depth gives).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from vpg_perception.cell_config import CameraModel

_OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclasses.dataclass(frozen=True)
class RenderSettings:
    """Clip planes (metres) of the depth buffer; depth outside them reads as 0 (no return)."""

    near_m: float = 0.05
    far_m: float = 3.0


def view_matrix(camera: CameraModel) -> list[float]:
    """Column-major 4x4 world-to-OpenGL-camera matrix for ``pybullet.getCameraImage``."""
    gl_to_world = camera.pose_matrix @ _OPTICAL_TO_GL
    return np.linalg.inv(gl_to_world).T.reshape(-1).tolist()


def projection_matrix(camera: CameraModel, settings: RenderSettings = RenderSettings()) -> list[float]:
    """Column-major OpenGL projection giving pixel (u, v) = (fx X/Z + cx, fy Y/Z + cy).

    OpenGL pixel centres sit at index + 0.5, so the principal point is shifted by half a pixel to
    keep the pinhole convention (pixel index i has its centre at i) of the calibration.
    """
    w, h = camera.width, camera.height
    n, f = settings.near_m, settings.far_m
    cx, cy = camera.cx + 0.5, camera.cy + 0.5
    proj = np.array([
        [2 * camera.fx / w, 0.0, 1.0 - 2.0 * cx / w, 0.0],
        [0.0, 2 * camera.fy / h, 2.0 * cy / h - 1.0, 0.0],
        [0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n)],
        [0.0, 0.0, -1.0, 0.0]])
    return proj.T.reshape(-1).tolist()


def linearize_depth(depth_buffer: np.ndarray, settings: RenderSettings = RenderSettings()) -> np.ndarray:
    """Metric z depth (float32 metres) from an OpenGL depth buffer in [0, 1]; 0 at the far plane."""
    n, f = settings.near_m, settings.far_m
    buffer = np.asarray(depth_buffer, dtype=np.float64)
    depth = f * n / (f - (f - n) * buffer)
    depth[buffer >= 1.0 - 1e-7] = 0.0
    return depth.astype(np.float32)


def depth_to_millimetres(depth_m: np.ndarray) -> np.ndarray:
    """16UC1 millimetres (RealSense aligned depth), 0 where there is no depth."""
    return np.clip(np.round(np.asarray(depth_m) * 1000.0), 0, 65535).astype(np.uint16)


def oblique_camera_pose(target_xyz=(-0.5, 0.0, 0.0), distance_m: float = 0.9,
                        elevation_deg: float = 45.0) -> list[float]:
    """``camera_pose`` (x y z qx qy qz qw) of a camera looking at ``target_xyz`` from the -x side,
    ``elevation_deg`` above the table (the original VPG simulation's oblique view), image x = base -y.
    """
    e = np.radians(elevation_deg)
    target = np.asarray(target_xyz, dtype=np.float64)
    position = target + distance_m * np.array([-np.cos(e), 0.0, np.sin(e)])
    z = (target - position) / np.linalg.norm(target - position)
    x = np.array([0.0, -1.0, 0.0])
    y = np.cross(z, x)
    rotation = np.column_stack([x, y, z])
    return [*position.tolist(), *matrix_to_quaternion(rotation)]


def matrix_to_quaternion(r: np.ndarray) -> list[float]:
    """(qx, qy, qz, qw) of a rotation matrix."""
    m = np.asarray(r, dtype=np.float64)
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    q = np.asarray(q)
    return (q / np.linalg.norm(q)).tolist()
