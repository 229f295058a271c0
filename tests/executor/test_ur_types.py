"""ur_type kinematics: each type's table is the published one, FK(IK(pose)) == pose to 1e-9 for
every type, a factory-calibration file changes FK and IK still round-trips, bad input is refused
with a message naming the file and the key."""
import dataclasses
import math

import numpy as np
import pytest
import yaml

from vpg_executor.config import ExecutorConfig
from vpg_executor.kinematics import IKError, URKinematics, rotation_angle_between, top_down_rotation
from vpg_executor.motion import Arm
from vpg_perception import ur_types
from vpg_perception.cell_config import BUILTIN_SIM_CELL, CellConfig, load_cell_config
from vpg_perception.ur_types import RobotModelError, get_ur_type, load_calibration, robot_model

# ur_description (UniversalRobots/Universal_Robots_ROS2_Description 2.4.5),
# config/<ur_type>/default_kinematics.yaml, as published: shoulder.z, forearm.x, wrist_1.x,
# wrist_1.z, wrist_2.y, wrist_3.y.
PUBLISHED_CHAIN = {
    "ur3": (0.1519, -0.24365, -0.21325, 0.11235, -0.08535, 0.0819),
    "ur5": (0.089159, -0.425, -0.39225, 0.10915, -0.09465, 0.0823),
    "ur10": (0.1273, -0.612, -0.5723, 0.163941, -0.1157, 0.0922),
    "ur3e": (0.15185, -0.24355, -0.2132, 0.13105, -0.08535, 0.0921),
    "ur5e": (0.1625, -0.425, -0.3922, 0.1333, -0.0997, 0.09959999999999999),
    "ur10e": (0.1807, -0.6127, -0.57155, 0.17415, -0.11985, 0.11655),
    "ur16e": (0.1807, -0.4784, -0.36, 0.17415, -0.11985, 0.11655),
}
LIMITS = (2 * math.pi, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi)
POSES_PER_TYPE = 400


def published_document(name: str) -> dict:
    """ur_description's default_kinematics.yaml of ``name``, rebuilt from the published numbers (the
    angles as ur_description writes them: pi/2 to 9 decimals, as the controller reports it)."""
    d1, a2, a3, d4, y5, d6 = PUBLISHED_CHAIN[name]
    zero = dict(x=0.0, y=0.0, z=0.0, roll=0.0, pitch=0.0, yaw=0.0)
    return {"kinematics": {
        "shoulder": {**zero, "z": d1},
        "upper_arm": {**zero, "roll": 1.570796327},
        "forearm": {**zero, "x": a2},
        "wrist_1": {**zero, "x": a3, "z": d4},
        "wrist_2": {**zero, "y": y5, "z": y5 * math.cos(1.570796327), "roll": 1.570796327},
        "wrist_3": {**zero, "y": d6, "z": -d6 * math.cos(1.5707963265897931), "roll": 1.5707963265897931,
                    "pitch": math.pi, "yaw": math.pi},
        "hash": f"calib_{name}"}}


def perturbed_calibration(name: str, seed: int = 0, size: float = 1.0) -> dict:
    """A plausible factory calibration of a ``name`` arm: DH deltas of a millimetre and a few mrad
    (``size`` times), written as ur_calibration writes its file."""
    t = get_ur_type(name)
    rng = np.random.default_rng(seed)
    d = np.array(t.d) + rng.normal(0, 1e-3, 6) * size
    a = np.array(t.a) + np.r_[rng.normal(0, 1e-3, 5), 0.0] * size
    theta = rng.normal(0, 2e-3, 6) * size
    alpha = np.array(t.alpha) + np.r_[rng.normal(0, 2e-3, 5), 0.0] * size
    return ur_types.calibration_document(ur_types.segments_from_dh(d, a, theta, alpha), f"calib_test_{seed}")


