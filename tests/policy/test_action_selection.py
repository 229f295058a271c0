"""Q peak -> primitive, cell, rotation, base_link tool pose and angle; the rotation convention
end to end (the network sees the jaws' closing direction as image +column); the object mask."""
import vpg_policy  # noqa: F401  first: it sets passive OpenMP waits before torch loads (5x on a shared CPU)
import math

import numpy as np
import pytest
import torch

from vpg_perception.cell_config import load_cell_config, pose_to_matrix
from vpg_policy.action_selection import object_mask, q_map_heat_image, select_action, top_layer_mask
from vpg_policy.grasp_check import JawGeometry, grasp_may_take_two
from vpg_policy.config import PolicyConfig
from vpg_policy.networks import build_network, heightmap_tensor
from vpg_perception.task import Primitive
from vpg_policy.rotation import padded_size, rotate_input, rotation_angles, unrotate_maps

PUSH, GRASP = Primitive.PUSH, Primitive.GRASP

CELL = load_cell_config()
WS, RES = CELL.workspace, CELL.heightmap_resolution
R = 16


@pytest.mark.parametrize("primitive", [PUSH, GRASP])
@pytest.mark.parametrize("rotation", range(R))
def test_q_peak_becomes_tool_pose(primitive, rotation):
    rng = np.random.default_rng(rotation)
    row, col = (int(v) for v in rng.integers(0, 224, size=2))
    height = np.zeros((224, 224), np.float32)
    height[row, col] = 0.037
    maps = {p: rng.uniform(-1, 0, size=(R, 224, 224)).astype(np.float32) for p in (PUSH, GRASP)}
    maps[primitive][rotation, row, col] = 2.0
    choice = select_action(maps, height, WS, RES)
    assert (choice.primitive, choice.row, choice.col, choice.rotation) == (primitive, row, col, rotation)
    assert choice.q_value == 2.0 and not choice.explored
    angle = rotation * 2 * math.pi / R
    assert math.isclose(choice.angle_rad, angle) and math.isclose(choice.target.angle_rad, angle)
    # row <-> y, col <-> x, cell centres; z = heightmap height above z_min.
    assert math.isclose(choice.target.x_m, WS.x_min + (col + 0.5) * RES)
    assert math.isclose(choice.target.y_m, WS.y_min + (row + 0.5) * RES)
    assert math.isclose(choice.target.z_m, 0.037 + WS.z_min, abs_tol=1e-6)
    rot = pose_to_matrix([0, 0, 0, *choice.target.quaternion_xyzw])[:3, :3]
    expected = np.array([[math.cos(angle), -math.sin(angle), 0], [math.sin(angle), math.cos(angle), 0], [0, 0, 1]]) \
        @ np.diag([1.0, -1.0, -1.0])
    np.testing.assert_allclose(rot, expected, atol=1e-9)
    np.testing.assert_allclose(rot[:, 0], [math.cos(angle), math.sin(angle), 0], atol=1e-9)  # jaws / push dir


def test_rotated_input_puts_the_angle_direction_on_image_plus_column():
    """A dot at base offset d * (cos a, sin a) from the centre lands at +d columns in rotation a."""
    size = padded_size(224)
    for rotation, angle in enumerate(rotation_angles(R)):
        image = torch.zeros(1, 1, size, size)
        centre, d = size / 2 - 0.5, 60
        x, y = centre + d * math.cos(angle), centre + d * math.sin(angle)  # col <-> x, row <-> y
        image[0, 0, int(round(y)) - 2:int(round(y)) + 3, int(round(x)) - 2:int(round(x)) + 3] = 1.0
        rotated = rotate_input(image, [angle])[0, 0]
        r, c = np.unravel_index(int(torch.argmax(rotated)), rotated.shape)
        assert abs(r - centre) <= 2.5 and abs(c - (centre + d)) <= 2.5, (rotation, r, c)


def test_unrotate_inverts_rotate_in_the_heightmap_area():
    size = padded_size(224)
    yy, xx = torch.meshgrid(torch.arange(size) - 130.0, torch.arange(size) - 170.0, indexing="ij")
    image = torch.exp(-(xx ** 2 + yy ** 2) / (2 * 30.0 ** 2))[None, None]  # smooth: small resampling error
    angles = rotation_angles(R)
    back = unrotate_maps(rotate_input(image, angles), angles)
    inner = slice(48, 48 + 224)
    assert float((back[:, 0, inner, inner] - image[0, 0, inner, inner]).abs().max()) < 0.02


