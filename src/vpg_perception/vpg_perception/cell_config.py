"""The one cell geometry (workspace, heightmap grid, camera, jaws) shared by every package.

It is read from the ``/**: ros__parameters`` section of a ROS parameter file under ``config/``
(``sim_cell.yaml`` or ``real_cell.yaml``), so nodes and pure libraries see the same numbers.
Nodes get it as ROS parameters (the launcher passes the cell file as ``--params-file``) and never
open the file themselves; ``BUILTIN_SIM_CELL`` is their declared default, so a node started with
no parameter file runs as in the sim cell. All positions are metres in the robot frame ``robot_frame``
(``base``: the UR controller's base, the DH base frame; ur_description's ``base_link`` is it turned pi
about z); angles are radians.
"""
from __future__ import annotations

import copy
import dataclasses
import os
import pathlib
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import yaml

from .ur_types import DEFAULT_UR_TYPE, get_ur_type

SHARED_SECTION = "/**"
# The frame every position of the cell is in: the UR controller's "Base" coordinates, the DH base frame
# of the kinematics, which ur_description names ``base`` (joint base_link-base_fixed_joint, rpy 0 0 pi
# from its REP-103 ``base_link``; the driver's tcp_pose_broadcaster stamps ``base`` too).
ROBOT_FRAME = "base"
# The frame realsense2_camera stamps its colour images, colour camera_info and colour-aligned depth in
# (``<camera_name>_color_optical_frame``, camera_name "camera"): the frame ``camera_pose`` places.
CAMERA_FRAME = "camera_color_optical_frame"

# The "/**" section of config/sim_cell.yaml, value for value (a test holds them equal): the one
# built-in copy of the cell parameters, which the nodes declare as their defaults.
BUILTIN_SIM_CELL: dict[str, Any] = {
    "use_sim_time": True,
    "workspace": [-0.724, -0.276, -0.224, 0.224, -0.0001, 0.4],
    "heightmap_resolution": 0.002,
    "camera_pose": [-0.5, 0.0, 0.7, 1.0, 0.0, 0.0, 0.0],
    "depth_scale": 1.0,
    "camera_intrinsics": [618.62, 618.62, 320.0, 240.0],
    "camera_width": 640,
    "camera_height": 480,
    "table_height": 0.0,
    "drop_position": [-0.5, -0.45, 0.25],
    "tool_length": 0.215,
    "gripper_open_width_m": 0.08,
    "grasp_depth_m": 0.03,
    "finger_pad_width_m": 0.03,
    "calibration_squares": [5, 4],
    "calibration_square_m": 0.02,
    "calibration_target_offset": [0.0, -0.085, 0.17],
    "joint_names": ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint",
                    "wrist_3_joint"],
    "joint_position_limits": [6.283185, 6.283185, 3.141593, 6.283185, 6.283185, 6.283185],
    "joint_velocity_limit": 3.141593,
    "home_joint_positions": [1.5708, -1.5708, 1.5708, -1.5708, -1.5708, 0.0],
    "ur_type": "ur5",
    "ur_calibration_file": "",
    "robot_frame": ROBOT_FRAME,
    "camera_frame": CAMERA_FRAME,
}


def builtin_cell_parameters(names: Iterable[str] | None = None) -> dict[str, Any]:
    """Copies of ``BUILTIN_SIM_CELL`` entries to declare as node parameter defaults: ``names`` in
    that order, or all but ``use_sim_time`` (every rclpy node declares that one itself)."""
    if names is None:
        names = [name for name in BUILTIN_SIM_CELL if name != "use_sim_time"]
    names = list(names)
    unknown = [name for name in names if name not in BUILTIN_SIM_CELL]
    if unknown:
        raise KeyError(f"{', '.join(unknown)} not among the shared cell parameters ({', '.join(BUILTIN_SIM_CELL)}); "
                       "add it to the /** section of config/sim_cell.yaml and to BUILTIN_SIM_CELL")
    return {name: copy.deepcopy(BUILTIN_SIM_CELL[name]) for name in names}


