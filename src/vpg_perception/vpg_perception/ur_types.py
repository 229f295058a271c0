"""Universal Robots arm types (``ur_type``) and a robot's factory calibration (``ur_calibration_file``).

Every package that needs the arm's geometry (the executor's FK/IK and planning, the simulated cell's
URDF, the camera calibration) takes it from one ``RobotModel`` built from the shared ``/**`` cell
parameters, so sim and real, executor and sim_node, always agree on which arm this is. It lives here,
next to the cell geometry, because vpg_perception is the package all the others already depend on.

Nominal kinematics: the standard DH table (d, a, alpha) of each type. The numbers are Universal
Robots' published values as ur_description ships them in ``config/<ur_type>/default_kinematics.yaml``
of UniversalRobots/Universal_Robots_ROS2_Description (release 2.4.5, commit
2221ec0f720fb1af99339eb891639b499b62f1da). That file writes the DH table as ur_calibration's joint
chain: shoulder.z = d1, forearm.x = a2, wrist_1.x = a3, wrist_1.z = d4, wrist_2.y = -d5,
wrist_3.y = d6, upper_arm.roll = alpha1 = pi/2, wrist_2.roll = alpha4 = pi/2, wrist_3 = alpha5 =
-pi/2. Joint speed and torque limits are that repository's ``config/<ur_type>/joint_limits.yaml``
(max_velocity, max_effort), link masses its ``physical_parameters.yaml`` (the sim's URDF).

Factory calibration: the YAML that ur_calibration's ``calibration_correction`` writes (the same file
the UR driver takes as ``kinematics_params_file``):

    kinematics:
      shoulder:  {x: .., y: .., z: .., roll: .., pitch: .., yaw: ..}
      upper_arm: {...}   forearm: {...}   wrist_1: {...}   wrist_2: {...}   wrist_3: {...}
      hash: calib_...

Entry i is the fixed transform from joint i-1's rotating frame to joint i's frame before joint i
turns (for i = 1: from the controller's ``base`` frame, the DH base frame, this project's
``robot_frame``); tool0 is wrist_3's frame. FK = prod_i T_i Rz(q_i). The angles are read the way
ur_calibration computes them (Eigen's ``eulerAngles(0, 1, 2)``: R = Rx(roll) Ry(pitch) Rz(yaw)),
which reproduces the controller's calibrated DH chain exactly. (URDF reads rpy as Rz Ry Rx; the two
agree for the nominal files, whose rotations are about x only, and differ by second-order amounts
for calibrated ones.)
"""
from __future__ import annotations

import dataclasses
import functools
import math
import os
import pathlib
from typing import Any, Mapping, Sequence

import numpy as np
import yaml

