"""RGB-D image -> orthographic top-down heightmap (the VPG state): NumPy, per-pixel loop in C where built.

Same result as the original VPG ``utils.get_heightmap`` (see ``heightmap_reference``): each valid
depth pixel is back-projected with the pinhole intrinsics, moved into ``base`` with the
camera pose, and the highest point that falls in a heightmap cell sets that cell's height and
colour. Grid (docs/design.md "Heightmap grid"): row ``i`` covers y in ``[y_min + i*res, y_min +
(i+1)*res)``, column ``j`` covers x in ``[x_min + j*res, x_min + (j+1)*res)``; heights are metres
above ``z_min`` (points below ``z_min`` count as seen at height 0); points at or above ``z_max`` are
dropped; cells no point reached are 0 (colour and height).

Ties (two points of a cell at exactly the same height, common on flat surfaces seen straight down)
go to the later pixel in row-major image order, as the original's ascending write order does with a
stable sort.

The speed comes from not sorting and from doing per camera what does not depend on depth:
``HeightmapProjector`` caches, per pixel, the depth interval that lands inside the workspace (so a
frame's filtering is two comparisons of the raw depth image) and the linear coefficients of its
grid column, row and height; a frame then costs three multiply-adds per pixel of the image crop
that sees the workspace, one ``np.maximum.at`` for the highest point per cell and one
fancy-index write for its colour. A projector reuses its buffers: use one per thread.

Where ``_heightmap_kernel`` is built (setup.py compiles ``csrc/heightmap_kernel.c``), the same
per-pixel arithmetic runs as one C pass over the image, about twice as fast as the NumPy passes;
the NumPy version stays as the fallback, and tests hold the two to bit-identical heightmaps.
"""
from __future__ import annotations

import dataclasses
import sys
import threading
from typing import Any

import numpy as np

from .cell_config import Workspace

try:  # built by setup.py (scripts/setup.sh, colcon); without it the NumPy version runs
    from . import _heightmap_kernel
except ImportError:  # pragma: no cover - only on an install that skipped the C build
    _heightmap_kernel = None

__all__ = ["compute_heightmap", "HeightmapProjector", "HeightmapData", "depth_mm_to_m", "workspace_limits",
           "grid_shape", "kernel_available"]

# 16UC1 depth (RealSense, our sim) is millimetres; 0 means "no return".
DEPTH_MM_TO_M = np.float32(0.001)
_RGB = np.dtype("V3")
# Rows of the image crop processed at a time (a band's temporaries, ~100 x 640 doubles, fit in L2).
_BAND_ROWS = 96
# Kept off the far edge of the grid (in cells, 2e-12 m at 2 mm): far above float64 rounding of the
# cell coordinate, far below anything physical.
_SLIVER_CELLS = 1e-9


