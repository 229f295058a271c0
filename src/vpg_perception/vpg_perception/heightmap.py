"""RGB-D image -> orthographic top-down heightmap (the VPG state), vectorised NumPy.

Same result as the original VPG ``utils.get_heightmap`` (see ``heightmap_reference``): each valid
depth pixel is back-projected with the pinhole intrinsics, moved into ``base_link`` with the
camera pose, and the highest point that falls in a heightmap cell sets that cell's height and
colour. Grid (DESIGN.md "Heightmap grid"): row ``i`` covers y in ``[y_min + i*res, y_min +
(i+1)*res)``, column ``j`` covers x in ``[x_min + j*res, x_min + (j+1)*res)``; heights are metres
above ``z_min`` (points below ``z_min`` count as seen at height 0); points at or above ``z_max`` are
dropped; cells no point reached are 0 (colour and height).

Ties (two points of a cell at exactly the same height, common on flat surfaces seen straight down)
go to the later pixel in row-major image order, as the original's ascending write order does with a
stable sort.

The speed comes from not sorting: per-pixel ray coefficients are cached for a camera (intrinsics,
pose, image size), so a frame costs three multiply-adds per pixel for the transform, one
``np.maximum.at`` for the highest point per cell and one masked fancy-index write for its colour.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

__all__ = ["compute_heightmap", "HeightmapProjector", "depth_mm_to_m", "workspace_limits", "grid_shape"]

# 16UC1 depth (RealSense, our sim) is millimetres; 0 means "no return".
DEPTH_MM_TO_M = np.float32(0.001)


def depth_mm_to_m(depth_mm: np.ndarray) -> np.ndarray:
    """16UC1 millimetres (uint16, 0 = no return) -> float32 metres (0 stays 0 = invalid).

    float32 on purpose: a 32FC1 metre image holding the same values converts bit-identically, so
    both encodings give the same heightmap.
    """
    depth_mm = np.asarray(depth_mm)
    if depth_mm.dtype != np.uint16:
        raise ValueError(f"millimetre depth must be uint16 (16UC1), got {depth_mm.dtype}")
    return depth_mm.astype(np.float32) * DEPTH_MM_TO_M


def workspace_limits(workspace: Any) -> np.ndarray:
    """3x2 float64 ``[[x_min, x_max], [y_min, y_max], [z_min, z_max]]`` (metres, base_link) from a
    3x2 array-like, a flat 6-vector (Heightmap.msg order) or a ``cell_config.Workspace``."""
    if hasattr(workspace, "as_limits"):
        limits = np.asarray(workspace.as_limits(), dtype=np.float64)
    else:
        limits = np.asarray(workspace, dtype=np.float64)
        if limits.shape == (6,):
            limits = limits.reshape(3, 2)
    if limits.shape != (3, 2):
        raise ValueError(f"workspace must be 3x2 [[x_min, x_max], [y_min, y_max], [z_min, z_max]], "
                         f"got shape {limits.shape}")
    if not np.all(np.isfinite(limits)) or not np.all(limits[:, 0] < limits[:, 1]):
        raise ValueError(f"workspace bounds must be finite and increasing (min < max): {limits.tolist()}")
    return limits


def grid_shape(limits: np.ndarray, resolution: float) -> tuple[int, int]:
    """(rows, cols) of the heightmap for 3x2 ``limits`` at ``resolution`` metres per cell."""
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"heightmap resolution must be a positive number of metres, got {resolution}")
    rows = int(round((limits[1, 1] - limits[1, 0]) / resolution))
    cols = int(round((limits[0, 1] - limits[0, 0]) / resolution))
    if rows < 1 or cols < 1:
        raise ValueError(f"workspace {limits.tolist()} at {resolution} m gives an empty {rows}x{cols} grid")
    return rows, cols


def _check_camera(intrinsics: Any, camera_pose: Any) -> tuple[np.ndarray, np.ndarray]:
    k = np.asarray(intrinsics, dtype=np.float64)
    if k.shape != (3, 3) or not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
        raise ValueError(f"intrinsics must be a finite 3x3 K with fx, fy > 0, got {k.tolist()}")
    pose = np.asarray(camera_pose, dtype=np.float64)
    if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
        raise ValueError(f"camera_pose must be a finite 4x4 camera-to-base_link transform, got shape {pose.shape}")
    return k, pose


@dataclasses.dataclass
class HeightmapProjector:
    """Heightmaps for one camera (intrinsics, pose, image size) and one grid; reuse it per frame.

    ``intrinsics`` 3x3 pixels; ``camera_pose`` 4x4 camera-optical-frame -> base_link; ``workspace``
    3x2 metres in base_link; ``resolution`` metres per cell; ``image_shape`` (height, width).
    """

    intrinsics: np.ndarray
    camera_pose: np.ndarray
    workspace: np.ndarray
    resolution: float
    image_shape: tuple[int, int]

    def __post_init__(self) -> None:
        self.intrinsics, self.camera_pose = _check_camera(self.intrinsics, self.camera_pose)
        self.workspace = workspace_limits(self.workspace)
        self.resolution = float(self.resolution)
        self.shape = grid_shape(self.workspace, self.resolution)
        height, width = (int(v) for v in self.image_shape)
        if height < 1 or width < 1:
            raise ValueError(f"image shape must be positive (height, width), got {self.image_shape}")
        self.image_shape = (height, width)
        k = self.intrinsics
        # A pixel (u, v) at depth d lands at  d * (R @ [(u-cx)/fx, (v-cy)/fy, 1]) + t  in base_link:
        # R @ ray is fixed per camera, so it is computed once here.
        u = np.arange(width, dtype=np.float64)
        v = np.arange(height, dtype=np.float64)
        ray_x = np.broadcast_to((u - k[0, 2]) / k[0, 0], (height, width)).ravel()
        ray_y = np.broadcast_to(((v - k[1, 2]) / k[1, 1])[:, None], (height, width)).ravel()
        rot = self.camera_pose[:3, :3]
        self._coef = [rot[a, 0] * ray_x + rot[a, 1] * ray_y + rot[a, 2] for a in range(3)]
        self._offset = self.camera_pose[:3, 3].copy()
        n = height * width
        self._buf = [np.empty(n) for _ in range(3)]
        self._mask = np.empty(n, dtype=bool)
        self._tmp_mask = np.empty(n, dtype=bool)

    def matches(self, intrinsics: Any, camera_pose: Any, workspace: Any, resolution: float,
                image_shape: tuple[int, int]) -> bool:
        return (tuple(image_shape) == self.image_shape and float(resolution) == self.resolution
                and np.array_equal(np.asarray(intrinsics, dtype=np.float64), self.intrinsics)
                and np.array_equal(np.asarray(camera_pose, dtype=np.float64), self.camera_pose)
                and np.array_equal(workspace_limits(workspace), self.workspace))

    def project(self, color: np.ndarray, depth_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``color`` HxWx3 uint8, ``depth_m`` HxW metres (0 / NaN / inf / negative = no return) ->
        (color_hm rows x cols x 3 uint8, height_hm rows x cols float32 metres above z_min)."""
        height, width = self.image_shape
        color = np.asarray(color)
        depth_m = np.asarray(depth_m)
        if color.shape != (height, width, 3) or color.dtype != np.uint8:
            raise ValueError(f"color must be {height}x{width}x3 uint8, got {color.shape} {color.dtype}")
        if depth_m.shape != (height, width):
            raise ValueError(f"depth must be {height}x{width} (aligned to colour), got {depth_m.shape}")
        if depth_m.dtype.kind != "f":
            raise ValueError(f"depth_m must be float metres, got {depth_m.dtype}; convert 16UC1 with depth_mm_to_m")
        limits, res = self.workspace, self.resolution
        rows, cols = self.shape
        depth = depth_m.reshape(-1)
        px, py, pz = self._buf
        mask, tmp = self._mask, self._tmp_mask
        with np.errstate(invalid="ignore", over="ignore"):
            np.multiply(depth, self._coef[0], out=px)
            px += self._offset[0]
            np.multiply(depth, self._coef[1], out=py)
            py += self._offset[1]
            np.multiply(depth, self._coef[2], out=pz)
            pz += self._offset[2]
            # NaN and +-inf depths fail the x test (inf * coef is +-inf, or NaN where coef is 0).
            np.greater(depth, 0, out=mask)
            mask &= np.greater_equal(px, limits[0, 0], out=tmp)
            mask &= np.less(px, limits[0, 1], out=tmp)
            mask &= np.greater_equal(py, limits[1, 0], out=tmp)
            mask &= np.less(py, limits[1, 1], out=tmp)
            mask &= np.less(pz, limits[2, 1], out=tmp)
        index = np.flatnonzero(mask)
        col = np.floor((px[index] - limits[0, 0]) / res).astype(np.intp)
        row = np.floor((py[index] - limits[1, 0]) / res).astype(np.intp)
        z = pz[index]
        # x < x_max can still floor to cols when (x_max - x_min) / res is not a whole number of cells.
        inside = (row < rows) & (col < cols)
        if not inside.all():
            index, row, col, z = index[inside], row[inside], col[inside], z[inside]
        cell = row * cols + col
        top = np.full(rows * cols, -np.inf)
        np.maximum.at(top, cell, z)
        # Colour of the highest point: of the points that reach their cell's top, the last in image
        # order wins the (sequential) fancy-index write.
        is_top = z == top[cell]
        color_flat = np.zeros((rows * cols, 3), dtype=np.uint8)
        color_flat[cell[is_top]] = color.reshape(-1, 3)[index[is_top]]
        seen = top > -np.inf
        height_flat = np.zeros(rows * cols, dtype=np.float32)
        height_flat[seen] = np.maximum(top[seen] - limits[2, 0], 0.0)
        return color_flat.reshape(rows, cols, 3), height_flat.reshape(rows, cols)