def write(tmp_path, document, name="robot_calibration.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(document) if not isinstance(document, str) else document)
    return path


def reachable_joints(kin: URKinematics, rng, count: int) -> list[np.ndarray]:
    """Random joints whose tool0 pose is clear of the singularities: wrist not straight (|sin q5| >
    0.1), elbow not straight (|sin q3| > 0.1), wrist centre well off the base axis."""
    joints = []
    d4 = kin.model.ur_type.d[3]
    while len(joints) < count:
        q = rng.uniform(-np.asarray(LIMITS), np.asarray(LIMITS))
        if abs(math.sin(q[4])) < 0.1 or abs(math.sin(q[2])) < 0.1:
            continue
        pose = kin.forward_tool0(q)
        wrist = pose[:3, 3] - kin.model.ur_type.d[5] * pose[:3, 2]
        if math.hypot(wrist[0], wrist[1]) < abs(d4) + 0.02:
            continue
        joints.append(q)
    return joints


def round_trip_errors(kin: URKinematics, seed: int, count: int = POSES_PER_TYPE) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    position_err = angle_err = 0.0
    for q in reachable_joints(kin, rng, count):
        pose = kin.forward(q)
        solution = kin.solve(pose[:3, 3], pose[:3, :3], q + rng.normal(0.0, 0.3, 6))
        back = kin.forward(solution)
        position_err = max(position_err, float(np.abs(back[:3, 3] - pose[:3, 3]).max()))
        angle_err = max(angle_err, rotation_angle_between(back[:3, :3], pose[:3, :3]))
    return position_err, angle_err


def test_every_type_has_the_published_table():
    assert set(PUBLISHED_CHAIN) <= set(ur_types.UR_TYPES)
    for name, (d1, a2, a3, d4, y5, d6) in PUBLISHED_CHAIN.items():
        t = get_ur_type(name)
        assert t.d == pytest.approx((d1, 0, 0, d4, -y5, d6), abs=1e-15), name
        assert t.a == pytest.approx((0, a2, a3, 0, 0, 0), abs=1e-15), name
        assert t.alpha == pytest.approx((math.pi / 2, 0, 0, math.pi / 2, -math.pi / 2, 0), abs=1e-15), name
    # The issue's UR5e numbers, and the slower big-arm base and shoulder (joint_limits.yaml: 120 deg/s).
    ur5e = get_ur_type("ur5e")
    assert (ur5e.d[0], ur5e.a[2], ur5e.d[3], ur5e.d[4], ur5e.d[5]) == pytest.approx((0.1625, -0.3922, 0.1333, 0.0997, 0.0996))
    for name in ("ur10", "ur10e", "ur16e"):
        assert get_ur_type(name).max_velocity_rad_s[:2] == pytest.approx((math.radians(120),) * 2)
    assert get_ur_type("ur3e").max_velocity_rad_s[3:] == pytest.approx((math.radians(360),) * 3)


@pytest.mark.parametrize("name", sorted(PUBLISHED_CHAIN))
def test_ur_descriptions_own_file_reproduces_the_nominal_table(tmp_path, name):
    """ur_description's default kinematics, loaded as a calibration file, is the nominal arm
    (to the 2e-10 rad by which its pi/2 is rounded)."""
    model = load_calibration(write(tmp_path, published_document(name)), name)
    assert model.calibrated and model.calibration_hash == f"calib_{name}"
    calibrated = URKinematics(0.215, LIMITS, model=model)
    nominal = URKinematics(0.215, LIMITS, model=ur_types.nominal_model(name))
    q = np.random.default_rng(1).uniform(-math.pi, math.pi, (200, 6))
    assert np.abs(calibrated.forward_tool0_batch(q) - nominal.forward_tool0_batch(q)).max() < 1e-9


@pytest.mark.parametrize("name", sorted(PUBLISHED_CHAIN))
def test_fk_ik_round_trip_to_1e_9_for_every_type(name):
    kin = URKinematics(0.215, LIMITS, model=ur_types.nominal_model(name))
    position_err, angle_err = round_trip_errors(kin, seed=7)
    assert position_err < 1e-9 and angle_err < 1e-9, (name, position_err, angle_err)


def test_the_ur5e_table_moves_the_tcp_like_the_issue_says():
    """The CB3 table on a UR5e puts the TCP centimetres off: the two types really differ."""
    ur5, ur5e = URKinematics(0.215, LIMITS), URKinematics(0.215, LIMITS, model=ur_types.nominal_model("ur5e"))
    q = URKinematics(0.215, LIMITS).solve_top_down([-0.5, 0.0, 0.05], 0.0, ExecutorConfig().home)
    gap = ur5e.tcp_position(q) - ur5.tcp_position(q)
    assert np.linalg.norm(gap) > 0.04


@pytest.mark.parametrize("name", ["ur5", "ur5e", "ur10e", "ur3e"])
def test_a_calibration_file_changes_fk_and_ik_still_round_trips(tmp_path, name):
    model = load_calibration(write(tmp_path, perturbed_calibration(name, seed=3)), name)
    nominal = URKinematics(0.215, LIMITS, model=ur_types.nominal_model(name))
    calibrated = URKinematics(0.215, LIMITS, model=model)
    q = np.random.default_rng(2).uniform(-math.pi, math.pi, (50, 6))
    shift = np.linalg.norm(calibrated.forward_tool0_batch(q)[:, :3, 3] - nominal.forward_tool0_batch(q)[:, :3, 3], axis=1)
    assert 5e-4 < shift.max() < ur_types.MAX_CALIBRATION_DEVIATION_M
    # FK really is the calibrated chain: the plain product of its entries.
    segments = model.segments()
    for row in q[:5]:
        assert np.abs(calibrated.forward_tool0(row) - ur_types.chain_forward(segments, row)).max() < 1e-12
    position_err, angle_err = round_trip_errors(calibrated, seed=11, count=150)
    assert position_err < 1e-9 and angle_err < 1e-9, (position_err, angle_err)


def test_calibrated_top_down_grasp_pose_is_exact(tmp_path):
    model = load_calibration(write(tmp_path, perturbed_calibration("ur5e", seed=5)), "ur5e")
    kin = URKinematics(0.215, LIMITS, 0.06, elbow_up=True, model=model)
    for x, y, yaw in [(-0.5, 0.0, 0.0), (-0.35, 0.15, 1.0), (-0.65, -0.2, -2.0)]:
        q = kin.solve_top_down([x, y, 0.03], yaw, ExecutorConfig().home)
        pose = kin.forward(q)
        assert np.abs(pose[:3, 3] - [x, y, 0.03]).max() < 1e-9
        assert pose[2, 2] == pytest.approx(-1.0, abs=1e-9)


def test_the_setting_reaches_the_arm_through_the_cell_config(tmp_path):
    path = write(tmp_path, perturbed_calibration("ur5e", seed=4))
    cell = CellConfig.from_parameters({**BUILTIN_SIM_CELL, "ur_type": "UR5e", "ur_calibration_file": str(path)})
    assert (cell.ur_type, cell.ur_calibration_file) == ("ur5e", str(path))
    kin = URKinematics.for_cell(cell, LIMITS)
    assert kin.model.calibrated and kin.model.name == "ur5e" and kin.tool_length_m == cell.tool_length
    assert load_cell_config().ur_type == "ur5" and load_cell_config().ur_calibration_file == ""
    assert URKinematics.for_cell(load_cell_config(), LIMITS).model.describe() == "ur5 (nominal kinematics)"


def test_unknown_ur_type_is_refused_with_the_known_ones():
    with pytest.raises(RobotModelError, match=r"unknown ur_type 'ur7e'.*ur3, ur5, ur10, ur3e, ur5e, ur10e, ur16e"):
        CellConfig.from_parameters({**BUILTIN_SIM_CELL, "ur_type": "ur7e"})
    with pytest.raises(RobotModelError, match="unknown ur_type"):
        robot_model("cb3")


def test_big_arms_refuse_a_joint_speed_above_their_base_and_shoulder_limit():
    cell = dataclasses.replace(load_cell_config(), ur_type="ur10e")

    class NoBackend:
        pass

    with pytest.raises(ValueError, match=r"joint_velocity_limit 3.14159 rad/s exceeds the ur10e's slowest joint limit "
                                         r"2.094395 rad/s \(120 deg/s\); set joint_velocity_limit <= 2.094395"):
        Arm(NoBackend(), cell, ExecutorConfig())
    Arm(NoBackend(), cell, ExecutorConfig(joint_velocity_limit=2.094395))
    Arm(NoBackend(), dataclasses.replace(cell, ur_type="ur5e"), ExecutorConfig())


def _without(document: dict, *keys) -> dict:
    broken = yaml.safe_load(yaml.safe_dump(document))
    node = broken
    for key in keys[:-1]:
        node = node[key]
    del node[keys[-1]]
    return broken


def _with(document: dict, value, *keys) -> dict:
    broken = yaml.safe_load(yaml.safe_dump(document))
    node = broken
    for key in keys[:-1]:
        node = node[key]
    node[keys[-1]] = value
    return broken


def test_malformed_calibration_files_are_refused_naming_file_and_key(tmp_path):
    good = perturbed_calibration("ur5e")
    cases = [
        (_without(good, "kinematics", "wrist_2", "pitch"), r"kinematics.wrist_2 lacks pitch"),
        (_without(good, "kinematics", "forearm"), r"kinematics.forearm is missing or not a mapping"),
        (_with(good, "0.1 m", "kinematics", "shoulder", "z"), r"kinematics.shoulder.z must be a finite number, got '0.1 m'"),
        (_with(good, float("nan"), "kinematics", "wrist_3", "yaw"), r"kinematics.wrist_3.yaw must be a finite number"),
        (_with(good, 12345, "kinematics", "hash"), r"kinematics.hash must be a string"),
        ({"shoulder": good["kinematics"]["shoulder"]}, r"no 'kinematics' mapping at the top level"),
        ("kinematics: [1, 2\n", r"is not valid YAML"),
    ]
    for i, (document, message) in enumerate(cases):
        path = write(tmp_path, document, f"bad_{i}.yaml")
        with pytest.raises(RobotModelError, match=message) as error:
            load_calibration(path, "ur5e")
        assert str(path) in str(error.value)
    with pytest.raises(RobotModelError, match=r"ur_calibration_file '.*missing.yaml': no such file"):
        robot_model("ur5e", str(tmp_path / "missing.yaml"))


def test_a_calibration_of_another_type_is_refused(tmp_path):
    path = write(tmp_path, published_document("ur10e"))
    with pytest.raises(RobotModelError, match=r"tool0 .* m from a nominal ur5e's .* this file is for another ur_type"):
        load_calibration(path, "ur5e")


def test_unreachable_targets_still_say_why():
    kin = URKinematics(0.215, LIMITS, model=ur_types.nominal_model("ur3e"))
    with pytest.raises(IKError, match="out of reach"):
        kin.solve([-0.9, 0.0, 0.1], top_down_rotation(0.0), ExecutorConfig().home)
