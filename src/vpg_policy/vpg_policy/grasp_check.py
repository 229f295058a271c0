"""Whether a top-down parallel-jaw grasp would take one object: the single-object grasp check.

A run counts as complete only when its held grasps reach the object count, so a grasp that lifts
two objects costs the run. From the heightmap (and its colours) alone this module judges, for one
grasp cell and yaw, what the open jaws would sweep: two separate raised parts, two heights joined
by a step, a span that fills the opening, two colours, or something under a finger. For a block
lying on one of another colour it finds the shallower fingertip depth that takes the top one alone.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import cv2
import numpy as np

__all__ = ["JawGeometry", "jaw_patch", "count_regions", "count_colours", "grasp_may_take_two",
           "single_object_depth"]


@dataclasses.dataclass(frozen=True)
class JawGeometry:
    """What a top-down parallel-jaw grasp sweeps: opening, pad width across it, and how far below
    the local top the fingertips go: the cell's gripper_open_width_m, finger_pad_width_m and
    grasp_depth_m (PolicyConfig's jaw_* fields carry them; no defaults here, so no second copy)."""

    opening_m: float
    pad_width_m: float
    depth_m: float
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
    return np.where(inside, np.nan_to_num(height_hm[rows, cols]), 0.0)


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
    down = cells[:-1, :] & cells[1:, :]
    right = cells[:, :-1] & cells[:, 1:]
    if heights is not None and math.isfinite(max_step_m):
        down &= np.abs(heights[1:, :] - heights[:-1, :]) < max_step_m
        right &= np.abs(heights[:, 1:] - heights[:, :-1]) < max_step_m
    # The cells on the even pixels of a lattice twice as fine and each join on the pixel between
    # its two cells: OpenCV's 4-connected labelling of that lattice is the region count, in one C
    # pass (a decision checks dozens of grasps; label propagation in NumPy took a pass per cell).
    rows, cols = cells.shape
    lattice = np.zeros((2 * rows - 1, 2 * cols - 1), np.uint8)
    lattice[::2, ::2] = cells
    lattice[1::2, ::2] = down
    lattice[::2, 1::2] = right
    labels, _ = cv2.connectedComponents(lattice, connectivity=4)
    return int(labels) - 1


@dataclasses.dataclass(frozen=True)
class _Sweep:
    """The heightmap under one grasp's open jaws, sampled once for every check: ``patch`` heights
    (m, 0 off the map) and the ``rows``/``cols`` of the cells between the pads (one row per step
    along the closing direction), and ``fingers``, the heights under the two fingers just outside."""

    rows: np.ndarray
    cols: np.ndarray
    patch: np.ndarray
    fingers: np.ndarray


def _sweep(height_hm: np.ndarray, row: int, col: int, angle_rad: float, resolution_m: float,
           jaw: JawGeometry) -> _Sweep:
    outer = dataclasses.replace(jaw, opening_m=jaw.opening_m + 2.0 * jaw.finger_m)
    rows, cols, inside = _jaw_cells(height_hm.shape, row, col, angle_rad, resolution_m, outer)
    heights = np.where(inside, np.nan_to_num(height_hm[rows, cols]), 0.0)
    reach = max(1, int(round(jaw.finger_m / resolution_m)))
    return _Sweep(rows[reach:-reach], cols[reach:-reach], heights[reach:-reach],
                  np.concatenate((heights[:reach], heights[-reach:])))


def _takes_two(sweep: _Sweep, resolution_m: float, jaw: JawGeometry, local_top_m: float,
               color_hm: Optional[np.ndarray]) -> bool:
    fingertips = max(local_top_m - jaw.depth_m, 0.0)
    # Something under a finger stops the descent (the arm reports it blocked) and may knock
    # objects away.
    if bool((sweep.fingers > fingertips + jaw.contact_m).any()):
        return True
    raised = sweep.patch > fingertips + jaw.contact_m
    along = np.flatnonzero(raised.any(axis=1))
    if along.size and (along[-1] - along[0] + 1) * resolution_m >= jaw.opening_m - jaw.clearance_m:
        return True
    if count_regions(raised, sweep.patch, jaw.step_m) > 1:
        return True
    if color_hm is None or jaw.colour_tolerance <= 0:
        return False
    return count_colours(color_hm[sweep.rows[raised], sweep.cols[raised]], jaw.colour_tolerance,
                         jaw.colour_min_cells) > 1


def grasp_may_take_two(height_hm: np.ndarray, row: int, col: int, angle_rad: float, resolution_m: float,
                       jaw: JawGeometry, local_top_m: float, color_hm: Optional[np.ndarray] = None) -> bool:
    """True when a finger would land on something (within ``finger_m`` outside the opening), the
    area between the open pads holds two or more separate raised parts (apart, or joined only by
    a step of ``step_m`` in height; closing, the pads would squeeze them together and lift both),
    a raised span along the closing line that nearly fills the opening (two touching objects side
    by side read as one part; no single block here is that wide across its graspable side), or,
    given ``color_hm`` (HxWx3 uint8), raised cells of two colours (touching or stacked objects
    whose heights join).

    Raised means above the fingertips (``local_top_m - depth``, never below the table) by
    ``contact_m``.
    """
    sweep = _sweep(height_hm, row, col, angle_rad, resolution_m, jaw)
    return _takes_two(sweep, resolution_m, jaw, local_top_m, color_hm)


def single_object_depth(height_hm: np.ndarray, row: int, col: int, angle_rad: float, resolution_m: float,
                        jaw: JawGeometry, local_top_m: float, color_hm: Optional[np.ndarray] = None
                        ) -> Optional[float]:
    """How deep below ``local_top_m`` the fingertips may go to take one object here, or None.

    ``jaw.depth_m`` when ``grasp_may_take_two`` clears the grasp. Otherwise, given ``color_hm``:
    when raised cells of another colour than the local top's are what joins two objects (a block
    lying on or leaning against another), the depth that keeps the fingertips ``clear_above_m``
    above the highest of them, if that still closes on ``min_depth_m`` of the grasped object and
    then clears every check.
    """
    sweep = _sweep(height_hm, row, col, angle_rad, resolution_m, jaw)
    if not _takes_two(sweep, resolution_m, jaw, local_top_m, color_hm):
        return jaw.depth_m
    if color_hm is None or jaw.colour_tolerance <= 0:
        return None
    patch = sweep.patch
    raised = patch > max(local_top_m - jaw.depth_m, 0.0) + jaw.contact_m
    rgb = color_hm[sweep.rows, sweep.cols].astype(np.float64)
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
    if _takes_two(sweep, resolution_m, dataclasses.replace(jaw, depth_m=depth), local_top_m, color_hm):
        return None
    return depth