_cached: list[HeightmapProjector] = []


def compute_heightmap(color: np.ndarray, depth_m: np.ndarray, intrinsics: Any, camera_pose: Any,
                      workspace: Any, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """Top-down heightmap of one aligned RGB-D frame.

    ``color`` HxWx3 uint8 (rgb); ``depth_m`` HxW float metres along the optical axis, aligned to
    colour (0, NaN, inf, negative = no return); ``intrinsics`` 3x3 K in pixels; ``camera_pose`` 4x4
    camera-optical-frame -> base_link; ``workspace`` 3x2 ``[[x_min, x_max], [y_min, y_max], [z_min,
    z_max]]`` metres in base_link (or a ``Workspace``); ``resolution`` metres per cell.
    Returns ``(color_hm, height_hm)``: rows x cols x 3 uint8 and rows x cols float32 metres above
    ``z_min`` (0 where unseen); rows index y, columns index x (224 x 224 for the VPG workspace).
    The projector for the last camera is cached, so repeated calls with one camera are fast.
    """
    depth_m = np.asarray(depth_m)
    if depth_m.ndim != 2:
        raise ValueError(f"depth must be a 2-D HxW image, got shape {depth_m.shape}")
    image_shape = depth_m.shape
    if not (_cached and _cached[0].matches(intrinsics, camera_pose, workspace, resolution, image_shape)):
        projector = HeightmapProjector(np.asarray(intrinsics), np.asarray(camera_pose), workspace_limits(workspace),
                                       float(resolution), image_shape)
        _cached[:] = [projector]
    return _cached[0].project(color, depth_m)
