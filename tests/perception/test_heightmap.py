"""compute_heightmap: the grid conventions of docs/design.md and equality with the reference port."""
import numpy as np
import pytest

from vpg_perception.cell_config import CameraModel, Workspace, load_cell_config
from vpg_perception.heightmap import HeightmapProjector, compute_heightmap, depth_mm_to_m
from vpg_perception.heightmap_reference import get_heightmap
from vpg_perception.synthetic_scene import random_boxes, render

CELL = load_cell_config()
K, POSE = CELL.camera.intrinsics, CELL.camera.pose_matrix
LIMITS, RES = CELL.workspace.as_limits(), CELL.heightmap_resolution


def pixel_of(point):
    """Pixel (u, v) and optical depth of a base_link point for the sim camera."""
    cam = np.linalg.inv(POSE) @ np.append(point, 1.0)
    return K[0, 0] * cam[0] / cam[2] + K[0, 2], K[1, 1] * cam[1] / cam[2] + K[1, 2], cam[2]


def single_point_frame(point, rgb=(10, 200, 30)):
    """A frame whose only depth return is the pixel nearest to ``point``; returns the frame and
    the base_link point that pixel actually sees."""
    u, v, d = pixel_of(point)
    u, v = int(round(u)), int(round(v))
    assert 0 <= u < 640 and 0 <= v < 480, "point outside the image"
    depth = np.zeros((480, 640), np.float32)
    depth[v, u] = d
    color = np.zeros((480, 640, 3), np.uint8)
    color[v, u] = rgb
    seen = POSE @ np.array([(u - K[0, 2]) * d / K[0, 0], (v - K[1, 2]) * d / K[1, 1], d, 1.0])
    return color, depth, seen[:3]


def test_output_shapes_and_types():
    color, depth, _ = single_point_frame([-0.5, 0.0, 0.05])
    color_hm, height_hm = compute_heightmap(color, depth, K, POSE, LIMITS, RES)
    assert color_hm.shape == (224, 224, 3) and color_hm.dtype == np.uint8
    assert height_hm.shape == (224, 224) and height_hm.dtype == np.float32


@pytest.mark.parametrize("point", [[-0.70, -0.20, 0.03], [-0.30, 0.21, 0.10], [-0.5, 0.0, 0.0], [-0.61, 0.05, 0.2]])
def test_point_lands_in_row_for_y_and_column_for_x(point):
    color, depth, seen = single_point_frame(point)
    color_hm, height_hm = compute_heightmap(color, depth, K, POSE, LIMITS, RES)
    row, col = CELL.workspace.xy_to_pixel(seen[0], seen[1], RES)
    assert row == int(np.floor((seen[1] - LIMITS[1, 0]) / RES))
    assert col == int(np.floor((seen[0] - LIMITS[0, 0]) / RES))
    assert np.count_nonzero(height_hm) == (1 if seen[2] > LIMITS[2, 0] else 0)
    assert height_hm[row, col] == pytest.approx(seen[2] - LIMITS[2, 0], abs=1e-6)
    assert tuple(color_hm[row, col]) == (10, 200, 30)
    assert np.count_nonzero(color_hm.any(axis=2)) == 1


def test_row_zero_is_y_min_and_column_zero_is_x_min():
    lo_color, lo_depth, _ = single_point_frame([-0.721, -0.221, 0.05], rgb=(9, 9, 9))
    hi_color, hi_depth, _ = single_point_frame([-0.279, 0.221, 0.05], rgb=(1, 2, 3))
    mask = hi_depth > 0
    lo_depth[mask], lo_color[mask] = hi_depth[mask], hi_color[mask]
    color_hm, height_hm = compute_heightmap(lo_color, lo_depth, K, POSE, LIMITS, RES)
    (low_row, low_col), (high_row, high_col) = np.argwhere(height_hm > 0)
    assert low_row <= 2 and low_col <= 2 and tuple(color_hm[low_row, low_col]) == (9, 9, 9)
    assert high_row >= 221 and high_col >= 221 and tuple(color_hm[high_row, high_col]) == (1, 2, 3)


def test_heights_are_above_z_min_and_below_floor_clips_to_zero():
    ws = Workspace(-0.724, -0.276, -0.224, 0.224, 0.02, 0.4)
    for z, expected in ((0.05, 0.03), (0.0, 0.0)):
        color, depth, seen = single_point_frame([-0.5, 0.05, z])
        color_hm, height_hm = compute_heightmap(color, depth, K, POSE, ws, RES)
        row, col = ws.xy_to_pixel(seen[0], seen[1], RES)
        assert height_hm[row, col] == pytest.approx(expected, abs=1e-6)
        # A point below the floor is still seen: it sets the colour, at height 0.
        assert tuple(color_hm[row, col]) == (10, 200, 30)