@dataclasses.dataclass(frozen=True)
class Workspace:
    """Axis-aligned workspace box in base, metres; ``z_min`` is the heightmap floor."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    z_min: float
    z_max: float

    @classmethod
    def from_flat(cls, values: Sequence[float]) -> "Workspace":
        """From ``[x_min, x_max, y_min, y_max, z_min, z_max]`` (the Heightmap.msg layout)."""
        if len(values) != 6:
            raise ValueError(f"workspace needs 6 numbers (x_min x_max y_min y_max z_min z_max), got {len(values)}")
        ws = cls(*(float(v) for v in values))
        if not (ws.x_min < ws.x_max and ws.y_min < ws.y_max and ws.z_min < ws.z_max):
            raise ValueError(f"workspace bounds must be increasing (min < max) on every axis: {ws}")
        return ws

    def as_flat(self) -> list[float]:
        return [self.x_min, self.x_max, self.y_min, self.y_max, self.z_min, self.z_max]

    def as_limits(self) -> np.ndarray:
        """3x2 ``[[x_min, x_max], [y_min, y_max], [z_min, z_max]]`` (the original code's layout)."""
        return np.array(self.as_flat(), dtype=np.float64).reshape(3, 2)

    def grid_shape(self, resolution_m: float) -> tuple[int, int]:
        """(rows, cols) of the heightmap: rows index y, columns index x."""
        rows = int(round((self.y_max - self.y_min) / resolution_m))
        cols = int(round((self.x_max - self.x_min) / resolution_m))
        return rows, cols

    def pixel_to_xy(self, row: float, col: float, resolution_m: float) -> tuple[float, float]:
        """Centre of heightmap cell (row, col) in base metres."""
        return (self.x_min + (col + 0.5) * resolution_m, self.y_min + (row + 0.5) * resolution_m)

    def xy_to_pixel(self, x: float, y: float, resolution_m: float) -> tuple[int, int]:
        """Heightmap cell (row, col) holding base point (x, y); may lie outside the grid."""
        return (int(np.floor((y - self.y_min) / resolution_m)), int(np.floor((x - self.x_min) / resolution_m)))

    def contains_xy(self, x: float, y: float, margin_m: float = 0.0) -> bool:
        return (self.x_min - margin_m <= x <= self.x_max + margin_m
                and self.y_min - margin_m <= y <= self.y_max + margin_m)


@dataclasses.dataclass(frozen=True)
class CameraModel:
    """Pinhole camera: intrinsics in pixels, pose of the optical frame in base."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    pose_xyz_quat: tuple[float, ...]

    @property
    def intrinsics(self) -> np.ndarray:
        """3x3 K matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def pose_matrix(self) -> np.ndarray:
        """4x4 camera-optical-frame-to-base transform."""
        return pose_to_matrix(self.pose_xyz_quat)


@dataclasses.dataclass(frozen=True)
class CellConfig:
    """Geometry of one cell (simulated or real), shared by perception, policy, executor, sim."""

    workspace: Workspace
    heightmap_resolution: float
    camera: CameraModel
    table_height: float
    drop_position: tuple[float, float, float]
    tool_length: float
    source: str = ""
    # Calibrated depth correction: true depth = depth_scale x the camera's depth (1.0 = none).
    depth_scale: float = 1.0
    # The arm's model (vpg_perception.ur_types: its DH table and limits) and, optionally, the
    # robot's factory calibration as ur_calibration writes it ("" = the type's nominal kinematics).
    ur_type: str = DEFAULT_UR_TYPE
    ur_calibration_file: str = ""
    # The frame the numbers are in (the header frame of poses, heightmaps, transitions and the parent
    # of the calibration's TF), and the camera optical frame the images must be stamped in.
    robot_frame: str = ROBOT_FRAME
    camera_frame: str = CAMERA_FRAME

    @property
    def grid_shape(self) -> tuple[int, int]:
        return self.workspace.grid_shape(self.heightmap_resolution)

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any], source: str = "") -> "CellConfig":
        """From a flat mapping of the shared parameters (as in the YAML or a node's parameters)."""
        missing = [k for k in REQUIRED_KEYS if k not in params]
        if missing:
            raise KeyError(f"cell config {source or '(parameters)'} lacks {', '.join(missing)}")
        fx, fy, cx, cy = (float(v) for v in params["camera_intrinsics"])
        pose = tuple(float(v) for v in params["camera_pose"])
        if len(pose) != 7:
            raise ValueError(f"camera_pose needs 7 numbers (x y z qx qy qz qw), got {len(pose)}")
        resolution = float(params["heightmap_resolution"])
        if resolution <= 0:
            raise ValueError(f"heightmap_resolution must be positive, got {resolution}")
        depth_scale = float(params.get("depth_scale", 1.0))
        if not 0.5 < depth_scale < 2.0:
            raise ValueError(f"depth_scale must be near 1 (a calibrated correction), got {depth_scale}")
        ur_type = get_ur_type(str(params.get("ur_type", DEFAULT_UR_TYPE))).name
        robot_frame = check_frame_name("robot_frame", params.get("robot_frame", ROBOT_FRAME))
        camera_frame = check_frame_name("camera_frame", params.get("camera_frame", CAMERA_FRAME))
        if robot_frame == camera_frame:
            raise ValueError(f"robot_frame and camera_frame are both {robot_frame!r}: the camera's optical frame "
                             "is a frame of its own, placed in the robot frame by camera_pose")
        return cls(
            workspace=Workspace.from_flat(params["workspace"]),
            heightmap_resolution=resolution,
            camera=CameraModel(fx, fy, cx, cy, int(params["camera_width"]), int(params["camera_height"]), pose),
            table_height=float(params["table_height"]),
            drop_position=tuple(float(v) for v in params["drop_position"]),
            tool_length=float(params["tool_length"]),
            source=source,
            depth_scale=depth_scale,
            ur_type=ur_type,
            ur_calibration_file=str(params.get("ur_calibration_file", "") or "").strip(),
            robot_frame=robot_frame,
            camera_frame=camera_frame,
        )


