"""The single-object grasp check's colour test: touching and stacked blocks of two colours, whose
heights join, count as two objects; a grasp over a stack is kept shallow enough to take the top
block alone, and the executor honours that depth but never goes deeper than its own."""
import numpy as np

from vpg_executor import primitives
from vpg_perception.cell_config import load_cell_config
from vpg_policy.action_selection import select_action
from vpg_policy.grasp_check import JawGeometry, count_colours, grasp_may_take_two, single_object_depth
from vpg_perception.task import Primitive

PUSH, GRASP = Primitive.PUSH, Primitive.GRASP

CELL = load_cell_config()
WS, RES = CELL.workspace, CELL.heightmap_resolution
R = 16
BLUE, CYAN, TABLE = (78, 121, 167), (118, 183, 178), (128, 128, 128)
JAW = JawGeometry(opening_m=0.08, pad_width_m=0.03, depth_m=0.03)


def scene():
    return np.zeros((224, 224), np.float32), np.full((224, 224, 3), TABLE, np.uint8)


def test_count_colours_groups_by_chromaticity_not_brightness():
    lit = np.array([BLUE] * 10, np.uint8)
    shaded = (lit * 0.6).astype(np.uint8)  # a face turned from the light: same colour
    assert count_colours(np.concatenate([lit, shaded]), 0.03, 4) == 1
    assert count_colours(np.concatenate([lit, np.array([CYAN] * 10, np.uint8)]), 0.03, 4) == 2
    # A few mixed cells and dark (shadowed edge) cells are not another object.
    odd = np.array([CYAN] * 3 + [(20, 30, 10)] * 20, np.uint8)
    assert count_colours(np.concatenate([lit, odd]), 0.03, 4) == 1
    assert count_colours(np.zeros((0, 3), np.uint8), 0.03, 4) == 0


def test_touching_blocks_of_two_colours_are_two_objects():
    height, color = scene()
    # Two 5 cm blocks, 2.4 cm wide along x each, touching: 4.8 cm, well inside the 8 cm opening,
    # with no gap in height, so the heights alone read one object.
    height[100:125, 90:102] = 0.05
    height[100:125, 102:114] = 0.05
    color[100:125, 90:102] = BLUE
    color[100:125, 102:114] = CYAN
    assert not grasp_may_take_two(height, 112, 102, 0.0, RES, JAW, 0.05)
    assert grasp_may_take_two(height, 112, 102, 0.0, RES, JAW, 0.05, color)
    # Side by side, no object below: no shallower grasp helps.
    assert single_object_depth(height, 112, 102, 0.0, RES, JAW, 0.05, color) is None
    # Along y on the blue one's centre line only blue lies between the pads.
    assert single_object_depth(height, 112, 93, np.pi / 2, RES, JAW, 0.05, color) == JAW.depth_m
    # One colour: the colour test adds nothing.
    color[100:125, 102:114] = BLUE
    assert not grasp_may_take_two(height, 112, 102, 0.0, RES, JAW, 0.05, color)


def test_a_block_on_a_plank_is_grasped_above_the_plank():
    height, color = scene()
    height[90:135, 80:130] = 0.025  # a 2.5 cm plank, 9 x 10 cm
    color[90:135, 80:130] = BLUE
    height[105:120, 98:110] = 0.05  # a 2.4 x 3 cm block of 2.5 cm lying on it
    color[105:120, 98:110] = CYAN
    # 3 cm below the block's top the fingertips would squeeze the plank too.
    assert grasp_may_take_two(height, 112, 104, 0.0, RES, JAW, 0.05, color)
    depth = single_object_depth(height, 112, 104, 0.0, RES, JAW, 0.05, color)
    assert depth is not None and abs(depth - (0.05 - 0.025 - JAW.clear_above_m)) < 1e-6
    # A block too thin to close on above the plank is refused rather than taken with it.
    height[105:120, 98:110] = 0.034
    assert single_object_depth(height, 112, 104, 0.0, RES, JAW, 0.034, color) is None

    maps = {GRASP: np.full((R, 224, 224), -1.0, np.float32)}
    maps[GRASP][0, 112, 104] = 0.9
    height[105:120, 98:110] = 0.05
    choice = select_action(maps, height, WS, RES, single_object_jaw=JAW, color_hm=color)
    assert (choice.row, choice.col) == (112, 104)
    assert abs(choice.grasp_depth_m - depth) < 1e-6
    # The plain check keeps the executor's own depth (0).
    plain = select_action(maps, height, WS, RES, single_object_jaw=JAW)
    assert plain.grasp_depth_m == 0.0