def test_unseen_cells_are_zero_and_points_outside_are_dropped():
    color = np.full((480, 640, 3), 255, np.uint8)
    depth = np.zeros((480, 640), np.float32)
    color_hm, height_hm = compute_heightmap(color, depth, K, POSE, LIMITS, RES)
    assert not color_hm.any() and not height_hm.any()
    # Above z_max (0.4 m) and outside the x/y box: dropped.
    for point in ([-0.5, 0.0, 0.45], [-0.76, 0.0, 0.05], [-0.5, 0.25, 0.05]):
        c, d, _ = single_point_frame(point)
        color_hm, height_hm = compute_heightmap(c, d, K, POSE, LIMITS, RES)
        assert not color_hm.any() and not height_hm.any(), point


def test_nan_inf_negative_depth_are_no_return():
    frame = render(CELL.camera, [], np.random.default_rng(1), noise_m=0.0, dropout=0.0)
    depth = frame.depth_m.copy()
    depth[:, ::2] = np.nan
    depth[::3] = np.inf
    depth[1::5] = -0.5
    expected = depth.copy()
    bad = ~np.isfinite(expected) | (expected < 0)
    expected[bad] = 0
    ours = compute_heightmap(frame.color, depth, K, POSE, LIMITS, RES)
    clean = compute_heightmap(frame.color, expected, K, POSE, LIMITS, RES)
    assert np.array_equal(ours[0], clean[0]) and np.array_equal(ours[1], clean[1])


def base_point(u, v, d):
    return (POSE @ np.array([(u - K[0, 2]) * d / K[0, 0], (v - K[1, 2]) * d / K[1, 1], d, 1.0]))[:3]


def test_highest_point_of_a_cell_wins_with_its_colour():
    # Two neighbouring pixels that share a 2 mm cell: one on the table, one 1 cm higher; the
    # higher one wins whether it comes first or second in the image.
    v = 200
    for first_depth, second_depth in ((0.70, 0.69), (0.69, 0.70)):
        for u in range(330, 400):
            a, b = base_point(u, v, first_depth), base_point(u + 1, v, second_depth)
            cell = CELL.workspace.xy_to_pixel(a[0], a[1], RES)
            if cell == CELL.workspace.xy_to_pixel(b[0], b[1], RES):
                break
        high = a if first_depth < second_depth else b
        depth = np.zeros((480, 640), np.float32)
        color = np.zeros((480, 640, 3), np.uint8)
        depth[v, u], color[v, u] = first_depth, (255, 0, 0) if first_depth > second_depth else (0, 0, 255)
        depth[v, u + 1], color[v, u + 1] = second_depth, (255, 0, 0) if second_depth > first_depth else (0, 0, 255)
        color_hm, height_hm = compute_heightmap(color, depth, K, POSE, LIMITS, RES)
        assert np.count_nonzero(color_hm.any(axis=2)) == 1
        assert tuple(color_hm[cell]) == (0, 0, 255)
        assert height_hm[cell] == pytest.approx(float(high[2]) - LIMITS[2, 0], abs=1e-6)


def test_16uc1_and_32fc1_give_the_same_heightmap():
    frame = render(CELL.camera, random_boxes(CELL.workspace, 10, np.random.default_rng(2)), np.random.default_rng(3))
    from_mm = compute_heightmap(frame.color, depth_mm_to_m(frame.depth_mm), K, POSE, LIMITS, RES)
    metres_32fc1 = frame.depth_mm.astype(np.float32) * np.float32(0.001)
    from_m = compute_heightmap(frame.color, metres_32fc1, K, POSE, LIMITS, RES)
    assert np.array_equal(from_mm[0], from_m[0]) and np.array_equal(from_mm[1], from_m[1])
    assert np.count_nonzero(from_mm[1] > 0.015) > 100  # the boxes are there


def random_camera(rng, tilt_axes="xy"):
    """A tilted camera 0.5-0.9 m above the workspace with random intrinsics and size; tilted about
    x and y (general), or about x only (then pixels of one image row share their height factor up
    to rounding, and mm-quantised depths make rounding-level ties)."""
    width, height = int(rng.integers(160, 640)), int(rng.integers(120, 480))
    f = float(rng.uniform(200, 700))
    tilt_x, tilt_y, yaw = rng.uniform(-0.35, 0.35, 3)
    tilt_y = tilt_y if "y" in tilt_axes else 0.0
    rot = _rz(yaw) @ _ry(tilt_y) @ _rx(np.pi + tilt_x)  # optical z down, then tilted and turned
    w, x, y, z = _quat_wxyz(rot)
    pose = (float(rng.uniform(-0.6, -0.4)), float(rng.uniform(-0.1, 0.1)), float(rng.uniform(0.5, 0.9)), x, y, z, w)
    return CameraModel(f, f * float(rng.uniform(0.95, 1.05)), width / 2 + float(rng.uniform(-10, 10)),
                       height / 2 + float(rng.uniform(-10, 10)), width, height, pose)


