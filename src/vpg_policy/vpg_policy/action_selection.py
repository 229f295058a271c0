"""From the rotated Q maps to one primitive, cell, rotation and base_link tool target.

Greedy: the argmax over both primitives' maps (ties go to the grasp, as the original acts on
``push_q > grasp_q``). Training exploration (the original's): with probability epsilon the
primitive is drawn at random and its own map's argmax is taken. Optional object mask: only cells
at or near objects are eligible (with an empty mask the whole map is, so a clear table still acts).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Iterable, Optional

import numpy as np

from .records import GRASP, PUSH, ActionChoice, ToolTarget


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


@dataclasses.dataclass(frozen=True)
class JawGeometry:
    """What a top-down parallel-jaw grasp sweeps: opening, pad width across it, and how far below
    the local top the fingertips go (the executor's gripper_open_width_m and grasp_depth_m)."""

    opening_m: float = 0.08
    pad_width_m: float = 0.03
    depth_m: float = 0.03
    # Parts more than this above the fingertips are within the pads' reach: pressed between a pad
    # and the grasped block, even a few millimetres come along (random-30 seed 4 lifted a 2.5 cm
    # slab beside a 5 cm block, fingertips at 2 cm).
    contact_m: float = 0.002
    # Neighbouring cells this much apart in height belong to two objects (one block beside or
    # against a taller one, no gap between them); one block's surface, even a cylinder's edge seen
    # from above, steps less than this from cell to cell.
    step_m: float = 0.015
    # A grasp kept shallow over another object stops this far above it.
    clear_above_m: float = 0.005
    # A raised span closer than this to the full opening along the closing line is taken for two
    # objects side by side (touching, so no gap shows) or for one too wide to take this way.
    clearance_m: float = 0.012
    # Raised cells of two chromaticities further apart than this (max over r, g, b of
    # channel / sum; 0 = no colour test) are two objects even where the heights show no gap: each
    # block is one flat colour, and the palette's closest pair differs by about 0.05.
    colour_tolerance: float = 0.03
    # Cells of a colour needed before it counts (mixed edge cells are not an object).
    colour_min_cells: int = 4
    # How far each finger reaches outside the opening (the pad's thickness, RG2-like and the sim's):
    # anything there above the fingertips stops the descent.
    finger_m: float = 0.012
    # A grasp kept shallow to clear a differently coloured object below must still close on at
    # least this much of the grasped one.
    min_depth_m: float = 0.012


def _jaw_cells(shape: tuple[int, int], row: int, col: int, angle_rad: float, resolution_m: float,
               jaw: JawGeometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, inside) of the cells between the open pads, as ``jaw_patch`` lays them out;
    rows and cols are clipped onto the grid, ``inside`` marks the ones that were on it."""
    half = jaw.opening_m / 2.0
    along = np.arange(-half, half + 1e-9, resolution_m) / resolution_m
    across = np.arange(-jaw.pad_width_m / 2.0, jaw.pad_width_m / 2.0 + 1e-9, resolution_m) / resolution_m
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    # Columns index x and rows y, so the closing direction is (+col, +row) = (cos a, sin a).
    cols = np.rint(col + along[:, None] * c - across[None, :] * s).astype(int)
    rows = np.rint(row + along[:, None] * s + across[None, :] * c).astype(int)
    inside = (rows >= 0) & (rows < shape[0]) & (cols >= 0) & (cols < shape[1])
    return np.clip(rows, 0, shape[0] - 1), np.clip(cols, 0, shape[1] - 1), inside


def jaw_patch(height_hm: np.ndarray, row: int, col: int, angle_rad: float, resolution_m: float,
              jaw: JawGeometry) -> np.ndarray:
    """Heights (m) of the area between the open pads: one row per cell step along the closing
    direction (cos a, sin a) from -opening/2 to +opening/2, one column per step across the pad
    width; cells off the heightmap read 0."""
    rows, cols, inside = _jaw_cells(height_hm.shape, row, col, angle_rad, resolution_m, jaw)
    return np.where(inside, np.nan_to_num(height_hm)[rows, cols], 0.0)


def count_colours(rgb: np.ndarray, tolerance: float, min_cells: int) -> int:
    """Distinct colours among ``rgb`` (N x 3 uint8 cells): groups of at least ``min_cells`` cells
    whose chromaticity (channel / sum) is within ``tolerance`` of the group's first cell.

    Chromaticity, not rgb, because a face turned from the light is darker but the same colour;
    cells too dark to have a reliable one (shadowed edges) are left out.
    """
    rgb = np.asarray(rgb, dtype=np.float64).reshape(-1, 3)
    rgb = rgb[rgb.max(axis=1) >= _DARKEST_COLOURED]
    chroma = rgb / rgb.sum(axis=1, keepdims=True)
    colours = 0
    while chroma.shape[0] >= min_cells:
        same = np.abs(chroma - chroma[0]).max(axis=1) <= tolerance
        colours += int(np.count_nonzero(same) >= min_cells)
        chroma = chroma[~same]
    return colours


# Brightest channel (0-255) below which a cell's chromaticity is too noisy to compare.
_DARKEST_COLOURED = 60


def count_regions(cells: np.ndarray, heights: Optional[np.ndarray] = None, max_step_m: float = math.inf) -> int:
    """Number of 4-connected regions of True in a small 2-D bool array; with ``heights`` (same
    shape, m), neighbours join only when their heights differ by less than ``max_step_m``."""
    if not cells.any():
        return 0
    big = cells.size
    labels = np.where(cells, np.arange(big).reshape(cells.shape), big)
    # For each of the four neighbours (up, down, left, right): whether it is joined to the cell.
    padded_cells = np.pad(cells, 1)
    shifts = ((slice(None, -2), slice(1, -1)), (slice(2, None), slice(1, -1)),
              (slice(1, -1), slice(None, -2)), (slice(1, -1), slice(2, None)))
    joined = [padded_cells[s] & cells for s in shifts]
    if heights is not None and math.isfinite(max_step_m):
        padded_heights = np.pad(heights, 1)
        joined = [j & (np.abs(padded_heights[s] - heights) < max_step_m) for j, s in zip(joined, shifts)]
    while True:
        padded = np.pad(labels, 1, constant_values=big)
        neighbours = np.minimum.reduce([np.where(j, padded[s], big) for j, s in zip(joined, shifts)])
        updated = np.where(cells, np.minimum(labels, neighbours), big)
        if np.array_equal(updated, labels):
            return int(np.unique(labels[cells]).size)
        labels = updated


def grasp_may_take_two(height_hm: np.ndarray, row: int, col: int, angle_rad: float, resolution_m: float,
                       jaw: JawGeometry, local_top_m: float, color_hm: Optional[np.ndarray] = None) -> bool:
    """True when a finger would land on something (``_fingers_blocked``), the area between the
    open pads holds two or more separate raised parts (apart, or joined only by a step of
    ``step_m`` in height; closing,
    the pads would squeeze them together and lift both), a raised span along the closing line that
    nearly fills the opening (two touching objects side by side read as one part; no single block
    here is that wide across its graspable side), or, given ``color_hm`` (HxWx3 uint8), raised
    cells of two colours above the fingertips (touching or stacked objects whose heights join).

    Raised means above the fingertips (``local_top_m - depth``, never below the table) by
    ``contact_m``.
    """
    if _fingers_blocked(height_hm, row, col, angle_rad, resolution_m, jaw, max(local_top_m - jaw.depth_m, 0.0)):
        return True
    rows, cols, inside = _jaw_cells(height_hm.shape, row, col, angle_rad, resolution_m, jaw)
    patch = np.where(inside, np.nan_to_num(height_hm)[rows, cols], 0.0)
    raised = patch > max(local_top_m - jaw.depth_m, 0.0) + jaw.contact_m
    along = np.flatnonzero(raised.any(axis=1))
    if along.size and (along[-1] - along[0] + 1) * resolution_m >= jaw.opening_m - jaw.clearance_m:
        return True
    if count_regions(raised, patch, jaw.step_m) > 1:
        return True
    if color_hm is None or jaw.colour_tolerance <= 0:
        return False
    return count_colours(color_hm[rows[raised], cols[raised]], jaw.colour_tolerance, jaw.colour_min_cells) > 1


def _fingers_blocked(height_hm: np.ndarray, row: int, col: int, angle_rad: float, resolution_m: float,
                     jaw: JawGeometry, fingertips_m: float) -> bool:
    """True when something under a finger, just outside the opening, stands above the fingertips:
    the descent would stop on it (the arm reports it blocked) and may knock objects away."""
    outer = dataclasses.replace(jaw, opening_m=jaw.opening_m + 2.0 * jaw.finger_m)
    rows, cols, inside = _jaw_cells(height_hm.shape, row, col, angle_rad, resolution_m, outer)
    patch = np.where(inside, np.nan_to_num(height_hm)[rows, cols], 0.0)
    reach = max(1, int(round(jaw.finger_m / resolution_m)))
    under_fingers = np.concatenate((patch[:reach], patch[-reach:]))
    return bool((under_fingers > fingertips_m + jaw.contact_m).any())


def single_object_depth(height_hm: np.ndarray, row: int, col: int, angle_rad: float, resolution_m: float,
                        jaw: JawGeometry, local_top_m: float, color_hm: Optional[np.ndarray] = None
                        ) -> Optional[float]:
    """How deep below ``local_top_m`` the fingertips may go to take one object here, or None.

    ``jaw.depth_m`` when ``grasp_may_take_two`` clears the grasp. Otherwise, given ``color_hm``:
    when raised cells of another colour than the local top's are what joins two objects (a block
    lying on or leaning against another), the depth that keeps the fingertips ``clear_above_m`` above
    the highest of them, if that still closes on ``min_depth_m`` of the grasped object and then
    clears every check.
    """
    if not grasp_may_take_two(height_hm, row, col, angle_rad, resolution_m, jaw, local_top_m, color_hm):
        return jaw.depth_m
    if color_hm is None or jaw.colour_tolerance <= 0:
        return None
    rows, cols, inside = _jaw_cells(height_hm.shape, row, col, angle_rad, resolution_m, jaw)
    patch = np.where(inside, np.nan_to_num(height_hm)[rows, cols], 0.0)
    raised = patch > max(local_top_m - jaw.depth_m, 0.0) + jaw.contact_m
    rgb = color_hm[rows, cols].astype(np.float64)
    bright = rgb.max(axis=-1) >= _DARKEST_COLOURED
    chroma = rgb / np.maximum(rgb.sum(axis=-1, keepdims=True), 1.0)
    # The grasped object is the one at the local top: the highest coloured raised cell.
    own_cells = raised & bright
    if not own_cells.any():
        return None
    own = chroma[np.unravel_index(int(np.argmax(np.where(own_cells, patch, -np.inf))), patch.shape)]
    foreign = own_cells & (np.abs(chroma - own).max(axis=-1) > jaw.colour_tolerance)
    if np.count_nonzero(foreign) < jaw.colour_min_cells:
        return None
    depth = local_top_m - float(patch[foreign].max()) - jaw.clear_above_m
    if depth < jaw.min_depth_m:
        return None
    shallow = dataclasses.replace(jaw, depth_m=depth)
    if grasp_may_take_two(height_hm, row, col, angle_rad, resolution_m, shallow, local_top_m, color_hm):
        return None
    return depth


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
    clear an object below. When none of them does, the best grasp stands. The choice's ``grasp_depth_m`` is then set (0 = the
    executor's own depth).
    Raises ValueError when no allowed primitive has a map.
    """
    allowed = set(allowed) or {PUSH, GRASP}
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
        if p == GRASP and single_object_jaw is not None:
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
        primitive = PUSH if decision[PUSH] > decision[GRASP] else GRASP
    rotation, row, col, value = best[primitive]
    num_rotations = q_maps[primitive].shape[0]
    target = tool_target(row, col, rotation, num_rotations, height_hm, workspace, resolution_m)
    whole = {p: float(np.max(q_maps[p])) for p in q_maps}
    return ActionChoice(primitive=primitive, row=row, col=col, rotation=rotation, angle_rad=target.angle_rad,
                        target=target, q_value=value, explored=explored,
                        best_push_q=whole.get(PUSH, float("nan")), best_grasp_q=whole.get(GRASP, float("nan")),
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
