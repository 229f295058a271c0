"""Synthetic tabletop RGB-D frames for tests and benchmarks: a table (z = 0) with yawed boxes on
it, ray-cast exactly from a pinhole camera (any pose), with RealSense-like depth noise, millimetre
quantisation and dropouts. Pure NumPy; base metres throughout."""
from __future__ import annotations

import dataclasses

import numpy as np

from .cell_config import CameraModel, Workspace


@dataclasses.dataclass(frozen=True)
class Box:
    """An upright box resting on the table: centre (x, y) metres, size (sx, sy, sz) metres, yaw rad."""

    x: float
    y: float
    sx: float
    sy: float
    sz: float
    yaw: float
    rgb: tuple[int, int, int]


@dataclasses.dataclass
class SyntheticFrame:
    """``color`` HxWx3 uint8; ``depth_m`` HxW float32 metres (0 = dropout); ``depth_mm`` uint16."""

    color: np.ndarray
    depth_m: np.ndarray
    depth_mm: np.ndarray
    boxes: list[Box]


def random_boxes(workspace: Workspace, count: int, rng: np.random.Generator) -> list[Box]:
    """``count`` boxes 2-6 cm a side, 2-8 cm tall, anywhere in the workspace (they may overlap)."""
    boxes = []
    for _ in range(count):
        rgb = tuple(int(v) for v in rng.integers(40, 256, 3))
        boxes.append(Box(float(rng.uniform(workspace.x_min + 0.03, workspace.x_max - 0.03)),
                         float(rng.uniform(workspace.y_min + 0.03, workspace.y_max - 0.03)),
                         float(rng.uniform(0.02, 0.06)), float(rng.uniform(0.02, 0.06)),
                         float(rng.uniform(0.02, 0.08)), float(rng.uniform(-np.pi, np.pi)), rgb))
    return boxes


def render(camera: CameraModel, boxes: list[Box], rng: np.random.Generator | None = None,
           noise_m: float = 0.0005, dropout: float = 0.01, table_rgb: tuple[int, int, int] = (150, 150, 140)
           ) -> SyntheticFrame:
    """Ray-cast the table plane z = 0 and ``boxes`` from ``camera``; depth along the optical axis."""
    rng = rng if rng is not None else np.random.default_rng(0)
    height, width = camera.height, camera.width
    k, pose = camera.intrinsics, camera.pose_matrix
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    ray_cam = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], axis=-1)
    # Base-frame point at depth d: origin + d * ray (ray per unit optical depth).
    ray = ray_cam @ pose[:3, :3].T
    origin = pose[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(ray[..., 2] < 0, -origin[2] / ray[..., 2], np.inf)
    color = np.empty((height, width, 3), dtype=np.uint8)
    color[:] = table_rgb
    for box in boxes:
        c, s = np.cos(box.yaw), np.sin(box.yaw)
        # Ray in the box frame (yaw about z, box bottom on the table).
        o = np.array([c * (origin[0] - box.x) + s * (origin[1] - box.y),
                      -s * (origin[0] - box.x) + c * (origin[1] - box.y), origin[2]])
        r = np.stack([c * ray[..., 0] + s * ray[..., 1], -s * ray[..., 0] + c * ray[..., 1], ray[..., 2]], axis=-1)
        lo = np.array([-box.sx / 2, -box.sy / 2, 0.0])
        hi = np.array([box.sx / 2, box.sy / 2, box.sz])
        with np.errstate(divide="ignore", invalid="ignore"):
            t0 = (lo - o) / r
            t1 = (hi - o) / r
        near = np.nanmax(np.minimum(t0, t1), axis=-1)
        far = np.nanmin(np.maximum(t0, t1), axis=-1)
        hit = (near <= far) & (near > 0) & (near < depth)
        depth[hit] = near[hit]
        shade = np.clip(np.array(box.rgb) * (0.85 + 0.15 * rng.random((int(hit.sum()), 1))), 0, 255)
        color[hit] = shade.astype(np.uint8)
    depth = depth + rng.normal(0.0, noise_m, depth.shape) if noise_m > 0 else depth
    depth[~np.isfinite(depth) | (depth <= 0)] = 0.0
    depth_mm = np.clip(np.round(depth * 1000.0), 0, 65535).astype(np.uint16)
    if dropout > 0:
        depth_mm[rng.random(depth_mm.shape) < dropout] = 0
    color = np.clip(color.astype(np.int16) + rng.integers(-6, 7, color.shape), 0, 255).astype(np.uint8)
    depth_m = depth_mm.astype(np.float32) * np.float32(0.001)
    return SyntheticFrame(color=color, depth_m=depth_m, depth_mm=depth_mm, boxes=list(boxes))
