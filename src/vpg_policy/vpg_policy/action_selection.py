"""From the rotated Q maps to one primitive, cell, rotation and base_link tool target.

Greedy: the argmax over both primitives' maps (ties go to the grasp, as the original acts on
``push_q > grasp_q``). Training exploration (the original's): with probability epsilon the
primitive is drawn at random and its own map's argmax is taken. Optional object mask: only cells
at or near objects are eligible (with an empty mask the whole map is, so a clear table still acts).
"""
from __future__ import annotations

import math
from typing import Iterable, Optional

import numpy as np

from vpg_perception.task import Primitive

from .grasp_check import JawGeometry, single_object_depth
from .records import ActionChoice, ToolTarget


def tool_quaternion(angle_rad: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of ``R = Rz(angle) @ Rx(pi)`` (top-down tool, tool x at ``angle``)."""
    return (math.cos(angle_rad / 2.0), math.sin(angle_rad / 2.0), 0.0, 0.0)


def rotation_angle(rotation: int, num_rotations: int) -> float:
    """Rotation index -> yaw about base +z, rad, in [0, 2 pi): ``rotation * 2 pi / num_rotations``."""
    return rotation * 2.0 * math.pi / num_rotations


def tool_target(row: int, col: int, rotation: int, num_rotations: int, height_hm: np.ndarray,
                workspace, resolution_m: float) -> ToolTarget:
    """Tool target in base_link for heightmap cell (row, col) at ``rotation``.

    x, y: the cell centre (``workspace.pixel_to_xy``); z: the heightmap there + ``z_min`` (the grasp
    centre or push start height on the surface; the executor adds its own approach offsets).
    ``workspace`` is a ``vpg_perception.cell_config.Workspace``.
    """
    x, y = workspace.pixel_to_xy(row, col, resolution_m)
    z = float(np.nan_to_num(height_hm[row, col])) + workspace.z_min
    angle = rotation_angle(rotation, num_rotations)
    return ToolTarget(x_m=float(x), y_m=float(y), z_m=z, angle_rad=angle, quaternion_xyzw=tool_quaternion(angle))


def object_mask(height_hm: np.ndarray, height_threshold_m: float, dilation_px: int) -> np.ndarray:
    """Cells within ``dilation_px`` (square) of a cell higher than ``height_threshold_m``; HxW bool."""
    mask = np.nan_to_num(height_hm) > height_threshold_m
    if dilation_px <= 0 or not mask.any():
        return mask
    # Separable running maximum through cumulative sums: O(HW) without scipy.
    out = mask
    for axis in (0, 1):
        padded = np.pad(out.astype(np.int32), [(dilation_px + 1, dilation_px) if a == axis else (0, 0)
                                                for a in range(2)])
        csum = np.cumsum(padded, axis=axis)
        hi = np.take(csum, np.arange(2 * dilation_px + 1, csum.shape[axis]), axis=axis)
        lo = np.take(csum, np.arange(0, csum.shape[axis] - 2 * dilation_px - 1), axis=axis)
        out = (hi - lo) > 0
    return out


def top_layer_mask(height_hm: np.ndarray, layer_m: float) -> np.ndarray:
    """Cells at most ``layer_m`` below the highest cell of ``height_hm``; HxW bool (all when flat)."""
    heights = np.nan_to_num(height_hm)
    return heights >= float(heights.max()) - layer_m


def _masked_argmax(q: np.ndarray, mask: Optional[np.ndarray]) -> tuple[int, int, int, float]:
    """(rotation, row, col, value) of the largest entry of ``[R, H, W]`` ``q`` inside ``mask``."""
    if mask is not None:
        q = np.where(mask[None], q, -np.inf)
    flat = int(np.argmax(q))
    r, i, j = np.unravel_index(flat, q.shape)
    return int(r), int(i), int(j), float(q[r, i, j])


def _single_object_grasp(q: np.ndarray, mask: Optional[np.ndarray], height_hm: np.ndarray, resolution_m: float,
                         jaw: JawGeometry, candidates: int, color_hm: Optional[np.ndarray]
                         ) -> Optional[tuple[int, int, int, float, float]]:
    """(rotation, row, col, value, fingertip depth) of the best grasp (inside ``mask``) that takes
    one object (``single_object_depth``), searched in value order among the ``candidates`` best,
    then 8 and 64 times as many; None when none of those does.

    The best values cluster on one spot (neighbouring cells and rotations): when the spot holds two
    objects every one of the first few dozen fails, and a wider search finds the next object.
    """
    if mask is not None:
        q = np.where(mask[None], q, -np.inf)
    flat = q.reshape(-1)
    radius = max(1, int(round(0.01 / resolution_m)))  # the executor's 1 cm local top
    checked = 0
    for stage in (candidates, candidates * 8, candidates * 64):
        k = min(stage, flat.size)
        order = np.argpartition(-flat, k - 1)[:k]
        order = order[np.argsort(-flat[order], kind="stable")]
        for index in order[checked:]:
            if not np.isfinite(flat[index]):
                return None
            r, i, j = (int(v) for v in np.unravel_index(int(index), q.shape))
            top = float(np.nan_to_num(height_hm[max(i - radius, 0):i + radius + 1,
                                                max(j - radius, 0):j + radius + 1]).max())
            depth = single_object_depth(height_hm, i, j, rotation_angle(r, q.shape[0]), resolution_m, jaw, top,
                                        color_hm)
            if depth is not None:
                return r, i, j, float(flat[index]), depth
        checked = k
        if k == flat.size:
            break
    return None


def select_action(q_maps: dict[int, np.ndarray], height_hm: np.ndarray, workspace, resolution_m: float,
                  allowed: Iterable[int] = (), explore_probability: float = 0.0,
                  rng: Optional[np.random.Generator] = None, mask: Optional[np.ndarray] = None,
                  primitive_masks: Optional[dict[int, np.ndarray]] = None,
                  single_object_jaw: Optional[JawGeometry] = None, grasp_candidates: int = 64,
                  color_hm: Optional[np.ndarray] = None) -> ActionChoice:
    """Choose a primitive on ``q_maps`` ({PUSH/GRASP: ``[R, H, W]`` float}).

    ``allowed``: primitives the caller permits (empty = all that have maps). ``explore_probability``:
    chance of a random primitive (0 = greedy). ``mask``: HxW bool of eligible cells, or None.
    ``primitive_masks``: {primitive: HxW bool} narrowing ``mask`` for that primitive only (ignored
    where the two leave no cell). ``single_object_jaw``: take the best grasp that takes one
    object (``single_object_depth``) among the ``grasp_candidates`` best, then 8 and 64 times as
    many; with ``color_hm``, HxWx3 uint8, colours count too, and a grasp may be made shallower to
    clear an object below (the choice's ``grasp_depth_m``; 0 = the executor's own depth). When
    none of them does, the best grasp stands.
    Raises ValueError when no allowed primitive has a map.
    """
    allowed = set(allowed) or set(Primitive)
    available = sorted(p for p in q_maps if p in allowed)
    if not available:
        raise ValueError(f"none of the allowed primitives {sorted(allowed)} has a Q map "
                         f"(this policy has {sorted(q_maps)})")
    if mask is not None and not mask.any():
        mask = None
    best = {p: _masked_argmax(q_maps[p], mask) for p in available}
    # Push or grasp is decided on the networks' best values inside ``mask``; the per-primitive masks
    # and the single-object check only move that primitive to another cell. (Measured: deciding on
    # the narrowed, lower grasp value chose pushes the net rates badly, and a 30-object run failed
    # on 11 pushes in a row that changed nothing.)
    decision = {p: value for p, (_, _, _, value) in best.items()}
    depth = {p: 0.0 for p in best}
    for p in best:
        narrowed = mask
        extra = (primitive_masks or {}).get(p)
        if extra is not None:
            combined = extra if mask is None else (extra & mask)
            if combined.any():
                narrowed = combined
        if p == Primitive.GRASP and single_object_jaw is not None:
            single = _single_object_grasp(q_maps[p], narrowed, height_hm, resolution_m, single_object_jaw,
                                          grasp_candidates, color_hm)
            if single is not None:
                best[p] = single[:4]
                # Only a shallower grasp is asked for; otherwise the executor keeps its own depth.
                depth[p] = single[4] if single[4] < single_object_jaw.depth_m else 0.0
            else:
                best[p] = _masked_argmax(q_maps[p], narrowed)
        elif narrowed is not mask:
            best[p] = _masked_argmax(q_maps[p], narrowed)
    explored = False
    if len(available) > 1 and explore_probability > 0.0:
        rng = rng if rng is not None else np.random.default_rng()
        explored = bool(rng.uniform() < explore_probability)
    if explored:
        primitive = available[int(rng.integers(len(available)))]
    elif len(available) == 1:
        primitive = available[0]
    else:
        primitive = Primitive.PUSH if decision[Primitive.PUSH] > decision[Primitive.GRASP] else Primitive.GRASP
    rotation, row, col, value = best[primitive]
    num_rotations = q_maps[primitive].shape[0]
    target = tool_target(row, col, rotation, num_rotations, height_hm, workspace, resolution_m)
    whole = {p: float(np.max(q_maps[p])) for p in q_maps}
    return ActionChoice(primitive=primitive, row=row, col=col, rotation=rotation, angle_rad=target.angle_rad,
                        target=target, q_value=value, explored=explored,
                        best_push_q=whole.get(Primitive.PUSH, float("nan")), best_grasp_q=whole.get(Primitive.GRASP, float("nan")),
                        used_mask=mask is not None, grasp_depth_m=depth[primitive])


def q_map_heat_image(q: np.ndarray) -> np.ndarray:
    """``[R, H, W]`` Q maps -> HxWx3 uint8 heat map (blue low .. red high) of the best rotation."""
    best = int(np.argmax(q.reshape(q.shape[0], -1).max(axis=1)))
    m = q[best]
    lo, hi = float(np.min(m)), float(np.max(m))
    t = (m - lo) / (hi - lo) if hi > lo else np.zeros_like(m)
    # A simple jet-like ramp: no colormap library needed at the node edge.
    r = np.clip(1.5 - np.abs(4.0 * t - 3.0), 0, 1)
    g = np.clip(1.5 - np.abs(4.0 * t - 2.0), 0, 1)
    b = np.clip(1.5 - np.abs(4.0 * t - 1.0), 0, 1)
    return (np.stack([r, g, b], -1) * 255).astype(np.uint8)
