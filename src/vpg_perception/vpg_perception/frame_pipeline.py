"""Camera frames -> heightmaps, with the checks a node needs to survive bad input (pure: no
rclpy, no message types; heightmap_node converts messages and calls this).

Every frame handed in is either accepted (queued for pairing) or rejected with a reason
(``FrameRejected``); the counts are kept in ``PipelineStats`` for /diagnostics. A rejected frame
never disturbs the state built from good ones (intrinsics, queued frames).
"""
from __future__ import annotations

import collections
import dataclasses
import logging

import numpy as np

from .cell_config import Workspace
from .frames import frame_mismatch
from .heightmap import HeightmapData, compute_heightmap
from .stamp_pairing import StampPairer
from .undistort import Undistortion, undistortion_for

_log = logging.getLogger(__name__)

SOURCES = ("color", "depth", "color_info", "depth_info", "pair")


# Why input is refused, for /diagnostics counts (the message text has the details).
KINDS = ("unreadable", "bad_camera_info", "no_camera_info", "bad_array", "size_mismatch", "blind_depth",
         "pair_failed", "internal", "wrong_frame")


class FrameRejected(ValueError):
    """A frame or camera_info that was refused; ``source`` is one of SOURCES, ``kind`` of KINDS."""

    def __init__(self, source: str, reason: str, kind: str):
        super().__init__(f"{source}: {reason}")
        self.source = source
        self.reason = reason
        self.kind = kind


@dataclasses.dataclass
class CameraInfoData:
    """Intrinsics of one stream: ``k`` 3x3 pixels, image ``width`` x ``height`` pixels, and the lens
    distortion to remove before projecting (None: D is zero, the image is already pinhole)."""

    k: np.ndarray
    width: int
    height: int
    undistortion: Undistortion | None = None


@dataclasses.dataclass
class PipelineStats:
    """Counts since start: received and rejected per source, rejections per kind, heightmaps
    produced; the last rejection's text."""

    received: collections.Counter = dataclasses.field(default_factory=collections.Counter)
    rejected: collections.Counter = dataclasses.field(default_factory=collections.Counter)
    rejected_kinds: collections.Counter = dataclasses.field(default_factory=collections.Counter)
    heightmaps: int = 0
    last_rejection: str = ""

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())


