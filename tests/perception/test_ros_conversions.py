"""Image / CameraInfo / Heightmap message conversions (no node, no DDS)."""
import array

import numpy as np
import pytest

pytest.importorskip("rclpy")
from sensor_msgs.msg import CameraInfo, Image  # noqa: E402
from std_msgs.msg import Header  # noqa: E402

from vpg_perception.cell_config import Workspace, load_cell_config  # noqa: E402
from vpg_perception.ros_conversions import (camera_info_to_k, depth_image_to_m, heightmap_to_msg,  # noqa: E402
                                            image_to_numpy, msg_to_heightmap, numpy_to_image)

CELL = load_cell_config()
RNG = np.random.default_rng(0)


@pytest.mark.parametrize("encoding,array_", [
    ("rgb8", RNG.integers(0, 256, (4, 5, 3), dtype=np.uint8)),
    ("16UC1", RNG.integers(0, 65536, (3, 7), dtype=np.uint16)),
    ("32FC1", RNG.random((6, 2), dtype=np.float32)),
    ("mono8", RNG.integers(0, 256, (2, 3), dtype=np.uint8)),
])
def test_round_trip(encoding, array_):
    header = Header(frame_id="camera_color_optical_frame")
    msg = numpy_to_image(array_, encoding, header)
    assert (msg.height, msg.width, msg.encoding, msg.header.frame_id) == (array_.shape[0], array_.shape[1], encoding,
                                                                          "camera_color_optical_frame")
    assert np.array_equal(image_to_numpy(msg), array_)


def padded(array_, encoding, pad, big_endian):
    """An Image with ``pad`` junk bytes after every row, in the given byte order."""
    wire = array_.astype(array_.dtype.newbyteorder(">" if big_endian else "<"))
    rows = wire.reshape(array_.shape[0], -1).view(np.uint8)
    rows = np.concatenate([rows, np.full((rows.shape[0], pad), 0xAB, np.uint8)], axis=1)
    msg = Image(height=array_.shape[0], width=array_.shape[1], encoding=encoding, is_bigendian=big_endian,
                step=rows.shape[1])
    msg.data = array.array("B", rows.tobytes())
    return msg


@pytest.mark.parametrize("big_endian", [False, True])
@pytest.mark.parametrize("pad", [0, 6])
def test_step_and_byte_order_are_honoured(big_endian, pad):
    depth = RNG.integers(0, 65536, (5, 9), dtype=np.uint16)
    assert np.array_equal(image_to_numpy(padded(depth, "16UC1", pad, big_endian)), depth)
    metres = RNG.random((5, 9)).astype(np.float32)
    assert np.array_equal(image_to_numpy(padded(metres, "32FC1", pad, big_endian)), metres)
    rgb = RNG.integers(0, 256, (5, 9, 3), dtype=np.uint8)
    assert np.array_equal(image_to_numpy(padded(rgb, "rgb8", pad, big_endian)), rgb)


def test_depth_encodings_give_the_same_metres():
    mm = RNG.integers(0, 3000, (4, 4), dtype=np.uint16)
    from_mm = depth_image_to_m(numpy_to_image(mm, "16UC1"))
    from_m = depth_image_to_m(numpy_to_image(mm.astype(np.float32) * np.float32(0.001), "32FC1"))
    assert from_mm.dtype == np.float32 and np.array_equal(from_mm, from_m)
    with pytest.raises(ValueError, match="not 16UC1"):
        depth_image_to_m(numpy_to_image(RNG.integers(0, 255, (2, 2, 3), dtype=np.uint8), "rgb8"))


@pytest.mark.parametrize("change,reason", [
    (dict(encoding="yuv422"), "unsupported image encoding"),
    (dict(height=0), "empty or implausible"),
    (dict(width=100000), "empty or implausible"),
    (dict(step=3), "shorter than one"),
    (dict(data=array.array("B", b"\x00" * 10)), "data holds 10 B"),
    (dict(data=array.array("B")), "data holds 0 B"),
])
def test_malformed_images_raise_value_error_with_reason(change, reason):
    msg = numpy_to_image(np.zeros((4, 4, 3), np.uint8), "rgb8")
    for key, value in change.items():
        setattr(msg, key, value)
    with pytest.raises(ValueError, match=reason):
        image_to_numpy(msg)


def test_numpy_to_image_checks_dtype_and_shape():
    with pytest.raises(ValueError, match="uint16"):
        numpy_to_image(np.zeros((2, 2), np.float32), "16UC1")
    with pytest.raises(ValueError, match="HxWx3"):
        numpy_to_image(np.zeros((2, 2), np.uint8), "rgb8")
    with pytest.raises(ValueError, match="unsupported"):
        numpy_to_image(np.zeros((2, 2), np.uint8), "jpeg")


def test_camera_info_to_k():
    info = CameraInfo(width=640, height=480, k=CELL.camera.intrinsics.reshape(-1).tolist())
    assert np.array_equal(camera_info_to_k(info), CELL.camera.intrinsics)
    for k, reason in (([0.0] * 9, "positive focal"), ([np.nan] + [1.0] * 8, "non-finite"),
                      ([600, 0, 320, 0, 600, 240, 0, 0, 0], "last row")):
        with pytest.raises(ValueError, match=reason):
            camera_info_to_k(CameraInfo(width=640, height=480, k=k))
    with pytest.raises(ValueError, match="empty"):
        camera_info_to_k(CameraInfo(width=0, height=480, k=CELL.camera.intrinsics.reshape(-1).tolist()))


def test_heightmap_message_round_trip():
    color = RNG.integers(0, 256, (224, 224, 3), dtype=np.uint8)
    height = RNG.random((224, 224)).astype(np.float32) * 0.1
    header = Header(frame_id="base_link")
    header.stamp.sec, header.stamp.nanosec = 12, 345
    msg = heightmap_to_msg(color, height, 0.002, CELL.workspace, header)
    assert msg.header.frame_id == "base_link" and msg.color.encoding == "rgb8" and msg.height.encoding == "32FC1"
    data = msg_to_heightmap(msg)
    assert np.array_equal(data.color, color) and np.array_equal(data.height, height)
    assert data.resolution == 0.002 and data.workspace == CELL.workspace and data.stamp_ns == 12_000_000_345
    data.height[0, 0] = 1.0  # a writable copy
    assert np.array_equal(heightmap_to_msg(color, height, 0.002, CELL.workspace.as_limits(), header).workspace,
                          msg.workspace)


def test_malformed_heightmap_messages_are_refused():
    header = Header(frame_id="base_link")
    msg = heightmap_to_msg(np.zeros((224, 224, 3), np.uint8), np.zeros((224, 224), np.float32), 0.002,
                           CELL.workspace, header)
    msg.resolution = 0.004
    with pytest.raises(ValueError, match="gives"):
        msg_to_heightmap(msg)
    msg.resolution = 0.002
    msg.workspace = Workspace(-0.7, -0.3, -0.2, 0.2, 0, 0.4).as_flat()
    with pytest.raises(ValueError, match="gives"):
        msg_to_heightmap(msg)
    with pytest.raises(ValueError, match="differ in size"):
        heightmap_to_msg(np.zeros((10, 10, 3), np.uint8), np.zeros((11, 10), np.float32), 0.002, CELL.workspace, header)