DEFAULT_UR_TYPE = "ur5"
# ur_calibration's names of the six chain entries, base to wrist 3.
SEGMENT_NAMES = ("shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "wrist_3")
SEGMENT_KEYS = ("x", "y", "z", "roll", "pitch", "yaw")
# Above this, a calibration file puts tool0 so far from the nominal arm of its ur_type that the file
# is for another type (a UR's factory calibration moves the flange by millimetres, not centimetres).
MAX_CALIBRATION_DEVIATION_M = 0.02

_HALF_PI = math.pi / 2
_ALPHA = (_HALF_PI, 0.0, 0.0, _HALF_PI, -_HALF_PI, 0.0)
_DEG = math.pi / 180.0


class RobotModelError(ValueError):
    """An unknown ur_type or an unusable calibration file; the message names what and where."""


@dataclasses.dataclass(frozen=True)
class URType:
    """Nominal geometry and limits of one UR arm type (metres, radians, rad/s, N m, kg)."""

    name: str
    d: tuple[float, ...]
    a: tuple[float, ...]
    alpha: tuple[float, ...]
    max_velocity_rad_s: tuple[float, ...]
    max_effort_nm: tuple[float, ...]
    link_masses_kg: tuple[float, ...]


def _ur(name: str, d1: float, a2: float, a3: float, d4: float, d5: float, d6: float,
        velocity_deg_s: Sequence[float], effort_nm: Sequence[float], masses_kg: Sequence[float]) -> URType:
    return URType(name, (d1, 0.0, 0.0, d4, d5, d6), (0.0, a2, a3, 0.0, 0.0, 0.0), _ALPHA,
                  tuple(v * _DEG for v in velocity_deg_s), tuple(float(e) for e in effort_nm), tuple(masses_kg))


# d1, a2, a3, d4, d5, d6 from config/<ur_type>/default_kinematics.yaml (see the module docstring);
# max_velocity (deg/s) and max_effort (N m) from joint_limits.yaml; masses (shoulder .. wrist 3, kg)
# from physical_parameters.yaml. ur5's masses are the ones this sim always used (ur_description's
# earlier UR5 forearm of 2.275 kg; the current file says 2.33), so the default cell does not change.
UR_TYPES: dict[str, URType] = {t.name: t for t in (
    _ur("ur3", 0.1519, -0.24365, -0.21325, 0.11235, 0.08535, 0.0819,
        (180, 180, 180, 360, 360, 360), (56, 56, 28, 12, 12, 12), (2.0, 3.42, 1.26, 0.8, 0.8, 0.35)),
    _ur("ur5", 0.089159, -0.425, -0.39225, 0.10915, 0.09465, 0.0823,
        (180,) * 6, (150, 150, 150, 28, 28, 28), (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)),
    _ur("ur10", 0.1273, -0.612, -0.5723, 0.163941, 0.1157, 0.0922,
        (120, 120, 180, 180, 180, 180), (330, 330, 150, 56, 56, 56), (7.1, 12.7, 4.27, 2.0, 2.0, 0.365)),
    _ur("ur3e", 0.15185, -0.24355, -0.2132, 0.13105, 0.08535, 0.0921,
        (180, 180, 180, 360, 360, 360), (54, 54, 28, 9, 9, 9), (1.98, 3.4445, 1.437, 0.871, 0.805, 0.261)),
    _ur("ur5e", 0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996,
        (180,) * 6, (150, 150, 150, 28, 28, 28), (3.761, 8.058, 2.846, 1.37, 1.3, 0.365)),
    _ur("ur10e", 0.1807, -0.6127, -0.57155, 0.17415, 0.11985, 0.11655,
        (120, 120, 180, 180, 180, 180), (330, 330, 150, 54, 54, 54), (7.369, 13.051, 3.989, 2.1, 1.98, 0.615)),
    _ur("ur16e", 0.1807, -0.4784, -0.36, 0.17415, 0.11985, 0.11655,
        (120, 120, 180, 180, 180, 180), (330, 330, 150, 54, 54, 54), (7.369, 10.45, 4.321, 2.18, 2.033, 0.907)),
)}


def get_ur_type(name: str) -> URType:
    """The table of ``name`` (case-insensitive); RobotModelError listing the known ones otherwise."""
    key = str(name).strip().lower()
    if key not in UR_TYPES:
        raise RobotModelError(f"unknown ur_type {name!r}; use one of {', '.join(UR_TYPES)} (the arm's model, as "
                              "the UR driver's ur_type)")
    return UR_TYPES[key]


# -- transforms --------------------------------------------------------------------------------
def _rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _transform(rotation: np.ndarray | None = None, translation: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    t = np.eye(4)
    if rotation is not None:
        t[:3, :3] = rotation
    t[:3, 3] = translation
    return t


def rotation_from_calibration_angles(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """ur_calibration's angles -> 3x3: R = Rx(roll) Ry(pitch) Rz(yaw) (see the module docstring)."""
    return _rot_x(roll) @ _rot_y(pitch) @ _rot_z(yaw)


def calibration_angles_from_rotation(rotation: np.ndarray) -> tuple[float, float, float]:
    """The inverse of ``rotation_from_calibration_angles`` (pitch in [-pi/2, pi/2])."""
    r = np.asarray(rotation, dtype=float)
    pitch = math.asin(max(-1.0, min(1.0, r[0, 2])))
    if abs(r[0, 2]) < 1.0 - 1e-12:
        return math.atan2(-r[1, 2], r[2, 2]), pitch, math.atan2(-r[0, 1], r[0, 0])
    # Gimbal lock: only roll +- yaw is defined; put it all in roll.
    return math.atan2(r[2, 1], r[1, 1]), pitch, 0.0


def urdf_rpy_from_rotation(rotation: np.ndarray) -> tuple[float, float, float]:
    """3x3 -> URDF ``rpy`` (R = Rz(yaw) Ry(pitch) Rx(roll)), for writing a chain into a URDF."""
    r = np.asarray(rotation, dtype=float)
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    if abs(r[2, 0]) < 1.0 - 1e-12:
        return math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0])
    return math.atan2(-r[1, 2], r[1, 1]), pitch, 0.0


def segments_from_dh(d: Sequence[float], a: Sequence[float], theta: Sequence[float],
                     alpha: Sequence[float]) -> tuple[np.ndarray, ...]:
    """The six chain entries (4x4) of a DH arm ``prod Rz(q_i + theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``
    with a6 = alpha6 = 0 (every UR): T_1 = Rz(theta_1) Tz(d_1), T_i = Tx(a_{i-1}) Rx(alpha_{i-1})
    Rz(theta_i) Tz(d_i). Same FK as ur_calibration's output for those DH values (its correction step
    only re-distributes d2/d3 into a nicer-looking but equivalent chain)."""
    if abs(a[5]) > 1e-12 or abs(alpha[5]) > 1e-12:
        raise RobotModelError(f"a6 and alpha6 must be 0 on a UR arm, got {a[5]}, {alpha[5]}")
    segments = []
    for i in range(6):
        joint = _transform(_rot_z(theta[i]), (0.0, 0.0, 0.0)) @ _transform(None, (0.0, 0.0, d[i]))
        previous = np.eye(4) if i == 0 else _transform(_rot_x(alpha[i - 1]), (a[i - 1], 0.0, 0.0))
        segments.append(previous @ joint)
    return tuple(segments)


def chain_forward(segments: Sequence[np.ndarray], q: Sequence[float]) -> np.ndarray:
    """tool0 (4x4) of a chain for joints ``q`` (rad): prod T_i Rz(q_i). Plain and slow; for checks."""
    t = np.eye(4)
    for segment, angle in zip(segments, q):
        t = t @ segment @ _transform(_rot_z(float(angle)))
    return t


@dataclasses.dataclass(frozen=True, eq=False)
class RobotModel:
    """Which arm: its type's nominal DH table, and the calibrated chain when a file was given.

    ``calibrated_segments``: six 4x4 chain entries (see the module docstring) or None (nominal).
    """

    ur_type: URType
    calibrated_segments: tuple[np.ndarray, ...] | None = None
    calibration_file: str = ""
    calibration_hash: str = ""

    @property
    def calibrated(self) -> bool:
        return self.calibrated_segments is not None

    @property
    def name(self) -> str:
        return self.ur_type.name

    def describe(self) -> str:
        if not self.calibrated:
            return f"{self.name} (nominal kinematics)"
        return f"{self.name} calibrated from {self.calibration_file} ({self.calibration_hash or 'no hash'})"

    def nominal_segments(self) -> tuple[np.ndarray, ...]:
        t = self.ur_type
        return segments_from_dh(t.d, t.a, (0.0,) * 6, t.alpha)

    def segments(self) -> tuple[np.ndarray, ...]:
        """The chain entries in use: calibrated, else nominal."""
        return self.calibrated_segments if self.calibrated else self.nominal_segments()

    def joint_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """(G, H), each (6, 4, 4), with frame_i = frame_{i-1} G_i Rz(q_i) H_i and frame_0 = base:
        H_i is the nominal DH part Tz(d_i) Tx(a_i) Rx(alpha_i), so frame_i stays (near) DH frame i
        and frame 6 is tool0; G_i is what the calibration changes (identity when nominal)."""
        t = self.ur_type
        tail = [_transform(_rot_x(t.alpha[i]), (t.a[i], 0.0, 0.0)) for i in range(6)]
        h = np.array([_transform(None, (0.0, 0.0, t.d[i])) @ tail[i] for i in range(6)])
        segments = self.segments()
        g = np.empty((6, 4, 4))
        for i in range(6):
            before = np.eye(4) if i == 0 else np.linalg.inv(tail[i - 1])
            g[i] = before @ segments[i] @ _transform(None, (0.0, 0.0, -t.d[i]))
        return g, h


def nominal_model(ur_type: str = DEFAULT_UR_TYPE) -> RobotModel:
    return RobotModel(get_ur_type(ur_type))


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise RobotModelError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def parse_calibration(document: Any, source: str) -> tuple[tuple[np.ndarray, ...], str]:
    """Chain entries and hash from a loaded ur_calibration document; RobotModelError naming
    ``source`` and the key when something is missing or not a number."""
    if not isinstance(document, Mapping) or not isinstance(document.get("kinematics"), Mapping):
        raise RobotModelError(f"{source}: no 'kinematics' mapping at the top level; give the YAML that "
                              "ur_calibration's calibration_correction wrote (kinematics: shoulder, upper_arm, ...)")
    kinematics = document["kinematics"]
    segments = []
    for name in SEGMENT_NAMES:
        entry = kinematics.get(name)
        if not isinstance(entry, Mapping):
            raise RobotModelError(f"{source}: kinematics.{name} is missing or not a mapping of "
                                  f"{', '.join(SEGMENT_KEYS)}")
        missing = [key for key in SEGMENT_KEYS if key not in entry]
        if missing:
            raise RobotModelError(f"{source}: kinematics.{name} lacks {', '.join(missing)}")
        x, y, z, roll, pitch, yaw = (_number(entry[key], f"{source}: kinematics.{name}.{key}") for key in SEGMENT_KEYS)
        segments.append(_transform(rotation_from_calibration_angles(roll, pitch, yaw), (x, y, z)))
    digest = kinematics.get("hash", "")
    if not isinstance(digest, str):
        raise RobotModelError(f"{source}: kinematics.hash must be a string (ur_calibration writes calib_<number>), "
                              f"got {digest!r}")
    return tuple(segments), digest


def load_calibration(path: str | os.PathLike, ur_type: str) -> RobotModel:
    """The calibrated model of a ``ur_type`` arm from ur_calibration's YAML at ``path`` (a relative
    path is taken from the working directory). Refuses a file whose arm is not a ``ur_type``."""
    model_type = get_ur_type(ur_type)
    file = pathlib.Path(path).expanduser()
    if not file.is_file():
        raise RobotModelError(f"ur_calibration_file {str(path)!r}: no such file (from {os.getcwd()}); give the YAML "
                              "that ur_calibration's calibration_correction wrote, or '' for the nominal "
                              f"{model_type.name} kinematics")
    try:
        document = yaml.safe_load(file.read_text())
    except yaml.YAMLError as error:
        raise RobotModelError(f"{file} is not valid YAML: {error}") from error
    segments, digest = parse_calibration(document, str(file))
    model = RobotModel(model_type, segments, str(file), digest)
    deviation, q = _largest_deviation(model)
    if deviation > MAX_CALIBRATION_DEVIATION_M:
        raise RobotModelError(f"{file}: its arm puts tool0 {deviation:.3f} m from a nominal {model_type.name}'s at "
                              f"joints {np.round(q, 3).tolist()}; a factory calibration differs by millimetres, so "
                              "this file is for another ur_type (set ur_type to the arm's model)")
    return model


def _largest_deviation(model: RobotModel) -> tuple[float, np.ndarray]:
    """Largest tool0 distance (m) between the calibrated and nominal chains over a few joint sets."""
    rng = np.random.default_rng(0)
    worst, worst_q = 0.0, np.zeros(6)
    nominal, calibrated = model.nominal_segments(), model.segments()
    for q in [np.zeros(6), *rng.uniform(-math.pi, math.pi, (8, 6))]:
        gap = float(np.linalg.norm(chain_forward(calibrated, q)[:3, 3] - chain_forward(nominal, q)[:3, 3]))
        if gap > worst:
            worst, worst_q = gap, q
    return worst, worst_q


def calibration_document(segments: Sequence[np.ndarray], digest: str = "") -> dict:
    """A chain as ur_calibration's YAML document (``yaml.safe_dump`` it to write the file)."""
    kinematics: dict[str, Any] = {}
    for name, segment in zip(SEGMENT_NAMES, segments):
        roll, pitch, yaw = calibration_angles_from_rotation(segment[:3, :3])
        values = (*segment[:3, 3].tolist(), roll, pitch, yaw)
        kinematics[name] = {key: float(v) for key, v in zip(SEGMENT_KEYS, values)}
    if digest:
        kinematics["hash"] = digest
    return {"kinematics": kinematics}


def robot_model(ur_type: str = DEFAULT_UR_TYPE, ur_calibration_file: str | os.PathLike = "") -> RobotModel:
    """The model the shared ``ur_type`` and ``ur_calibration_file`` parameters name. A file is read
    once per content (name, size, modification time): every primitive builds its Arm anew."""
    path = str(ur_calibration_file or "").strip()
    if not path:
        return _cached_nominal(get_ur_type(ur_type).name)
    try:
        stat = pathlib.Path(path).expanduser().stat()
        stamp = (stat.st_size, stat.st_mtime_ns)
    except OSError:
        stamp = None  # load_calibration says what is wrong
    return _cached_calibration(path, get_ur_type(ur_type).name, os.getcwd(), stamp)


@functools.lru_cache(maxsize=None)
def _cached_nominal(name: str) -> RobotModel:
    return RobotModel(UR_TYPES[name])


@functools.lru_cache(maxsize=8)
def _cached_calibration(path: str, name: str, cwd: str, stamp) -> RobotModel:
    return load_calibration(path, name)


def model_from_parameters(params: Mapping[str, Any]) -> RobotModel:
    """From a flat mapping of the shared cell parameters (missing: the nominal ur5)."""
    return robot_model(str(params.get("ur_type", DEFAULT_UR_TYPE)), str(params.get("ur_calibration_file", "") or ""))


def model_for_cell(cell: Any) -> RobotModel:
    """The model a CellConfig's ``ur_type`` and ``ur_calibration_file`` name."""
    return robot_model(getattr(cell, "ur_type", DEFAULT_UR_TYPE), getattr(cell, "ur_calibration_file", ""))
