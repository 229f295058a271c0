"""A tiny synthetic grasping scene for learning tests: one block on an empty table."""
import numpy as np

from vpg_policy.records import GRASP, Transition

SIZE = 224
BLOCK_PX = 20
BLOCK_HEIGHT_M = 0.04
TABLE_RGB = (90, 90, 100)
BLOCK_RGB = (200, 60, 40)


def empty_scene():
    color = np.empty((SIZE, SIZE, 3), np.uint8)
    color[:] = TABLE_RGB
    return color, np.zeros((SIZE, SIZE), np.float32)


def block_scene(rng, margin=40):
    """Colour, height and the block's (row, col) centre."""
    color, height = empty_scene()
    r, c = (int(v) for v in rng.integers(margin, SIZE - margin, size=2))
    half = BLOCK_PX // 2
    color[r - half:r + half, c - half:c + half] = BLOCK_RGB
    height[r - half:r + half, c - half:c + half] = BLOCK_HEIGHT_M
    return color, height, (r, c)


def grasp_succeeds(centre, row, col, tolerance_px=BLOCK_PX // 2 - 2):
    return abs(row - centre[0]) <= tolerance_px and abs(col - centre[1]) <= tolerance_px


def grasp_transition(color, height, centre, choice):
    success = grasp_succeeds(centre, choice.row, choice.col)
    next_color, next_height = empty_scene() if success else (color, height)
    return Transition(color, height, GRASP, choice.row, choice.col, choice.rotation, 1.0 if success else 0.0,
                      success, success, next_color, next_height), success