class HeightmapPipeline:
    """Validates colour, depth and camera_info, pairs frames by stamp and computes heightmaps.

    ``camera_pose`` 4x4 camera-optical-frame -> base; ``workspace`` in base (metres);
    ``resolution_m`` per cell; ``tolerance_ns`` the largest colour/depth stamp gap to pair;
    ``min_valid_depth_fraction`` the share of pixels with a depth return (finite, > 0) below
    which a depth frame is refused as blind; ``camera_frame`` the frame id the camera messages must
    carry (``check_frame``; None = not checked).
    """

    def __init__(self, camera_pose: np.ndarray, workspace: Workspace, resolution_m: float,
                 tolerance_ns: int = 0, capacity: int = 8, min_valid_depth_fraction: float = 0.05,
                 depth_scale: float = 1.0, camera_frame: str | None = None):
        pose = np.asarray(camera_pose, dtype=np.float64)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise ValueError(f"camera_pose must be a finite 4x4 transform, got shape {pose.shape}")
        self.camera_pose = pose
        self.workspace = workspace
        self.resolution_m = float(resolution_m)
        workspace.grid_shape(self.resolution_m)
        if not 0.0 <= min_valid_depth_fraction <= 1.0:
            raise ValueError(f"min_valid_depth_fraction must be in [0, 1], got {min_valid_depth_fraction}")
        self.min_valid_depth_fraction = float(min_valid_depth_fraction)
        if not 0.5 < depth_scale < 2.0:
            raise ValueError(f"depth_scale must be near 1 (a calibrated correction), got {depth_scale}")
        self.depth_scale = float(depth_scale)
        self.camera_frame = camera_frame
        self.pairer = StampPairer(tolerance_ns, capacity)
        self.color_info: CameraInfoData | None = None
        self.depth_info: CameraInfoData | None = None
        self.stats = PipelineStats()

    def reject(self, source: str, reason: str, kind: str) -> FrameRejected:
        """Count a refusal and return it (to raise)."""
        self.stats.rejected[source] += 1
        self.stats.rejected_kinds[kind] += 1
        self.stats.last_rejection = f"{source}: {reason}"
        _log.debug("rejected %s (%s): %s", source, kind, reason)
        return FrameRejected(source, reason, kind)

    def reject_unreadable(self, source: str, reason: str, kind: str = "unreadable") -> FrameRejected:
        """Count a message that could not be converted at all (received and rejected)."""
        self.stats.received[source] += 1
        return self.reject(source, reason, kind)

    def check_frame(self, source: str, frame_id: str) -> None:
        """Refuse (count as received and rejected, raise FrameRejected) a message of ``source`` stamped
        in another frame than ``camera_frame``: ``camera_pose`` places that frame only."""
        if self.camera_frame is None:
            return
        reason = frame_mismatch(frame_id, self.camera_frame)
        if reason is not None:
            raise self.reject_unreadable(source, reason, "wrong_frame")

    def set_camera_info(self, source: str, k: np.ndarray, width: int, height: int, d=(),
                        distortion_model: str = "") -> None:
        """Intrinsics for ``source`` 'color_info' or 'depth_info' (aligned depth shares colour's K),
        and camera_info's distortion ``d`` of ``distortion_model``: non-zero, the colour's is removed
        from both colour and aligned depth (realsense2_camera aligns depth to the distorted colour
        image and gives the aligned stream the colour's camera_info)."""
        self.stats.received[source] += 1
        k = np.asarray(k, dtype=np.float64)
        if k.shape != (3, 3) or not np.all(np.isfinite(k)) or k[0, 0] <= 0 or k[1, 1] <= 0:
            raise self.reject(source, f"intrinsics must be a finite 3x3 K with fx, fy > 0, got {k.tolist()}",
                              "bad_camera_info")
        if width <= 0 or height <= 0:
            raise self.reject(source, f"camera_info size {width}x{height} is empty", "bad_camera_info")
        old = self.color_info if source == "color_info" else self.depth_info
        try:
            undistortion = undistortion_for(k, d, distortion_model, int(width), int(height),
                                            old.undistortion if old is not None else None)
        except ValueError as error:
            raise self.reject(source, str(error), "bad_camera_info") from None
        info = CameraInfoData(k, int(width), int(height), undistortion)
        if source == "color_info":
            self.color_info = info
        else:
            self.depth_info = info

    def add_color(self, stamp_ns: int, rgb: np.ndarray) -> HeightmapData | None:
        """HxWx3 uint8 rgb frame; the heightmap it completes with a queued depth frame, if any."""
        self.stats.received["color"] += 1
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise self.reject("color", f"colour must be HxWx3 uint8 rgb, got {rgb.shape} {rgb.dtype}", "bad_array")
        self._check_size("color", rgb.shape[:2])
        return self._process(self.pairer.add_color(int(stamp_ns), rgb))

    def add_depth(self, stamp_ns: int, depth_m: np.ndarray) -> HeightmapData | None:
        """HxW float metres (aligned to colour; 0/NaN = no return); the heightmap it completes."""
        self.stats.received["depth"] += 1
        depth_m = np.asarray(depth_m)
        if depth_m.ndim != 2 or depth_m.dtype.kind != "f":
            raise self.reject("depth", f"depth must be HxW float metres, got {depth_m.shape} {depth_m.dtype}",
                              "bad_array")
        self._check_size("depth", depth_m.shape)
        with np.errstate(invalid="ignore"):
            valid = np.count_nonzero((depth_m > 0) & (depth_m < np.inf))
        fraction = valid / depth_m.size
        if fraction < self.min_valid_depth_fraction:
            raise self.reject("depth", f"only {100 * fraction:.1f}% of depth pixels have a return (0/NaN elsewhere); "
                                       f"need {100 * self.min_valid_depth_fraction:.1f}%", "blind_depth")
        return self._process(self.pairer.add_depth(int(stamp_ns), depth_m))

    def _check_size(self, source: str, shape: tuple[int, int]) -> None:
        if self.color_info is None:
            raise self.reject(source, "no colour camera_info received yet; cannot project", "no_camera_info")
        expected = (self.color_info.height, self.color_info.width)
        if tuple(shape) != expected:
            raise self.reject(source, f"{source} is {shape[1]}x{shape[0]} but the colour camera_info says "
                                      f"{expected[1]}x{expected[0]} (depth must be aligned to colour)",
                              "size_mismatch")
        if source == "depth" and self.depth_info is not None and \
                (self.depth_info.height, self.depth_info.width) != expected:
            raise self.reject(source, f"aligned depth camera_info is {self.depth_info.width}x{self.depth_info.height}, "
                                      f"colour's is {expected[1]}x{expected[0]}", "size_mismatch")

    def _process(self, pair) -> HeightmapData | None:
        if pair is None:
            return None
        try:
            depth = pair.depth if self.depth_scale == 1.0 else pair.depth * np.float32(self.depth_scale)
            color = pair.color
            lens = self.color_info.undistortion
            if lens is not None:
                color, depth = lens.color(color), lens.depth(depth)
            color_hm, height_hm = compute_heightmap(color, depth, self.color_info.k, self.camera_pose,
                                                    self.workspace, self.resolution_m)
        except ValueError as error:
            # e.g. the camera_info changed size between the two frames of the pair
            raise self.reject("pair", str(error), "pair_failed") from error
        self.stats.heightmaps += 1
        return HeightmapData(color=color_hm, height=height_hm, resolution=self.resolution_m,
                             workspace=self.workspace, stamp_ns=pair.stamp_ns)
