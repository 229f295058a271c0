"""Message <-> NumPy conversions at the node edge (the one perception module that imports message
types; the policy, executor and sim nodes use it too).

- ``image_to_numpy(msg)`` / ``numpy_to_image(array, encoding, header=None)``: sensor_msgs/Image with
  rgb8, bgr8, mono8 (uint8), 16UC1, mono16 (uint16, depth in millimetres) and 32FC1 (float32, depth
  in metres), honouring ``step`` (row padding) and ``is_bigendian``.
- ``camera_info_to_k(msg)``: sensor_msgs/CameraInfo -> 3x3 K (pixels).
- ``heightmap_to_msg(...)`` / ``msg_to_heightmap(msg)``: vpg_interfaces/Heightmap <-> HeightmapData.

Malformed input raises ``ValueError`` saying what was wrong, so a node can reject the message
with that reason and carry on.
"""
from __future__ import annotations

import array as pyarray
import sys
from typing import Any

import numpy as np
from sensor_msgs.msg import CameraInfo, Image
from std_msgs.msg import Header
from vpg_interfaces.msg import Heightmap

from .cell_config import Workspace
from .heightmap import HeightmapData

__all__ = ["ENCODINGS", "image_to_numpy", "numpy_to_image", "camera_info_to_k", "depth_image_to_m",
           "heightmap_to_msg", "msg_to_heightmap", "stamp_to_ns", "HeightmapData"]

# encoding -> (element dtype, channels)
ENCODINGS: dict[str, tuple[np.dtype, int]] = {
    "rgb8": (np.dtype(np.uint8), 3),
    "bgr8": (np.dtype(np.uint8), 3),
    "mono8": (np.dtype(np.uint8), 1),
    "16UC1": (np.dtype(np.uint16), 1),
    "mono16": (np.dtype(np.uint16), 1),
    "32FC1": (np.dtype(np.float32), 1),
}
_NATIVE_BIG_ENDIAN = sys.byteorder == "big"
# Larger than any camera we run (a 4K frame is 3840 x 2160): guards against absurd sizes.
MAX_SIDE_PX = 16384


def stamp_to_ns(stamp: Any) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def image_to_numpy(msg: Image) -> np.ndarray:
    """sensor_msgs/Image -> HxW (one channel) or HxWxC array in native byte order.

    The result may be a read-only view of ``msg.data`` (no copy when rows are unpadded and the
    byte order is native); copy it before writing.
    """
    encoding = msg.encoding
    if encoding not in ENCODINGS:
        raise ValueError(f"unsupported image encoding {encoding!r}; expected one of {', '.join(ENCODINGS)}")
    dtype, channels = ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    if not (0 < height <= MAX_SIDE_PX and 0 < width <= MAX_SIDE_PX):
        raise ValueError(f"image size {width}x{height} is empty or implausible (1..{MAX_SIDE_PX} px a side)")
    row_bytes = width * channels * dtype.itemsize
    if step < row_bytes:
        raise ValueError(f"step {step} B is shorter than one {encoding} row of {width} px ({row_bytes} B)")
    data = np.frombuffer(msg.data, dtype=np.uint8)
    if data.size != step * height:
        raise ValueError(f"data holds {data.size} B but step x height = {step} x {height} = {step * height} B")
    rows = data.reshape(height, step)[:, :row_bytes]
    if dtype.itemsize > 1 and bool(msg.is_bigendian) != _NATIVE_BIG_ENDIAN:
        wire = dtype.newbyteorder(">" if msg.is_bigendian else "<")
        pixels = np.ascontiguousarray(rows).view(wire).astype(dtype)
    else:
        contiguous = row_bytes == step or dtype.itemsize == 1
        pixels = rows.view(dtype) if contiguous else np.ascontiguousarray(rows).view(dtype)
    shape = (height, width) if channels == 1 else (height, width, channels)
    return pixels.reshape(shape)


