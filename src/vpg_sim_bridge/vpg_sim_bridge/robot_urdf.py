"""URDF of the simulated UR5 + RG2-like gripper, generated from the published UR5 kinematics.

Frames: ``base_link`` is the UR5 DH base frame; ``tool0`` is DH frame 6; ``tcp`` is the fingertip
centre, ``tool_length_m`` along tool0 +z. The DH product ``T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``
is written as one revolute joint per ``Rz(q_i)`` whose origin is the previous link's fixed part
``Tz(d) Tx(a) Rx(alpha)``, so joint zeros are DH zeros and tool0 is exactly DH frame 6.

The gripper has two prismatic fingers moving along tool0's x axis (the closing direction of the
jaws); each finger's joint position is half the opening width in metres.
"""
from __future__ import annotations

import dataclasses
import math

from vpg_perception.calibration_target import CheckerboardTarget
from vpg_perception.ur_types import RobotModel, urdf_rpy_from_rotation

UR5_JOINT_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                   "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")


@dataclasses.dataclass(frozen=True)
class DHParameters:
    """Standard DH parameters of a 6-joint UR arm (metres, radians); default: ur_description's
    nominal UR5 (vpg_perception.ur_types.UR_TYPES holds every type's)."""

    d: tuple[float, ...] = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
    a: tuple[float, ...] = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
    alpha: tuple[float, ...] = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)

    @classmethod
    def of(cls, model: RobotModel) -> "DHParameters":
        """The nominal table of ``model``'s ur_type."""
        t = model.ur_type
        return cls(tuple(t.d), tuple(t.a), tuple(t.alpha))


@dataclasses.dataclass(frozen=True)
class GripperGeometry:
    """RG2-like parallel jaw: stroke, force and pad geometry (metres, newtons, kilograms)."""

    max_width_m: float = 0.110
    force_n: float = 40.0
    finger_speed_m_s: float = 0.08
    pad_thickness_m: float = 0.012
    pad_width_m: float = 0.03
    pad_height_m: float = 0.045
    finger_mass_kg: float = 0.08
    body_mass_kg: float = 0.65


# UR5 link masses (ur_description), kg, and collision radii, m; a RobotModel brings its type's masses
# and efforts (the radii stay: collision shapes only need to be about right).
_LINK_MASSES_KG = (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)
_LINK_RADII_M = (0.06, 0.054, 0.045, 0.04, 0.04, 0.035)
_EFFORT_NM = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)