def test_network_maps_follow_a_rotated_scene():
    """Turning the scene by +90 deg about z must move Q map r to map r + 4, turned the same way:
    proves the maps are aligned with the heightmap and the angle sign is the base frame's."""
    torch.manual_seed(0)
    net = build_network(PolicyConfig()).eval()
    rng = np.random.default_rng(0)
    color = rng.integers(0, 255, size=(224, 224, 3), dtype=np.uint8)
    height = rng.uniform(0, 0.05, size=(224, 224)).astype(np.float32)
    # (x, y) -> (-y, x) about the centre, i.e. new[i, j] = old[n-1-j, i]: np.rot90(k=-1).
    turned_color, turned_height = np.ascontiguousarray(np.rot90(color, -1)), np.ascontiguousarray(np.rot90(height, -1))
    with torch.no_grad():
        a = net(heightmap_tensor(color, height, torch.device("cpu")))
        b = net(heightmap_tensor(turned_color, turned_height, torch.device("cpu")))
    for p in (PUSH, GRASP):
        expected = torch.rot90(a[p], -1, dims=(1, 2)).roll(4, dims=0)
        scale = float(a[p].abs().max())
        assert float((b[p] - expected).abs().max()) < 1e-3 * scale + 1e-5
        wrong_sign = torch.rot90(a[p], -1, dims=(1, 2)).roll(-4, dims=0)
        assert float((b[p] - wrong_sign).abs().max()) > 10 * float((b[p] - expected).abs().max())


def test_exploration_picks_random_primitive_and_allowed_filter():
    maps = {PUSH: np.zeros((R, 224, 224), np.float32), GRASP: np.ones((R, 224, 224), np.float32)}
    height = np.zeros((224, 224), np.float32)
    rng = np.random.default_rng(0)
    picks = [select_action(maps, height, WS, RES, explore_probability=0.5, rng=rng) for _ in range(400)]
    explored = [c for c in picks if c.explored]
    assert 150 < len(explored) < 250
    assert 0.35 < np.mean([c.primitive == PUSH for c in explored]) < 0.65
    assert all(c.primitive == GRASP for c in picks if not c.explored)
    assert select_action(maps, height, WS, RES, allowed=[PUSH]).primitive == PUSH
    with pytest.raises(ValueError, match="allowed"):
        select_action({GRASP: maps[GRASP]}, height, WS, RES, allowed=[PUSH])


def test_object_mask_dilation_and_masked_choice():
    height = np.zeros((224, 224), np.float32)
    height[50:60, 100:105] = 0.03
    mask = object_mask(height, 0.01, 5)
    brute = np.zeros_like(mask)
    for i, j in zip(*np.nonzero(height > 0.01)):
        brute[max(i - 5, 0):i + 6, max(j - 5, 0):j + 6] = True
    np.testing.assert_array_equal(mask, brute)
    maps = {GRASP: np.zeros((R, 224, 224), np.float32)}
    maps[GRASP][3, 200, 10] = 5.0   # the best cell is on empty table
    maps[GRASP][7, 55, 102] = 1.0
    choice = select_action(maps, height, WS, RES, mask=mask)
    assert (choice.row, choice.col, choice.rotation, choice.used_mask) == (55, 102, 7, True)
    empty = select_action(maps, height, WS, RES, mask=np.zeros_like(mask))
    assert (empty.row, empty.col) == (200, 10) and not empty.used_mask


def test_heat_image_is_rgb8_of_best_rotation():
    q = np.zeros((R, 224, 224), np.float32)
    q[5, 10, 20] = 1.0
    image = q_map_heat_image(q)
    assert image.shape == (224, 224, 3) and image.dtype == np.uint8
    assert image[10, 20, 0] > 100 and image[10, 20, 2] == 0 and image[0, 0, 2] > 100 and image[0, 0, 0] == 0