def _rx(a):
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def _ry(a):
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def _rz(a):
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def _quat_wxyz(rot):
    w = np.sqrt(max(0.0, 1 + rot[0, 0] + rot[1, 1] + rot[2, 2])) / 2
    x = np.sqrt(max(0.0, 1 + rot[0, 0] - rot[1, 1] - rot[2, 2])) / 2
    y = np.sqrt(max(0.0, 1 - rot[0, 0] + rot[1, 1] - rot[2, 2])) / 2
    z = np.sqrt(max(0.0, 1 - rot[0, 0] - rot[1, 1] + rot[2, 2])) / 2
    x = np.copysign(x, rot[2, 1] - rot[1, 2])
    y = np.copysign(y, rot[0, 2] - rot[2, 0])
    z = np.copysign(z, rot[1, 0] - rot[0, 1])
    return w, x, y, z


def rounding_ties(color, depth, camera, workspace, resolution, cells):
    """For each (row, col): the colours of the points within 1e-12 m of the cell's highest point
    (the reference's arithmetic), i.e. the colours either implementation may rightly pick."""
    from vpg_perception.heightmap_reference import get_pointcloud
    points, colours = get_pointcloud(color, np.asarray(depth, np.float64), camera.intrinsics)
    pose = camera.pose_matrix
    points = (pose[:3, :3] @ points.T).T + pose[:3, 3]
    limits = workspace.as_limits()
    col = np.floor((points[:, 0] - limits[0, 0]) / resolution)
    row = np.floor((points[:, 1] - limits[1, 0]) / resolution)
    valid = (depth.reshape(-1) > 0) & (points[:, 2] < limits[2, 1])
    ties = {}
    for r, c in cells:
        inside = np.flatnonzero(valid & (row == r) & (col == c))
        top = points[inside, 2].max()
        ties[(r, c)] = {tuple(colours[i]) for i in inside if points[i, 2] >= top - 1e-12}
    return ties


@pytest.mark.parametrize("seed", range(8))
def test_matches_reference_port_on_random_scenes(seed):
    rng = np.random.default_rng(100 + seed)
    camera = CELL.camera if seed < 2 else random_camera(rng, "x" if seed == 7 else "xy")
    resolution = RES if seed % 2 == 0 else float(rng.uniform(0.0015, 0.004))
    workspace = CELL.workspace if seed < 4 else Workspace(-0.7, -0.3 + float(rng.uniform(0, 0.01)), -0.2,
                                                         0.2, float(rng.uniform(-0.01, 0.02)), 0.1)
    frame = render(camera, random_boxes(CELL.workspace, int(rng.integers(0, 25)), rng), rng,
                   dropout=float(rng.uniform(0, 0.1)))
    depth = frame.depth_m if seed % 3 else frame.depth_m.astype(np.float64) + rng.normal(0, 1e-4, frame.depth_m.shape)
    ours = compute_heightmap(frame.color, depth, camera.intrinsics, camera.pose_matrix, workspace, resolution)
    theirs = get_heightmap(frame.color, depth, camera.intrinsics, camera.pose_matrix, workspace.as_limits(), resolution)
    assert ours[1].shape == theirs[1].shape == workspace.grid_shape(resolution)
    np.testing.assert_allclose(ours[1], theirs[1], rtol=0, atol=1e-9)
    assert np.count_nonzero(ours[0].any(axis=2)) > 0.2 * ours[1].size  # most cells seen
    differ = np.argwhere((ours[0] != theirs[0]).any(axis=2))
    if seed != 7:
        assert differ.size == 0, f"{len(differ)} cells differ in colour"
    # Where rounding makes the top of a cell a tie, each may pick any of the tied points.
    assert len(differ) < 0.05 * ours[1].size
    for (r, c), tied in rounding_ties(frame.color, depth, camera, workspace, resolution, differ[:200]).items():
        assert len(tied) >= 2 and tuple(ours[0][r, c]) in tied and tuple(theirs[0][r, c]) in tied


def test_projector_is_reused_and_rejects_bad_input():
    projector = HeightmapProjector(K, POSE, LIMITS, RES, (480, 640))
    color = np.zeros((480, 640, 3), np.uint8)
    with pytest.raises(ValueError, match="640x3 uint8|480x640x3"):
        projector.project(color[:, :320], np.zeros((480, 320), np.float32))
    with pytest.raises(ValueError, match="float metres"):
        projector.project(color, np.zeros((480, 640), np.uint16))
    with pytest.raises(ValueError, match="3x3"):
        compute_heightmap(color, np.zeros((480, 640)), np.eye(4), POSE, LIMITS, RES)
    with pytest.raises(ValueError, match="positive"):
        compute_heightmap(color, np.zeros((480, 640)), K, POSE, LIMITS, 0.0)
    with pytest.raises(ValueError, match="increasing"):
        compute_heightmap(color, np.zeros((480, 640)), K, POSE, [[0, -1], [0, 1], [0, 1]], RES)