def _fmt(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _cylinder_between(p0, p1, radius: float) -> str:
    """A collision + visual cylinder from p0 to p1 (link frame, metres); '' when degenerate."""
    dx, dy, dz = (p1[i] - p0[i] for i in range(3))
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    if length < 1e-6:
        return ""
    centre = tuple((p0[i] + p1[i]) / 2 for i in range(3))
    # URDF cylinders lie along z: rotate z onto the segment direction (roll about x, pitch about y).
    pitch = math.atan2(math.hypot(dx, dy), dz)
    yaw = math.atan2(dy, dx)
    origin = f'<origin xyz="{_fmt(*centre)}" rpy="0 {pitch:.6g} {yaw:.6g}"/>'
    geometry = f'<geometry><cylinder radius="{radius:.4g}" length="{length:.6g}"/></geometry>'
    return (f"<collision>{origin}{geometry}</collision>"
            f'<visual>{origin}{geometry}<material name="ur_grey"/></visual>')


def _box(centre, size, material: str = "rg2_dark") -> str:
    origin = f'<origin xyz="{_fmt(*centre)}" rpy="0 0 0"/>'
    geometry = f'<geometry><box size="{_fmt(*size)}"/></geometry>'
    return f"<collision>{origin}{geometry}</collision><visual>{origin}{geometry}<material name=\"{material}\"/></visual>"


def _inertial(mass_kg: float, centre=(0.0, 0.0, 0.0), inertia: float | None = None) -> str:
    # A uniform sphere-like inertia of radius ~5 cm is enough for joint-position-controlled links.
    i = inertia if inertia is not None else 0.4 * mass_kg * 0.05 ** 2
    return (f'<inertial><origin xyz="{_fmt(*centre)}" rpy="0 0 0"/><mass value="{mass_kg:.6g}"/>'
            f'<inertia ixx="{i:.6g}" ixy="0" ixz="0" iyy="{i:.6g}" iyz="0" izz="{i:.6g}"/></inertial>')


def ur5_rg2_urdf(tool_length_m: float = 0.215,
                 position_limits_rad: tuple[float, ...] = (2 * math.pi,) * 2 + (math.pi,) + (2 * math.pi,) * 3,
                 velocity_limit_rad_s: float = math.pi,
                 dh: DHParameters = DHParameters(),
                 gripper: GripperGeometry = GripperGeometry(),
                 calibration_target: CheckerboardTarget | None = None,
                 model: RobotModel | None = None) -> str:
    """URDF text of the arm with the gripper on tool0 and a ``tcp`` link at the fingertip centre;
    with ``calibration_target``, that checkerboard too (visual only) on a ``calibration_target`` link.
    ``model`` (replaces ``dh``): that arm's table or calibrated chain, link masses and torques; a
    joint's speed limit is the smaller of ``velocity_limit_rad_s`` and the type's."""
    if len(position_limits_rad) != 6:
        raise ValueError(f"need 6 joint position limits, got {len(position_limits_rad)}")
    masses, efforts, velocities, name = _LINK_MASSES_KG, _EFFORT_NM, (velocity_limit_rad_s,) * 6, "ur5"
    origins = None
    if model is not None:
        t = model.ur_type
        dh, masses, efforts, name = DHParameters.of(model), t.link_masses_kg, t.max_effort_nm, t.name
        # Only clamp where the type is really slower (keeps the configured number, and the file, as it was).
        velocities = tuple(v if v <= m + 1e-5 else m for v, m in zip(velocities, t.max_velocity_rad_s))
        if model.calibrated:
            origins = _calibrated_origins(model)
    parts = ['<?xml version="1.0"?>', f'<robot name="{name}_rg2">',
             '<material name="ur_grey"><color rgba="0.7 0.7 0.72 1"/></material>',
             '<material name="rg2_dark"><color rgba="0.25 0.25 0.28 1"/></material>',
             '<material name="pad"><color rgba="0.1 0.1 0.1 1"/></material>']
    # Base: a pedestal cylinder up to the shoulder.
    parts.append('<link name="base_link">' + _inertial(4.0, (0, 0, 0.03))
                 + _cylinder_between((0, 0, 0.0), (0, 0, 0.06), 0.075) + "</link>")
    parent = "base_link"
    fixed_prev = ((0.0, 0.0, 0.0), 0.0)  # (xyz, roll) of the previous link's fixed DH part
    for i, joint_name in enumerate(UR5_JOINT_NAMES):
        link = f"link_{i + 1}"
        # In link i's frame (after Rz(q_i)) the link runs up z to the next joint's height, then across
        # to it: (a, 0, d) for a DH table.
        a, y, d = (dh.a[i], 0.0, dh.d[i]) if origins is None else origins[i + 1][0]
        shapes = _cylinder_between((0, 0, 0), (0, 0, d), _LINK_RADII_M[i])
        shapes += _cylinder_between((0, 0, d), (a, y, d), _LINK_RADII_M[i])
        if i == 0:
            shapes = _cylinder_between((0, 0, 0.0), (0, 0, d + 0.02), _LINK_RADII_M[i])
        centre = (a / 2, y / 2, d / 2)
        parts.append(f'<link name="{link}">' + _inertial(masses[i], centre) + shapes + "</link>")
        limit = position_limits_rad[i]
        parts.append(
            f'<joint name="{joint_name}" type="revolute"><parent link="{parent}"/><child link="{link}"/>'
            f'{_origin(fixed_prev, origins, i)}<axis xyz="0 0 1"/>'
            f'<limit lower="{-limit:.9g}" upper="{limit:.9g}" effort="{efforts[i]}" velocity="{velocities[i]:.9g}"/>'
            f'<dynamics damping="0.5" friction="0.0"/></joint>')
        # Tz(d) Tx(a) Rx(alpha): the translation is (a, 0, d) in link i's frame, then roll alpha.
        fixed_prev = ((dh.a[i], 0.0, dh.d[i]), dh.alpha[i])
        parent = link
    parts.append('<link name="tool0">' + _inertial(0.01) + "</link>")
    parts.append(f'<joint name="tool0_joint" type="fixed"><parent link="{parent}"/><child link="tool0"/>'
                 f'{_origin(fixed_prev, origins, 6)}</joint>')
    parts.extend(_gripper_parts(tool_length_m, gripper))
    if calibration_target is not None:
        parts.extend(_calibration_target_parts(calibration_target))
    parts.append("</robot>")
    return "\n".join(parts)


def _calibrated_origins(model: RobotModel) -> list[tuple[tuple[float, ...], tuple[float, ...]]]:
    """(xyz, URDF rpy) of the 7 fixed transforms of a calibrated chain: joint i's origin in link
    i-1's frame (i = 0..5; link -1 is base_link) and tool0's in link 6's. With frame_i = frame_{i-1}
    G_i Rz(q_i) H_i (RobotModel.joint_transforms), link i's frame is frame_{i-1} G_i Rz(q_i), so
    joint i's origin is H_{i-1} G_i and tool0's is H_6."""
    g, h = model.joint_transforms()
    transforms = [g[0]] + [h[i - 1] @ g[i] for i in range(1, 6)] + [h[5]]
    return [(tuple(t[:3, 3].tolist()), urdf_rpy_from_rotation(t[:3, :3])) for t in transforms]


def _origin(fixed_prev, origins, index: int) -> str:
    if origins is None:
        xyz, roll = fixed_prev
        return f'<origin xyz="{_fmt(*xyz)}" rpy="{roll:.9g} 0 0"/>'
    xyz, rpy = origins[index]
    return f'<origin xyz="{" ".join(f"{v:.12g}" for v in xyz)}" rpy="{" ".join(f"{v:.12g}" for v in rpy)}"/>'


def _gripper_parts(tool_length_m: float, g: GripperGeometry) -> list[str]:
    pad_bottom = tool_length_m + 0.005  # fingertips reach 5 mm past the tcp so the tcp lies between the pads
    pad_centre_z = pad_bottom - g.pad_height_m / 2
    body_length = pad_bottom - g.pad_height_m - 0.01
    half_stroke = g.max_width_m / 2
    parts = ['<link name="gripper_body">' + _inertial(g.body_mass_kg, (0, 0, body_length / 2))
             + _box((0, 0, body_length / 2), (0.07, 0.05, body_length)) + "</link>",
             '<joint name="gripper_mount" type="fixed"><parent link="tool0"/><child link="gripper_body"/>'
             '<origin xyz="0 0 0" rpy="0 0 0"/></joint>']
    for side, sign in (("left", 1.0), ("right", -1.0)):
        # Finger frame origin = jaw inner face at joint zero (closed); the pad lies outside it.
        pad_x = sign * g.pad_thickness_m / 2
        finger_shapes = _box((pad_x, 0, pad_centre_z), (g.pad_thickness_m, g.pad_width_m, g.pad_height_m), "pad")
        # A slim bar from the body to the pad: visual and collision, narrower than the pad.
        bar_top = body_length - 0.01
        bar_len = pad_centre_z - g.pad_height_m / 2 - bar_top
        if bar_len > 0:
            finger_shapes += _box((sign * g.pad_thickness_m, 0, bar_top + bar_len / 2),
                                  (g.pad_thickness_m, g.pad_width_m * 0.6, bar_len))
        parts.append(f'<link name="finger_{side}">' + _inertial(g.finger_mass_kg, (pad_x, 0, pad_centre_z), 2e-5)
                     + finger_shapes + "</link>")
        parts.append(
            f'<joint name="finger_{side}_joint" type="prismatic"><parent link="gripper_body"/>'
            f'<child link="finger_{side}"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="{sign:g} 0 0"/>'
            f'<limit lower="0" upper="{half_stroke:.6g}" effort="{g.force_n:.6g}" velocity="{g.finger_speed_m_s:.6g}"/>'
            f'<dynamics damping="0.0" friction="0.0"/></joint>')
    parts.append('<link name="tcp">' + _inertial(0.001) + "</link>")
    parts.append(f'<joint name="tcp_joint" type="fixed"><parent link="tool0"/><child link="tcp"/>'
                 f'<origin xyz="0 0 {tool_length_m:.6g}" rpy="0 0 0"/></joint>')
    return parts


def _visual_box(centre, size, material: str, rgba: str) -> str:
    return (f'<visual><origin xyz="{_fmt(*centre)}" rpy="0 0 0"/><geometry><box size="{_fmt(*size)}"/></geometry>'
            f'<material name="{material}"><color rgba="{rgba}"/></material></visual>')


def _calibration_target_parts(target: CheckerboardTarget, thickness_m: float = 0.002) -> list[str]:
    """The board as black boxes on a white plate one square wider all round (the quiet zone
    OpenCV's detector needs), visual only so it never touches anything. Its camera-facing
    surface (tool0 -z side) is at ``offset_tool0_m``; the black tops lie there, the white 0.1 mm
    behind, so the two never z-fight and the centre's depth is the offset's."""
    x0, y0, z0 = target.offset_tool0_m
    s = target.square_m
    shapes = [_visual_box((x0, y0, z0 + 1e-4 + thickness_m / 2),
                          ((target.squares_x + 2) * s, (target.squares_y + 2) * s, thickness_m), "calib_white", "1 1 1 1")]
    for i in range(target.squares_x):
        for j in range(target.squares_y):
            if (i + j) % 2 == 0:
                centre = (x0 + (i - (target.squares_x - 1) / 2) * s, y0 + (j - (target.squares_y - 1) / 2) * s,
                          z0 + thickness_m / 2)
                shapes.append(_visual_box(centre, (s, s, thickness_m), "calib_black", "0 0 0 1"))
    return ['<link name="calibration_target">' + _inertial(0.001) + "".join(shapes) + "</link>",
            '<joint name="calibration_target_joint" type="fixed"><parent link="tool0"/>'
            '<child link="calibration_target"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>']