def test_grasp_top_layer_mask_sends_grasps_to_the_pile_top_and_leaves_pushes_free():
    height = np.zeros((224, 224), np.float32)
    height[50:60, 50:60] = 0.05  # a block on the table
    height[52:56, 52:56] = 0.075  # a flat block lying on it
    height[150:160, 150:160] = 0.05  # a lone block elsewhere
    top = top_layer_mask(height, 0.015)
    assert top[53, 53] and not top[58, 58] and not top[155, 155] and not top[0, 0]
    assert top_layer_mask(np.zeros((4, 4)), 0.015).all()  # a clear table: everything eligible
    maps = {p: np.full((R, 224, 224), -1.0, np.float32) for p in (PUSH, GRASP)}
    maps[GRASP][3, 155, 155] = 0.9  # the best grasp is the lone block ...
    maps[GRASP][5, 53, 53] = 0.4  # ... the pile top is worse
    maps[PUSH][0, 58, 58] = 0.6  # and the best push lies outside the top layer
    free = select_action(maps, height, WS, RES)
    assert (free.primitive, free.row, free.col) == (GRASP, 155, 155)
    # Grasp beats push on the networks' best values (0.9 > 0.6); the layer only moves the grasp.
    layered = select_action(maps, height, WS, RES, primitive_masks={GRASP: top})
    assert (layered.primitive, layered.row, layered.col, layered.rotation) == (GRASP, 53, 53, 5)
    maps[PUSH][0, 58, 58] = 1.2  # a push the net rates above every grasp is taken, layer or not
    pushed = select_action(maps, height, WS, RES, primitive_masks={GRASP: top})
    assert (pushed.primitive, pushed.row, pushed.col) == (PUSH, 58, 58)
    pushes_barred = select_action(maps, height, WS, RES, allowed=[GRASP], primitive_masks={GRASP: top})
    assert (pushes_barred.row, pushes_barred.col, pushes_barred.rotation) == (53, 53, 5)
    # A top layer outside the general mask leaves that mask alone rather than no cell at all.
    elsewhere = np.zeros((224, 224), bool)
    elsewhere[150:160, 150:160] = True
    kept = select_action(maps, height, WS, RES, allowed=[GRASP], mask=elsewhere, primitive_masks={GRASP: top})
    assert (kept.row, kept.col) == (155, 155)


def test_single_object_check_skips_grasps_that_would_squeeze_two_blocks():
    height = np.zeros((224, 224), np.float32)
    height[100:125, 90:102] = 0.05  # two 5 cm blocks, 24 mm wide along x, 8 mm apart
    height[100:125, 106:118] = 0.05
    height[30:55, 30:42] = 0.05  # a lone block
    jaw = JawGeometry(opening_m=0.08, pad_width_m=0.03, depth_m=0.03)
    # Jaws closing along x (angle 0) at the gap: both blocks lie inside the 8 cm opening.
    assert grasp_may_take_two(height, 112, 104, 0.0, RES, jaw, 0.05)
    # Closing along y at the same place: only one pad line crosses both, yet the pads' 3 cm width
    # still reaches both blocks, so this is two as well; on one block's centre line it is one.
    assert grasp_may_take_two(height, 112, 104, math.pi / 2, RES, jaw, 0.05)
    assert not grasp_may_take_two(height, 112, 93, math.pi / 2, RES, jaw, 0.05)
    assert not grasp_may_take_two(height, 42, 36, 0.0, RES, jaw, 0.05)
    assert not grasp_may_take_two(np.zeros_like(height), 42, 36, 0.0, RES, jaw, 0.0)  # nothing to squeeze
    # Two blocks that touch show no gap, but together they nearly fill the 8 cm opening.
    touching = np.zeros_like(height)
    touching[100:125, 80:118] = 0.05  # 7.6 cm along x
    assert grasp_may_take_two(touching, 112, 99, 0.0, RES, jaw, 0.05)
    assert not grasp_may_take_two(touching, 112, 99, math.pi / 2, RES, jaw, 0.05)  # across: 5 cm
    maps = {GRASP: np.full((R, 224, 224), -1.0, np.float32)}
    maps[GRASP][0, 112, 104] = 0.9  # the best grasp takes both blocks
    maps[GRASP][4, 112, 93] = 0.5  # the next one takes one of them, along y
    assert (select_action(maps, height, WS, RES).row, select_action(maps, height, WS, RES).col) == (112, 104)
    checked = select_action(maps, height, WS, RES, single_object_jaw=jaw)
    assert (checked.row, checked.col, checked.rotation, checked.q_value) == (112, 93, 4, 0.5)
    # When every candidate would take two, the best grasp stands (the policy still acts).
    only_bad = {GRASP: np.full((R, 224, 224), -np.inf, np.float32)}
    only_bad[GRASP][0, 112, 104] = 0.9
    assert (select_action(only_bad, height, WS, RES, single_object_jaw=jaw).col) == 104


def test_single_object_check_moves_the_grasp_but_does_not_hand_the_choice_to_a_push():
    height = np.zeros((224, 224), np.float32)
    height[100:125, 90:102] = 0.05
    height[100:125, 106:118] = 0.05
    jaw = JawGeometry(opening_m=0.08, pad_width_m=0.03, depth_m=0.03)
    maps = {p: np.full((R, 224, 224), -1.0, np.float32) for p in (PUSH, GRASP)}
    maps[GRASP][0, 112, 104] = 0.9  # best grasp: both blocks
    maps[GRASP][4, 112, 93] = 0.3  # checked grasp
    maps[PUSH][2, 60, 60] = 0.6  # a push better than the checked grasp, worse than the best grasp
    choice = select_action(maps, height, WS, RES, single_object_jaw=jaw)
    assert (choice.primitive, choice.row, choice.col, choice.rotation) == (GRASP, 112, 93, 4)