def kernel_available() -> bool:
    """Whether the compiled per-pixel loop is built (``HeightmapProjector`` then uses it)."""
    return _heightmap_kernel is not None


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
    """3x2 float64 ``[[x_min, x_max], [y_min, y_max], [z_min, z_max]]`` (metres, base) from a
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
        raise ValueError(f"camera_pose must be a finite 4x4 camera-to-base transform, got shape {pose.shape}")
    return k, pose


@dataclasses.dataclass
class HeightmapProjector:
    """Heightmaps for one camera (intrinsics, pose, image size) and one grid; reuse it per frame.

    ``intrinsics`` 3x3 pixels; ``camera_pose`` 4x4 camera-optical-frame -> base; ``workspace``
    3x2 metres in base; ``resolution`` metres per cell; ``image_shape`` (height, width).
    Frames go through the compiled per-pixel loop (``_heightmap_kernel``) where it is built, and
    through the NumPy version otherwise; both give bit-identical heightmaps.
    """

    intrinsics: np.ndarray
    camera_pose: np.ndarray
    workspace: np.ndarray
    resolution: float
    image_shape: tuple[int, int]
    # False: the NumPy version even where the compiled kernel is built (for tests and benchmarks).
    use_kernel: bool = True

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
        limits, res = self.workspace, self.resolution
        # A pixel (u, v) at depth d lands at  d * (R @ [(u-cx)/fx, (v-cy)/fy, 1]) + t  in base.
        # Per pixel that is linear in d, so everything but d is computed once here: the fractional
        # grid column and row, d * a + b (cells are their floor), and the height d * a_z + t_z.
        u = np.arange(width, dtype=np.float64)
        v = np.arange(height, dtype=np.float64)
        ray_x = np.broadcast_to((u - k[0, 2]) / k[0, 0], (height, width))
        ray_y = np.broadcast_to(((v - k[1, 2]) / k[1, 1])[:, None], (height, width))
        rot, offset = self.camera_pose[:3, :3], self.camera_pose[:3, 3]
        coef = [rot[a, 0] * ray_x + rot[a, 1] * ray_y + rot[a, 2] for a in range(3)]
        self._col_a = coef[0] / res
        self._col_b = (offset[0] - limits[0, 0]) / res
        self._row_a = coef[1] / res
        self._row_b = (offset[1] - limits[1, 0]) / res
        self._z_a = coef[2]
        self._z_b = offset[2]
        self._cols_f = (limits[0, 1] - limits[0, 0]) / res
        self._rows_f = (limits[1, 1] - limits[1, 0]) / res
        # x < x_max, and never a column past the grid when the workspace is not whole cells; less
        # a sliver of 1e-9 cell, so that rounding in d * a + b can never truncate to cols.
        self._col_limit = min(self._cols_f, float(self.shape[1])) - _SLIVER_CELLS
        self._row_limit = min(self._rows_f, float(self.shape[0])) - _SLIVER_CELLS
        # Which depths d keep pixel (u, v): each of 0 <= col < cols, 0 <= row < rows and z < z_max
        # is linear in d, so together they are one interval [lo, hi) per pixel, computed once here.
        # A frame's tests are then two comparisons of the raw depth, with no coordinate arithmetic.
        lo = np.full((height, width), np.nextafter(0.0, 1.0))  # d > 0
        hi = np.full((height, width), np.inf)
        for a, b, low, high in ((self._col_a, self._col_b, 0.0, self._col_limit),
                                (self._row_a, self._row_b, 0.0, self._row_limit),
                                (self._z_a, self._z_b, -np.inf, limits[2, 1])):
            with np.errstate(divide="ignore", invalid="ignore"):
                d_low, d_high = (low - b) / a, (high - b) / a
            inside_at_any_depth = (b >= low) & (b < high)
            # a < 0 flips the inequalities: a*d+b >= low is d <= d_low, a*d+b < high is d > d_high.
            lo = np.maximum(lo, np.where(a > 0, d_low, np.where(a < 0, np.nextafter(d_high, np.inf),
                                                                 np.where(inside_at_any_depth, 0.0, np.inf))))
            hi = np.minimum(hi, np.where(a > 0, d_high, np.where(a < 0, np.nextafter(d_low, np.inf),
                                                                  np.where(inside_at_any_depth, np.inf, 0.0))))
        self._lo64, self._hi64 = lo, hi
        # A camera aligned with base's axes (a common top-down mounting, and the sim's) has
        # coefficients that vary along one image axis only: keep those as broadcastable vectors,
        # which saves reading three full coefficient images per frame.
        self._col_a, self._row_a, self._z_a = (_compact(a) for a in (self._col_a, self._row_a, self._z_a))
        # With one height factor a_z < 0 for all pixels (an axis-aligned camera looking down),
        # z = d * a_z + t_z is the same order as -d: the nearest point per cell is the highest,
        # so the reduction runs on the depth itself and z is computed only for the winners.
        self._depth_orders_height = self._z_a.shape == (1, 1) and float(self._z_a[0, 0]) < 0
        # The same tests for float32 depth (the camera's own precision): d32 >= lo exactly when
        # d32 >= the smallest float32 >= lo, and likewise for d32 < hi.
        self._lo32, self._hi32 = _ceil_to_float32(lo), _ceil_to_float32(hi)
        n_pixels = height * width
        self._cell = np.empty(n_pixels, dtype=np.intp)
        self._z = np.empty(n_pixels)
        n_band = _BAND_ROWS * width
        self._band_depth, self._band_col, self._band_row = (np.empty(n_band) for _ in range(3))
        self._band_int = np.empty(n_band, dtype=np.intp)
        self._keys = np.empty(n_pixels, dtype=np.int64)
        self._kernel = _heightmap_kernel if self.use_kernel else None
        if self._kernel is not None:
            self._prepare_kernel()

    def matches(self, intrinsics: Any, camera_pose: Any, workspace: Any, resolution: float,
                image_shape: tuple[int, int]) -> bool:
        return (tuple(image_shape) == self.image_shape and float(resolution) == self.resolution
                and np.array_equal(np.asarray(intrinsics, dtype=np.float64), self.intrinsics)
                and np.array_equal(np.asarray(camera_pose, dtype=np.float64), self.camera_pose)
                and np.array_equal(workspace_limits(workspace), self.workspace))

    def _bands(self, crop: tuple[slice, slice], crop_shape: tuple[int, int]):
        """(first, last crop row, image slices, pixels) of each band of ``_BAND_ROWS`` crop rows:
        the crop is worked through in bands so a band's temporaries stay in cache."""
        rows_c, width_c = crop_shape
        r0, columns = crop[0].start, crop[1]
        for start in range(0, rows_c, _BAND_ROWS):
            stop = min(rows_c, start + _BAND_ROWS)
            yield start, stop, (slice(r0 + start, r0 + stop), columns), (stop - start) * width_c

    def _band_cells(self, depth: np.ndarray, band: tuple[slice, slice], m: int, out: np.ndarray) -> None:
        """Grid cell index (row * cols + col) of each band pixel at ``depth`` into ``out`` (intp).

        Kept pixels have 0 <= a*d + b < cols - 1e-9 up to ~1e-13 rounding, so the truncating cast is
        floor and stays on the grid; pixels not kept get garbage that the callers deal with.
        """
        colf = self._band_col[:m].reshape(depth.shape)
        rowf = self._band_row[:m].reshape(depth.shape)
        col_int = self._band_int[:m].reshape(depth.shape)
        np.multiply(depth, _band(self._col_a, *band), out=colf)
        colf += self._col_b
        np.multiply(depth, _band(self._row_a, *band), out=rowf)
        rowf += self._row_b
        np.copyto(out, rowf, casting="unsafe")
        out *= self.shape[1]
        np.copyto(col_int, colf, casting="unsafe")
        out += col_int

    def _crop_points(self, depth_m: np.ndarray, crop: tuple[slice, slice], crop_shape: tuple[int, int]
                     ) -> tuple[np.ndarray, np.ndarray]:
        """Flat (cell index, height z or depth) of every crop pixel, float64 (meaningful where
        kept); depth instead of z where ``_depth_orders_height``. Into preallocated buffers, so no
        frame pays for fresh page faults."""
        n = crop_shape[0] * crop_shape[1]
        cell = self._cell[:n].reshape(crop_shape)
        z = self._z[:n].reshape(crop_shape)
        with np.errstate(invalid="ignore", over="ignore"):
            for start, stop, band, m in self._bands(crop, crop_shape):
                band_z = z[start:stop]
                depth = band_z if self._depth_orders_height else self._band_depth[:m].reshape(band_z.shape)
                np.copyto(depth, depth_m[band])
                self._band_cells(depth, band, m, cell[start:stop])
                if not self._depth_orders_height:
                    np.multiply(depth, _band(self._z_a, *band), out=band_z)
                    band_z += self._z_b
        return cell.reshape(-1), z.reshape(-1)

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
        if self._kernel is not None:
            return self._project_in_kernel(np.ascontiguousarray(color), depth_m)
        rows, cols = self.shape
        n_cells = rows * cols
        if depth_m.dtype == np.float32:
            keep = depth_m >= self._lo32
            keep &= depth_m < self._hi32
        else:
            depth_m = depth_m.astype(np.float64, copy=False)
            keep = depth_m >= self._lo64
            keep &= depth_m < self._hi64
        row_any = np.flatnonzero(keep.any(axis=1))
        if row_any.size == 0:
            return np.zeros((rows, cols, 3), dtype=np.uint8), np.zeros((rows, cols), dtype=np.float32)
        col_any = np.flatnonzero(keep.any(axis=0))
        crop = (slice(row_any[0], row_any[-1] + 1), slice(col_any[0], col_any[-1] + 1))
        crop_shape = (crop[0].stop - crop[0].start, crop[1].stop - crop[1].start)
        if (self._depth_orders_height and depth_m.dtype == np.float32 and depth_m.size < 1 << _PIXEL_BITS
                and _LITTLE_ENDIAN):
            cell, keys = self._crop_keys(depth_m, keep, crop, crop_shape)
            return self._top_by_depth_keys(color, cell, keys)
        cell, z = self._crop_points(depth_m, crop, crop_shape)
        keep = np.ascontiguousarray(keep[crop]).reshape(-1)
        # Points that failed a test go to one spare cell past the grid instead of being compacted
        # out: most crop pixels pass, so this is cheaper than gathering the ones that do.
        np.putmask(cell, ~keep, n_cells)
        # z holds heights, or depths where the nearest point is the highest (then min, not max).
        reduce, start = (np.minimum, np.inf) if self._depth_orders_height else (np.maximum, -np.inf)
        top = np.full(n_cells + 1, start)
        with np.errstate(invalid="ignore"):  # NaN depths end in the spare cell
            reduce.at(top, cell, z)
        # Colour of the highest point: of the points that reach their cell's top, the last in image
        # order wins the (sequential) fancy-index write of its pixel index; an RGB pixel then moves
        # as one 3-byte item, and unseen cells read the black pixel appended at the end.
        is_top = np.flatnonzero(z == top[cell])
        crop_rgb = np.ascontiguousarray(color[crop]).view(_RGB).reshape(-1)
        winner = np.full(n_cells + 1, crop_rgb.size, dtype=np.intp)
        winner[cell[is_top]] = is_top
        crop_rgb = np.append(crop_rgb, np.zeros(1, dtype=_RGB))
        color_hm = crop_rgb[winner[:n_cells]].view(np.uint8).reshape(rows, cols, 3)
        top = top[:n_cells]
        if self._depth_orders_height:
            top = top * self._z_a[0, 0] + self._z_b  # the winners' z, by the same formula
        # Unseen cells hold -inf, which the clip at 0 turns into the required 0.
        height_hm = np.maximum(top - self.workspace[2, 0], 0.0).astype(np.float32).reshape(rows, cols)
        return color_hm, height_hm

    def _project_in_kernel(self, color: np.ndarray, depth_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``project`` through the compiled loop, with the constants of the NumPy path it mirrors."""
        if depth_m.dtype == np.float32:
            lo, hi, finish = self._lo32, self._hi32, self._kernel_finish32
        else:
            depth_m = depth_m.astype(np.float64, copy=False)
            lo, hi, finish = self._lo64, self._hi64, self._kernel_finish64
        rows, cols = self.shape
        color_hm = np.empty((rows, cols, 3), dtype=np.uint8)
        height_hm = np.empty((rows, cols), dtype=np.float32)
        self._kernel.project(np.ascontiguousarray(depth_m), lo, hi, color, depth_m.dtype == np.float64,
                             *self.image_shape, *self._kernel_coefficients, rows, cols, *finish,
                             self._kernel_top, self._kernel_winner, color_hm, height_hm)
        return color_hm, height_hm

    def _prepare_kernel(self) -> None:
        """The kernel's per-camera arguments: coefficients with their strides, and per depth type
        the mode and height constants (h = max((top * scale + offset) + offset2, 0)) that
        reproduce the NumPy path that type takes, rounding included."""
        n_cells = self.shape[0] * self.shape[1]
        self._kernel_top, self._kernel_winner = np.empty(n_cells), np.empty(n_cells, dtype=np.int64)
        self._kernel_coefficients = (*_strided(self._col_a), float(self._col_b), *_strided(self._row_a),
                                     float(self._row_b), *_strided(self._z_a), float(self._z_b))
        z_min = float(self.workspace[2, 0])
        if not self._depth_orders_height:  # top is z: z - z_min
            self._kernel_finish32 = self._kernel_finish64 = (_heightmap_kernel.HIGHEST, 1.0, 0.0, -z_min)
            return
        a_z = float(self._z_a[0, 0])
        # top is the nearest depth d. float32 (as _top_by_depth_keys): d * a_z + (t_z - z_min);
        # float64 (as the general path): (d * a_z + t_z) - z_min.
        self._kernel_finish32 = (_heightmap_kernel.NEAREST, a_z, float(self._z_b - self.workspace[2, 0]), 0.0)
        self._kernel_finish64 = (_heightmap_kernel.NEAREST, a_z, float(self._z_b), -z_min)

    def _crop_keys(self, depth_m: np.ndarray, keep: np.ndarray, crop: tuple[slice, slice],
                   crop_shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        """Flat (cell index, sort key) of every crop pixel for ``_top_by_depth_keys``.

        A key is an int64 whose high 32 bits are the float32 depth's bits and whose low 32 bits
        are the reversed pixel index; the low halves are written once per crop and kept, so a
        frame writes only the depth bits. Each band is finished while it is in cache, with its
        depth widened to float64 once for the cell arithmetic; the pixels not kept then go to the
        spare cell in one sparse write (masked passes over every pixel cost more: most are kept).
        """
        n = crop_shape[0] * crop_shape[1]
        cell = self._cell[:n].reshape(crop_shape)
        keys = self._keys_for_crop(crop, crop_shape)
        depth_bits = keys.view(np.uint32).reshape(crop_shape[0], crop_shape[1], 2)[:, :, 1]
        n_cols = self.shape[1]
        with np.errstate(invalid="ignore", over="ignore"):
            for start, stop, band, m in self._bands(crop, crop_shape):
                depth = depth_m[band]
                np.copyto(depth_bits[start:stop], depth.view(np.uint32))
                depth64 = self._band_depth[:m].reshape(depth.shape)
                colf = self._band_col[:m].reshape(depth.shape)
                rowf = self._band_row[:m].reshape(depth.shape)
                col_int = self._band_int[:m].reshape(depth.shape)
                band_cell = cell[start:stop]
                np.copyto(depth64, depth)
                np.multiply(depth64, _band(self._col_a, *band), out=colf)
                colf += self._col_b
                np.multiply(depth64, _band(self._row_a, *band), out=rowf)
                rowf += self._row_b
                np.copyto(band_cell, rowf, casting="unsafe")
                band_cell *= n_cols
                np.copyto(col_int, colf, casting="unsafe")
                band_cell += col_int
        # The few pixels not kept (dropouts, the crop's corners off the workspace) may hold any
        # cell index, or a key of a negative depth that would win: they go to the spare cell.
        cell = cell.reshape(-1)
        cell[np.flatnonzero(~keep[crop])] = self.shape[0] * n_cols
        return cell, keys.reshape(-1)

    def _top_by_depth_keys(self, color: np.ndarray, cell: np.ndarray, keys: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray]:
        """The nearest point per cell and its pixel in one reduction (axis-aligned camera, float32 depth).

        A positive float32's bit pattern orders like its value, so ``bits << 32 | (2**32 - 1 - pixel)``
        is an int64 whose minimum per cell is the nearest depth and, on a tie, the later pixel in
        image order: the same winner as the general path, without the second pass that finds it.
        """
        rows, cols = self.shape
        n_cells = rows * cols
        height, width = self.image_shape
        # Unseen cells keep a key that decodes to the black pixel appended below and the largest
        # float32 depth, whose height clips to 0: no separate "seen" mask is needed. Every kept
        # depth is finite and below it, so it never wins a seen cell.
        top = np.full(n_cells + 1, (_FLOAT32_MAX_BITS << _PIXEL_BITS) | (_PIXEL_MASK - height * width),
                      dtype=np.int64)
        np.minimum.at(top, cell, keys)
        halves = top[:n_cells].view(np.uint32).reshape(n_cells, 2)
        pixel = np.subtract(np.uint32(_PIXEL_MASK), halves[:, 0])
        # np.take along axis 0 moves each 3-byte pixel about twice as fast as fancy indexing of "V3".
        rgb = np.concatenate((color.reshape(-1, 3), np.zeros((1, 3), dtype=np.uint8)))
        color_hm = np.take(rgb, pixel, axis=0).reshape(rows, cols, 3)
        # Height above z_min of the winning depth d: d * a_z + (t_z - z_min), in float64 as the
        # reference computes it (within 1e-16 m of its two-step sum).
        z = np.multiply(halves[:, 1].view(np.float32), self._z_a[0, 0], dtype=np.float64)
        z += self._z_b - self.workspace[2, 0]
        np.maximum(z, 0.0, out=z)
        return color_hm, z.astype(np.float32).reshape(rows, cols)

    def _keys_for_crop(self, crop: tuple[slice, slice], crop_shape: tuple[int, int]) -> np.ndarray:
        """The key buffer for this crop, its low halves holding ``2**32 - 1 - (row * width + col)``
        of each crop pixel; rewritten only when the crop changes."""
        key = (crop[0].start, crop[1].start, crop_shape)
        n = crop_shape[0] * crop_shape[1]
        keys = self._keys[:n].reshape(crop_shape)
        if getattr(self, "_keys_crop", None) != key:
            width = self.image_shape[1]
            rows = np.arange(crop[0].start, crop[0].start + crop_shape[0], dtype=np.int64)
            columns = np.arange(crop[1].start, crop[1].start + crop_shape[1], dtype=np.int64)
            keys[...] = _PIXEL_MASK - (rows[:, None] * width + columns[None, :])
            self._keys_crop = key
        return keys


# Pixel indices of images up to 2**32 pixels fit in the low half of a sort key.
_PIXEL_BITS = 32
_PIXEL_MASK = np.int64((1 << _PIXEL_BITS) - 1)
_FLOAT32_MAX_BITS = np.int64(np.array(np.finfo(np.float32).max, dtype=np.float32).view(np.int32))
# The key halves are written through uint32 views, low half first.
_LITTLE_ENDIAN = sys.byteorder == "little"


def _strided(values: np.ndarray) -> tuple[np.ndarray, int, int]:
    """A contiguous full or ``_compact`` coefficient array with its (row, column) strides in
    elements, 0 along an axis it is constant on: how the kernel indexes it."""
    return values, values.shape[1] if values.shape[0] > 1 else 0, 1 if values.shape[1] > 1 else 0


def _compact(values: np.ndarray) -> np.ndarray:
    """``values`` (H x W) as H x 1, 1 x W or 1 x 1 when it is exactly constant along the other axes."""
    if np.all(values == values[:1, :]):
        values = values[:1, :]
    if np.all(values == values[:, :1]):
        values = values[:, :1]
    return np.ascontiguousarray(values)


def _band(values: np.ndarray, rows: slice, columns: slice) -> np.ndarray:
    """The rows x columns block of a full or ``_compact`` coefficient array (broadcastable)."""
    return values[rows if values.shape[0] > 1 else slice(None), columns if values.shape[1] > 1 else slice(None)]


def _ceil_to_float32(values: np.ndarray) -> np.ndarray:
    """The smallest float32 >= each value (inf stays inf)."""
    rounded = values.astype(np.float32)
    below = rounded.astype(np.float64) < values
    rounded[below] = np.nextafter(rounded[below], np.float32(np.inf))
    return rounded


# The last projector per thread: its buffers are reused frame to frame.
_local = threading.local()


def compute_heightmap(color: np.ndarray, depth_m: np.ndarray, intrinsics: Any, camera_pose: Any,
                      workspace: Any, resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """Top-down heightmap of one aligned RGB-D frame.

    ``color`` HxWx3 uint8 (rgb); ``depth_m`` HxW float metres along the optical axis, aligned to
    colour (0, NaN, inf, negative = no return); ``intrinsics`` 3x3 K in pixels; ``camera_pose`` 4x4
    camera-optical-frame -> base; ``workspace`` 3x2 ``[[x_min, x_max], [y_min, y_max], [z_min,
    z_max]]`` metres in base (or a ``Workspace``); ``resolution`` metres per cell.
    Returns ``(color_hm, height_hm)``: rows x cols x 3 uint8 and rows x cols float32 metres above
    ``z_min`` (0 where unseen); rows index y, columns index x (224 x 224 for the VPG workspace).
    The projector for the last camera is cached per thread, so repeated calls with one camera are fast.
    """
    depth_m = np.asarray(depth_m)
    if depth_m.ndim != 2:
        raise ValueError(f"depth must be a 2-D HxW image, got shape {depth_m.shape}")
    image_shape = depth_m.shape
    projector = getattr(_local, "projector", None)
    if projector is None or not projector.matches(intrinsics, camera_pose, workspace, resolution, image_shape):
        projector = HeightmapProjector(np.asarray(intrinsics), np.asarray(camera_pose), workspace_limits(workspace),
                                       float(resolution), image_shape)
        _local.projector = projector
    return projector.project(color, depth_m)


@dataclasses.dataclass
class HeightmapData:
    """One heightmap as the policy and executor use it (no message types).

    ``color`` rows x cols x 3 uint8 rgb; ``height`` rows x cols float32 metres above
    ``workspace.z_min`` (0 = unseen); ``resolution`` metres per cell; ``workspace`` in base;
    ``stamp_ns`` the stamp of the source camera images, nanoseconds.
    """

    color: np.ndarray
    height: np.ndarray
    resolution: float
    workspace: Workspace
    stamp_ns: int = 0