def test_executor_takes_only_a_shallower_depth():
    assert primitives.grasp_depth(0.02, 0.03) == 0.02
    assert primitives.grasp_depth(0.0, 0.03) == 0.03  # not set
    assert primitives.grasp_depth(0.05, 0.03) == 0.03  # never deeper than configured
    assert primitives.grasp_depth(-0.01, 0.03) == 0.03


def test_a_grasp_whose_finger_would_land_on_a_neighbour_is_skipped():
    height, color = scene()
    height[100:125, 95:120] = 0.05  # a 5 cm block, 5 cm along x: fits the 8 cm opening
    color[100:125, 95:120] = BLUE
    assert not grasp_may_take_two(height, 112, 107, 0.0, RES, JAW, 0.05, color)
    # A neighbour 1 cm beyond the open pad, out of the opening but under the 12 mm thick finger.
    height[100:125, 132:140] = 0.05
    color[100:125, 132:140] = CYAN
    assert grasp_may_take_two(height, 112, 107, 0.0, RES, JAW, 0.05, color)
    # Lower than the fingertips it is no obstacle: they stop 3 cm below the top, at 2 cm.
    height[100:125, 132:140] = 0.015
    assert not grasp_may_take_two(height, 112, 107, 0.0, RES, JAW, 0.05, color)


def test_the_search_widens_past_a_cluster_of_grasps_that_would_take_two():
    height, color = scene()
    height[100:125, 90:102] = 0.05  # two touching blocks of two colours
    height[100:125, 102:114] = 0.05
    color[100:125, 90:102] = BLUE
    color[100:125, 102:114] = CYAN
    height[30:55, 30:42] = 0.05  # a lone block, rated far lower
    color[30:55, 30:42] = BLUE
    maps = {GRASP: np.full((R, 224, 224), -1.0, np.float32)}
    # 200 best values (> the first 64 candidates) all on the touching pair, along x.
    maps[GRASP][0, 106:116, 97:107] = np.linspace(0.9, 0.5, 100, dtype=np.float32).reshape(10, 10)
    maps[GRASP][8, 106:116, 97:107] = np.linspace(0.49, 0.3, 100, dtype=np.float32).reshape(10, 10)
    maps[GRASP][4, 42, 36] = 0.1
    choice = select_action(maps, height, WS, RES, single_object_jaw=JAW, color_hm=color)
    assert (choice.row, choice.col, choice.rotation) == (42, 36, 4)


def test_a_low_block_against_a_tall_one_of_the_same_colour_is_a_second_object():
    height, color = scene()
    height[100:125, 90:102] = 0.05  # 5 cm block
    height[100:125, 102:116] = 0.025  # a 2.5 cm slab against it, same colour, no gap
    color[100:125, 90:116] = BLUE
    # Fingertips 3 cm below the top, at 2 cm: the slab stands 5 mm above them, and is lifted too.
    assert grasp_may_take_two(height, 112, 100, 0.0, RES, JAW, 0.05, color)
    # A surface that slopes (a prism's face, 4 mm per cell) is one object.
    ramp = np.zeros_like(height)
    ramp[100:125, 90:110] = np.linspace(0.05, 0.012, 20, dtype=np.float32)[None, :]
    assert not grasp_may_take_two(ramp, 112, 96, 0.0, RES, JAW, 0.05, color)
