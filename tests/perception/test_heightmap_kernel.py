"""The compiled per-pixel loop (_heightmap_kernel) against the NumPy version: bit-identical
heightmaps on every path it takes, and its own checks of the buffers it is handed."""
import numpy as np
import pytest

from vpg_perception import heightmap
from vpg_perception.cell_config import CameraModel
from vpg_perception.heightmap import HeightmapProjector
from vpg_perception.synthetic_scene import random_boxes, render
from test_heightmap import CELL, LIMITS, RES, _quat_wxyz, _rx, _rz, random_camera


def test_the_kernel_is_built():
    # scripts/setup.sh (and colcon) build it; without it every frame takes the slower NumPy path.
    assert heightmap.kernel_available(), "vpg_perception._heightmap_kernel is not built: run make setup"


def yawed_camera():
    """The sim camera turned 90 degrees about the vertical: still axis-aligned and looking down,
    but grid columns now follow image rows (the kernel's other fast-path layout)."""
    cam = CELL.camera
    w, x, y, z = _quat_wxyz(_rz(np.pi / 2) @ _rx(np.pi))
    return CameraModel(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height, (*cam.pose_matrix[:3, 3], x, y, z, w))


def cameras():
    rng = np.random.default_rng(7)
    return {"sim": CELL.camera, "yawed": yawed_camera(), "tilted": random_camera(rng), "tilted_x": random_camera(rng, "x")}


def with_bad_returns(depth, rng):
    """Depth with dropouts (0), NaN, inf and negative returns sprinkled in."""
    depth = depth.copy()
    for value in (0.0, np.nan, np.inf, -0.5):
        depth.reshape(-1)[rng.choice(depth.size, depth.size // 50, replace=False)] = value
    return depth


def both(camera, color, depth, limits=LIMITS, resolution=RES):
    args = (camera.intrinsics, camera.pose_matrix, limits, resolution, depth.shape)
    compiled = HeightmapProjector(*args)
    assert compiled._kernel is not None
    return compiled.project(color, depth), HeightmapProjector(*args, use_kernel=False).project(color, depth)


def assert_identical(compiled, numpy_version):
    assert np.array_equal(compiled[0], numpy_version[0]), "colours differ"
    # Bit for bit, except that a clipped height may be -0.0 on one side and 0.0 on the other.
    assert np.array_equal(compiled[1], numpy_version[1]), "heights differ"
    assert np.array_equal(compiled[1].view(np.uint32) & 0x7FFFFFFF, numpy_version[1].view(np.uint32) & 0x7FFFFFFF)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("name", ["sim", "yawed", "tilted", "tilted_x"])
def test_same_heightmap_as_numpy(name, dtype):
    camera = cameras()[name]
    rng = np.random.default_rng(len(name) * 10 + np.dtype(dtype).itemsize)
    for _ in range(3):
        frame = render(camera, random_boxes(CELL.workspace, 20, rng), rng, dropout=0.02)
        depth = with_bad_returns(frame.depth_m.astype(dtype), rng)
        compiled, numpy_version = both(camera, frame.color, depth)
        assert_identical(compiled, numpy_version)
        assert np.count_nonzero(compiled[1] > 0.015) > 50  # the boxes are there


def test_same_heightmap_on_other_grids_and_ties():
    rng = np.random.default_rng(3)
    camera = CELL.camera
    # mm-quantised flat tops seen straight down: many points of a cell share its top depth.
    frame = render(camera, random_boxes(CELL.workspace, 25, rng), rng)
    for resolution in (0.0015, 0.002, 0.0037):
        for limits in (LIMITS, [[-0.7, -0.31], [-0.2, 0.2], [0.005, 0.1]]):
            assert_identical(*both(camera, frame.color, frame.depth_m, limits, resolution))


def test_strided_inputs_and_empty_frames():
    frame = render(CELL.camera, random_boxes(CELL.workspace, 10, np.random.default_rng(4)), np.random.default_rng(5))
    wide_depth = np.zeros((480, 1280), np.float32)
    wide_depth[:, ::2] = frame.depth_m
    wide_color = np.zeros((480, 1280, 3), np.uint8)
    wide_color[:, ::2] = frame.color
    strided = both(CELL.camera, wide_color[:, ::2], wide_depth[:, ::2])
    assert_identical(*strided)
    assert_identical(strided[0], both(CELL.camera, frame.color, frame.depth_m)[0])
    for empty in (np.zeros((480, 640), np.float32), np.full((480, 640), np.nan)):
        compiled, numpy_version = both(CELL.camera, frame.color, empty)
        assert_identical(compiled, numpy_version)
        assert not compiled[0].any() and not compiled[1].any()


def test_kernel_rejects_buffers_that_do_not_fit():
    projector = HeightmapProjector(CELL.camera.intrinsics, CELL.camera.pose_matrix, LIMITS, RES, (480, 640))
    depth = np.zeros((480, 640), np.float32)
    color = np.zeros((480, 640, 3), np.uint8)
    color_hm, height_hm = np.empty((224, 224, 3), np.uint8), np.empty((224, 224), np.float32)

    def call(**change):
        args = dict(depth=depth, lo=projector._lo32, hi=projector._hi32, rgb=color, height=480, width=640,
                    col=heightmap._strided(projector._col_a), n_rows=224, height_out=height_hm)
        args.update(change)
        col_a, col_sv, col_su = args["col"]
        heightmap._heightmap_kernel.project(
            args["depth"], args["lo"], args["hi"], args["rgb"], False, args["height"], args["width"],
            col_a, col_sv, col_su, 0.0, projector._row_a, 1, 0, 0.0, projector._z_a, 0, 0, 0.0,
            args["n_rows"], 224, heightmap._heightmap_kernel.NEAREST, -1.0, 0.7, 0.0,
            projector._kernel_top, projector._kernel_winner, color_hm, args["height_out"])

    call()  # the real sizes pass
    with pytest.raises(ValueError, match="sizes"):
        call(depth=depth[:240].copy())
    with pytest.raises(ValueError, match="sizes"):
        call(height=960)
    with pytest.raises(ValueError, match="sizes"):
        call(n_rows=448)
    with pytest.raises(ValueError, match="sizes"):
        call(height_out=np.empty((224, 112), np.float32))
    with pytest.raises(ValueError, match="strides"):
        call(col=(projector._col_a, 0, 2))
    with pytest.raises(ValueError, match="contiguous"):  # a strided view is refused, not misread
        call(depth=np.zeros((480, 1280), np.float32)[:, ::2])