def numpy_to_image(array: np.ndarray, encoding: str, header: Header | None = None) -> Image:
    """HxW or HxWxC array -> sensor_msgs/Image (unpadded rows, native byte order)."""
    if encoding not in ENCODINGS:
        raise ValueError(f"unsupported image encoding {encoding!r}; expected one of {', '.join(ENCODINGS)}")
    dtype, channels = ENCODINGS[encoding]
    pixels = np.asarray(array)
    expected_ndim = 2 if channels == 1 else 3
    if pixels.ndim != expected_ndim or (channels > 1 and pixels.shape[2] != channels):
        layout = "HxW" if channels == 1 else f"HxWx{channels}"
        raise ValueError(f"{encoding} needs an {layout} array, got shape {pixels.shape}")
    if pixels.dtype != dtype:
        raise ValueError(f"{encoding} needs {dtype} pixels, got {pixels.dtype}; convert before publishing")
    if pixels.shape[0] == 0 or pixels.shape[1] == 0:
        raise ValueError(f"cannot publish an empty {pixels.shape} image")
    msg = Image()
    if header is not None:
        msg.header = header
    msg.height, msg.width = int(pixels.shape[0]), int(pixels.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = _NATIVE_BIG_ENDIAN
    msg.step = msg.width * channels * dtype.itemsize
    data = pyarray.array("B")
    data.frombytes(memoryview(np.ascontiguousarray(pixels)).cast("B"))
    msg.data = data
    return msg


def depth_image_to_m(msg: Image) -> np.ndarray:
    """Depth Image (16UC1/mono16 millimetres, 0 = no return; or 32FC1 metres) -> HxW float32 metres."""
    if msg.encoding in ("16UC1", "mono16"):
        return image_to_numpy(msg).astype(np.float32) * np.float32(0.001)
    if msg.encoding == "32FC1":
        return image_to_numpy(msg)
    raise ValueError(f"depth image encoding {msg.encoding!r} is not 16UC1 (mm) or 32FC1 (m)")


def camera_info_to_k(msg: CameraInfo) -> np.ndarray:
    """sensor_msgs/CameraInfo -> 3x3 K in pixels (checked: finite, fx, fy > 0, last row 0 0 1)."""
    k = np.asarray(msg.k, dtype=np.float64)
    if k.size != 9:
        raise ValueError(f"CameraInfo.k must hold 9 numbers, got {k.size}")
    k = k.reshape(3, 3)
    if not np.all(np.isfinite(k)):
        raise ValueError(f"CameraInfo.k has non-finite entries: {k.tolist()}")
    if k[0, 0] <= 0 or k[1, 1] <= 0:
        raise ValueError(f"CameraInfo.k needs positive focal lengths, got fx={k[0, 0]} fy={k[1, 1]} (uncalibrated?)")
    if not np.allclose(k[2], [0.0, 0.0, 1.0]):
        raise ValueError(f"CameraInfo.k last row must be [0, 0, 1], got {k[2].tolist()}")
    if int(msg.width) <= 0 or int(msg.height) <= 0:
        raise ValueError(f"CameraInfo size {msg.width}x{msg.height} is empty")
    return k


def _flat_workspace(workspace: Any) -> list[float]:
    if isinstance(workspace, Workspace):
        return workspace.as_flat()
    values = np.asarray(workspace, dtype=np.float64).reshape(-1)
    return Workspace.from_flat(values).as_flat()


def heightmap_to_msg(color_hm: np.ndarray, height_hm: np.ndarray, resolution_m: float, workspace: Any,
                     header: Header) -> Heightmap:
    """(rows x cols x 3 uint8, rows x cols float32 metres) -> vpg_interfaces/Heightmap.

    ``workspace``: a Workspace, a flat 6-vector or 3x2 limits; ``header``: frame base, stamp of
    the source images (copied to both images' headers too).
    """
    color_hm = np.asarray(color_hm)
    height_hm = np.asarray(height_hm)
    if color_hm.shape[:2] != height_hm.shape:
        raise ValueError(f"colour heightmap {color_hm.shape} and height map {height_hm.shape} differ in size")
    if not (np.isfinite(resolution_m) and resolution_m > 0):
        raise ValueError(f"heightmap resolution must be a positive number of metres, got {resolution_m}")
    msg = Heightmap()
    msg.header = header
    msg.color = numpy_to_image(color_hm, "rgb8", header)
    msg.height = numpy_to_image(height_hm.astype(np.float32, copy=False), "32FC1", header)
    msg.resolution = float(resolution_m)
    msg.workspace = _flat_workspace(workspace)
    return msg


def msg_to_heightmap(msg: Heightmap) -> HeightmapData:
    """vpg_interfaces/Heightmap -> HeightmapData (arrays are copies, writable)."""
    if msg.color.encoding != "rgb8":
        raise ValueError(f"Heightmap.color must be rgb8, got {msg.color.encoding!r}")
    if msg.height.encoding != "32FC1":
        raise ValueError(f"Heightmap.height must be 32FC1 metres, got {msg.height.encoding!r}")
    color = np.array(image_to_numpy(msg.color))
    height = np.array(image_to_numpy(msg.height))
    if color.shape[:2] != height.shape:
        raise ValueError(f"Heightmap colour {color.shape[:2]} and height {height.shape} differ in size")
    resolution = float(msg.resolution)
    if not (np.isfinite(resolution) and resolution > 0):
        raise ValueError(f"Heightmap.resolution must be positive metres, got {resolution}")
    workspace = Workspace.from_flat(list(msg.workspace))
    if workspace.grid_shape(resolution) != height.shape:
        raise ValueError(f"Heightmap is {height.shape[0]}x{height.shape[1]} but workspace {workspace.as_flat()} at "
                         f"{resolution} m gives {workspace.grid_shape(resolution)}")
    return HeightmapData(color=color, height=height, resolution=resolution, workspace=workspace,
                         stamp_ns=stamp_to_ns(msg.header.stamp))
