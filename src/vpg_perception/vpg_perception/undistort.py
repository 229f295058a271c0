"""Lens distortion removal before projection (pure: no rclpy, no message types).

``compute_heightmap`` projects with a pinhole model. A camera whose camera_info has non-zero
distortion coefficients ``D`` (realsense2_camera reports the colour sensor's as ``plumb_bob``) bends
straight lines by a few pixels towards the image corners, which at 0.5 m puts points millimetres
off. ``Undistortion`` resamples the colour and the colour-aligned depth onto the pinhole image of the
same ``K``, so the heightmap code keeps its intrinsics. Colour is interpolated bilinearly; depth takes
the nearest pixel, because blending across an object's edge would invent points between the object
and the table. With all of ``D`` zero there is nothing to do and ``undistortion_for`` returns None.
"""
from __future__ import annotations

from typing import Sequence

import cv2
import numpy as np

# camera_info distortion models (sensor_msgs/distortion_models) that are OpenCV's polynomial model,
# with the number of coefficients each carries in D.
SUPPORTED_MODELS = {"plumb_bob": 5, "rational_polynomial": 8}


class Undistortion:
    """Remaps an image of ``width`` x ``height`` taken through ``k`` (3x3) with distortion ``d`` onto
    the distortion-free image with the same ``k``. The maps are built once (a few ms), each image
    costs one remap."""

    def __init__(self, k: np.ndarray, d: Sequence[float], model: str, width: int, height: int):
        k = np.asarray(k, dtype=np.float64)
        d = np.asarray(list(d), dtype=np.float64)
        expected = SUPPORTED_MODELS.get(model)
        if expected is None:
            raise ValueError(f"distortion model {model!r} with non-zero D is not supported (only "
                             f"{', '.join(SUPPORTED_MODELS)}): undistort upstream or publish rectified images")
        if d.shape != (expected,) or not np.all(np.isfinite(d)):
            raise ValueError(f"{model} needs {expected} finite distortion coefficients, got {d.tolist()}")
        if k.shape != (3, 3) or not np.all(np.isfinite(k)):
            raise ValueError(f"intrinsics must be a finite 3x3 K, got {k.tolist()}")
        self.k, self.d, self.model = k, d, model
        self.size = (int(width), int(height))
        # Fixed-point maps: about twice as fast to remap with as float ones, same pixels for nearest.
        self._map1, self._map2 = cv2.initUndistortRectifyMap(k, d, None, k, self.size, cv2.CV_16SC2)

    def matches(self, k: np.ndarray, d: Sequence[float], model: str, width: int, height: int) -> bool:
        """True when built for exactly these parameters (camera_info repeats them with every frame)."""
        return (self.model == model and self.size == (int(width), int(height))
                and np.array_equal(self.k, np.asarray(k, dtype=np.float64))
                and np.array_equal(self.d, np.asarray(list(d), dtype=np.float64)))

    def _check(self, image: np.ndarray) -> None:
        if image.shape[:2] != (self.size[1], self.size[0]):
            raise ValueError(f"image is {image.shape[1]}x{image.shape[0]} but the distortion was given for "
                             f"{self.size[0]}x{self.size[1]}")

    def color(self, rgb: np.ndarray) -> np.ndarray:
        """HxWx3 uint8 -> the same, undistorted (bilinear; black outside the lens's view)."""
        self._check(rgb)
        return cv2.remap(rgb, self._map1, self._map2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=0)

    def depth(self, depth_m: np.ndarray) -> np.ndarray:
        """HxW float metres -> the same, undistorted (nearest pixel; 0 = no return outside the view)."""
        self._check(depth_m)
        return cv2.remap(depth_m, self._map1, self._map2, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=0)


def has_distortion(d: Sequence[float]) -> bool:
    """Whether camera_info's D asks for any correction (an empty D, or all zeros, does not)."""
    return any(float(v) != 0.0 for v in d)


def undistortion_for(k: np.ndarray, d: Sequence[float], model: str, width: int, height: int,
                     previous: Undistortion | None = None) -> Undistortion | None:
    """The Undistortion for these camera_info values: None when D is all zero, ``previous`` when it
    was built for the same values, else a new one. ValueError for an unsupported model or bad D."""
    if not has_distortion(d):
        return None
    if previous is not None and previous.matches(k, d, model, width, height):
        return previous
    return Undistortion(k, d, model, width, height)
