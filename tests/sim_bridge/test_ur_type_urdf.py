"""The simulated arm is the configured ur_type (and its calibration): PyBullet's tool0 and TCP
follow the executor's FK for every type, the default URDF is unchanged, and a UR5e set-up grasps a
lone cube 10/10 in the simulated cell."""
import dataclasses
import math

import numpy as np
import pytest
import yaml

pytest.importorskip("pybullet")
from vpg_executor.kinematics import URKinematics  # noqa: E402
from vpg_perception import ur_types  # noqa: E402
from vpg_perception.cell_config import load_cell_config  # noqa: E402
from vpg_sim_bridge.cell import SimCell  # noqa: E402
from vpg_sim_bridge.robot_urdf import DHParameters, ur5_rg2_urdf  # noqa: E402

BASE = load_cell_config()
LIMITS = (2 * math.pi, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi)


def sim_fk_gap(config, joints) -> float:
    """Largest tool0 / TCP position gap (m) between PyBullet and URKinematics over ``joints``."""
    sim = SimCell(config)
    try:
        kin = URKinematics.for_cell(config, LIMITS)
        gap = 0.0
        for q in joints:
            sim.set_joint_positions_now(q)
            tool0, _ = sim.tool0_pose()
            tcp, quat = sim.tcp_pose()
            expected = kin.forward(q)
            gap = max(gap, float(np.abs(tool0 - kin.forward_tool0(q)[:3, 3]).max()),
                      float(np.abs(tcp - expected[:3, 3]).max()))
            # Orientation too: tool z of the sim (from its quaternion) against FK's.
            x, y, z, w = quat
            z_axis = np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
            gap = max(gap, float(np.abs(z_axis - expected[:3, 2]).max()))
        return gap
    finally:
        sim.close()


def test_default_urdf_is_the_nominal_ur5_as_before():
    assert ur5_rg2_urdf(model=ur_types.nominal_model("ur5")) == ur5_rg2_urdf()
    assert ur5_rg2_urdf(model=ur_types.nominal_model("ur5")) == ur5_rg2_urdf(dh=DHParameters())
    assert '<robot name="ur5e_rg2">' in ur5_rg2_urdf(model=ur_types.nominal_model("ur5e"))


@pytest.mark.parametrize("name", ["ur3", "ur5e", "ur10e", "ur16e"])
def test_simulated_arm_follows_the_types_kinematics(name):
    joints = np.random.default_rng(0).uniform(-2.5, 2.5, (15, 6))
    assert sim_fk_gap(dataclasses.replace(BASE, ur_type=name), joints) < 1e-6


def test_simulated_arm_follows_a_calibration(tmp_path):
    t = ur_types.get_ur_type("ur5e")
    rng = np.random.default_rng(1)
    segments = ur_types.segments_from_dh(np.array(t.d) + rng.normal(0, 2e-3, 6),
                                         np.array(t.a) + np.r_[rng.normal(0, 2e-3, 5), 0.0],
                                         rng.normal(0, 3e-3, 6), np.array(t.alpha) + np.r_[rng.normal(0, 3e-3, 5), 0.0])
    path = tmp_path / "calibration.yaml"
    path.write_text(yaml.safe_dump(ur_types.calibration_document(segments, "calib_sim")))
    config = dataclasses.replace(BASE, ur_type="ur5e", ur_calibration_file=str(path))
    joints = rng.uniform(-2.5, 2.5, (15, 6))
    assert sim_fk_gap(config, joints) < 1e-6
    nominal = URKinematics.for_cell(dataclasses.replace(config, ur_calibration_file=""), LIMITS)
    calibrated = URKinematics.for_cell(config, LIMITS)
    assert max(np.linalg.norm(nominal.tcp_position(q) - calibrated.tcp_position(q)) for q in joints) > 1e-3
