"""Which objects of a packed scene a grasp can start on: the finger cells are the policy check's own
(grasp_check.jaw_patch), and on the heightmap of a shipped 3x3 cube grid only the corner cubes
leave room for both pads, while loose blocks beside a pack leave room all round."""
import dataclasses

import numpy as np
import pytest

from vpg_bringup.packed_analysis import NUM_ROTATIONS, analyse_request, finger_cells, policy_jaw
from vpg_policy.grasp_check import jaw_patch
from vpg_policy.rotation import rotation_angles


def test_finger_cells_are_the_cells_the_policy_check_reads():
    jaw = policy_jaw()
    shape, resolution = (224, 224), 0.002
    rows_of, cols_of = finger_cells(shape, resolution, jaw)
    assert rows_of.shape[:2] == (NUM_ROTATIONS, shape[0]) and cols_of.shape[:2] == (NUM_ROTATIONS, shape[1])
    heights = np.random.default_rng(0).uniform(0.0, 0.1, shape)
    outer = dataclasses.replace(jaw, opening_m=jaw.opening_m + 2 * jaw.finger_m)
    reach = int(round(jaw.finger_m / resolution))
    cells = [(0, 0), (223, 223), (0, 223), (5, 200), (112, 112), (37, 81)] + \
        [tuple(rc) for rc in np.random.default_rng(1).integers(0, 224, size=(40, 2))]
    for k, angle in enumerate(rotation_angles(NUM_ROTATIONS)):
        for row, col in cells:
            patch = jaw_patch(heights, int(row), int(col), angle, resolution, outer)
            expected = np.concatenate((patch[:reach], patch[-reach:])).ravel()
            r, c = rows_of[k][row], cols_of[k][col]
            got = np.where((r >= 0) & (c >= 0), heights[np.maximum(r, 0), np.maximum(c, 0)], 0.0)
            np.testing.assert_array_equal(got, expected, err_msg=f"rotation {k}, cell {row, col}")


@pytest.fixture(scope="module")
def cell():
    from vpg_bringup.inprocess.cell import InProcessCell
    with InProcessCell(restart_clock=True) as c:
        yield c


def test_in_a_3x3_cube_grid_only_the_corner_cubes_can_start_a_grasp(cell):
    objects = analyse_request(cell, "packed-cube_grid-00.txt", 0)
    assert len(objects) == 9 and all(o.cells > 500 for o in objects)
    # Laid out row by row: 0, 2, 6 and 8 are the corners; the others have a neighbour 0.5-1 mm away
    # on every side a grasp could close across, or on both sides of every diagonal.
    assert {o.name for o in objects if o.can_start} == {"object_0", "object_2", "object_6", "object_8"}
    for o in objects:
        assert o.can_start == o.single  # a corner grasp that starts takes one cube
        assert o.startable < 0.05 * o.tried  # only diagonal grasps at the corner


def test_loose_blocks_beside_a_pack_can_start_grasps_all_round(cell):
    objects = {o.name: o for o in analyse_request(cell, "packed-pack_with_clutter-00.txt", 0)}
    loose = [objects["object_3"], objects["object_4"]]  # the cylinder and the cube set apart
    assert [o.mesh for o in loose] == ["8.obj", "4.obj"]
    assert all(o.single and o.startable > 0.4 * o.tried for o in loose)
    assert not objects["object_1"].can_start  # the middle of three planks side by side
