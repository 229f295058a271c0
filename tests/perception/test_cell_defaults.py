"""The one built-in copy of the cell parameters: equal to config/sim_cell.yaml's "/**" section, and
everything a node declares from it is given by both cell files, so a node on the real cell never
runs on a sim value."""
import pytest
import yaml

from conftest import CONFIG
from vpg_perception.cell_config import BUILTIN_SIM_CELL, SHARED_SECTION, builtin_cell_parameters


def shared_section(name):
    return yaml.safe_load((CONFIG / name).read_text())[SHARED_SECTION]["ros__parameters"]


def test_builtin_fallback_is_the_sim_cell_yaml_shared_section():
    assert BUILTIN_SIM_CELL == shared_section("sim_cell.yaml")


def test_real_cell_gives_every_shared_parameter():
    assert set(shared_section("real_cell.yaml")) == set(BUILTIN_SIM_CELL)


def test_jaw_geometry_is_shared_and_the_cells_keep_their_values():
    sim, real = shared_section("sim_cell.yaml"), shared_section("real_cell.yaml")
    jaw = ("gripper_open_width_m", "grasp_depth_m", "finger_pad_width_m")
    assert [sim[k] for k in jaw] == [0.08, 0.03, 0.03]
    assert [real[k] for k in jaw] == [0.1, 0.04, 0.03]
    for name in ("sim_cell.yaml", "real_cell.yaml"):
        # A node section would beat "/**" for one node only and split the jaw again.
        document = yaml.safe_load((CONFIG / name).read_text())
        for section, body in document.items():
            if section != SHARED_SECTION:
                assert not set(jaw) & set(body["ros__parameters"]), (name, section)


def test_builtin_parameters_are_copies_without_use_sim_time():
    everything = builtin_cell_parameters()
    assert "use_sim_time" not in everything
    assert everything == {k: v for k, v in BUILTIN_SIM_CELL.items() if k != "use_sim_time"}
    everything["workspace"][0] = 99.0
    assert BUILTIN_SIM_CELL["workspace"][0] == -0.724
    assert list(builtin_cell_parameters(["tool_length", "workspace"])) == ["tool_length", "workspace"]
    with pytest.raises(KeyError, match="camera_fov"):
        builtin_cell_parameters(["camera_fov"])


def test_sim_node_declares_the_builtin_values():
    from vpg_sim_bridge.node_params import SHARED_PARAMETERS, shared_defaults

    sim = shared_section("sim_cell.yaml")
    assert shared_defaults() == {name: sim[name] for name in SHARED_PARAMETERS}