REQUIRED_KEYS = ("workspace", "heightmap_resolution", "camera_pose", "camera_intrinsics", "camera_width",
                 "camera_height", "table_height", "drop_position", "tool_length")


def check_frame_name(name: str, value: Any) -> str:
    """``value`` as a TF frame id, or ValueError naming parameter ``name``: a non-empty string without
    a leading "/" (tf2 refuses those) or white space."""
    if not isinstance(value, str) or not value:
        raise ValueError(f"{name} must be a non-empty frame name such as {ROBOT_FRAME!r}, got {value!r}")
    if value.startswith("/") or any(c.isspace() for c in value):
        raise ValueError(f"{name} {value!r} is not a valid tf2 frame id: no leading '/' and no white space "
                         f"(e.g. {ROBOT_FRAME!r}, {CAMERA_FRAME!r})")
    return value


def pose_to_matrix(xyz_quat: Sequence[float]) -> np.ndarray:
    """4x4 homogeneous transform from ``[x, y, z, qx, qy, qz, qw]`` (quaternion normalised here)."""
    x, y, z, qx, qy, qz, qw = (float(v) for v in xyz_quat)
    norm = np.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if norm < 1e-9:
        raise ValueError("pose quaternion has zero length")
    qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
    matrix = np.eye(4)
    matrix[:3, :3] = [
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
    ]
    matrix[:3, 3] = [x, y, z]
    return matrix


def find_config_dir() -> pathlib.Path:
    """The repository's ``config/`` folder: ``$VPG_CONFIG_DIR``, else the first ``config/`` with a
    ``sim_cell.yaml`` above the working directory or above this source file."""
    env = os.environ.get("VPG_CONFIG_DIR")
    if env:
        path = pathlib.Path(env)
        if not (path / "sim_cell.yaml").is_file():
            raise FileNotFoundError(f"VPG_CONFIG_DIR={env} holds no sim_cell.yaml")
        return path
    for start in (pathlib.Path.cwd(), pathlib.Path(__file__).resolve()):
        for folder in (start, *start.parents):
            if (folder / "config" / "sim_cell.yaml").is_file():
                return folder / "config"
    raise FileNotFoundError("no config/sim_cell.yaml found above the working directory; "
                            "run from the repository or set VPG_CONFIG_DIR")


def read_node_parameters(path: str | os.PathLike, node_name: str | None = None) -> dict[str, Any]:
    """The shared ``/**`` parameters of a ROS parameter file, overlaid with ``node_name``'s own."""
    path = pathlib.Path(path)
    try:
        document = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as error:
        raise ValueError(f"{path} is not valid YAML: {error}") from error
    params: dict[str, Any] = dict(document.get(SHARED_SECTION, {}).get("ros__parameters", {}))
    if node_name is not None:
        params.update(document.get(node_name, {}).get("ros__parameters", {}))
    return params


def load_cell_config(path: str | os.PathLike | None = None) -> CellConfig:
    """Cell geometry from a parameter file (default: ``config/sim_cell.yaml``)."""
    path = pathlib.Path(path) if path is not None else find_config_dir() / "sim_cell.yaml"
    return CellConfig.from_parameters(read_node_parameters(path), source=str(path))
