"""config/policy.yaml and the node's declared defaults agree, and every key is a real parameter;
the jaw of the grasp check is the cell's (the executor's), on the sim cell and on the real one."""
import pytest

from conftest import CONFIG
from vpg_executor.config import ExecutorConfig, executor_parameters
from vpg_perception.cell_config import BUILTIN_SIM_CELL
from vpg_policy.config import (CELL_JAW_PARAMETERS, PolicyConfig, field_defaults, heightmap_size_px,
                               policy_parameters)

import yaml


def test_policy_yaml_matches_the_node_defaults():
    from vpg_policy.policy_node import NODE_PARAMETERS

    params = yaml.safe_load((CONFIG / "policy.yaml").read_text())["policy_node"]["ros__parameters"]
    defaults = {**field_defaults(BUILTIN_SIM_CELL), **NODE_PARAMETERS}
    # The jaw follows the cell file; set here it would hold on every cell.
    assert set(params) == set(defaults) - set(CELL_JAW_PARAMETERS)
    for name, value in params.items():
        assert value == defaults[name], name
    assert PolicyConfig.from_mapping(params) == PolicyConfig()


def test_sim_cell_policy_parameters_keep_todays_jaw():
    params = policy_parameters(CONFIG)
    config = PolicyConfig.from_mapping(params)
    assert config == PolicyConfig()
    assert (config.jaw_opening_m, config.jaw_grasp_depth_m, config.jaw_pad_width_m) == (0.08, 0.03, 0.03)
    executor = ExecutorConfig.from_parameters(executor_parameters(CONFIG))
    assert (executor.gripper_open_width_m, executor.grasp_depth_m) == (0.08, 0.03)
    assert heightmap_size_px(params) == 224


def test_real_cell_policy_follows_the_real_executor_jaw():
    params = policy_parameters(CONFIG, "real_cell.yaml")
    config = PolicyConfig.from_mapping(params)
    executor = ExecutorConfig.from_parameters(executor_parameters(CONFIG, "real_cell.yaml"))
    assert (executor.gripper_open_width_m, executor.grasp_depth_m) == (0.1, 0.04)
    assert config.jaw_opening_m == executor.gripper_open_width_m
    assert config.jaw_grasp_depth_m == executor.grasp_depth_m
    assert config.jaw_pad_width_m == 0.03
    assert params["workspace"] == [0.3, 0.748, -0.224, 0.224, -0.255, -0.1]
    assert heightmap_size_px(params) == 224
    # Everything else is policy.yaml's, as on the sim cell.
    sim = PolicyConfig.from_mapping(policy_parameters(CONFIG))
    assert {k: v for k, v in vars(config).items() if k not in CELL_JAW_PARAMETERS} == \
        {k: v for k, v in vars(sim).items() if k not in CELL_JAW_PARAMETERS}


def test_a_stored_jaw_still_loads_and_wins_over_the_cell():
    # Checkpoints store PolicyConfig dicts with the jaw_* names (vpg evaluate tests with them).
    stored = {**PolicyConfig().as_dict(), "jaw_opening_m": 0.1, "jaw_grasp_depth_m": 0.04}
    config = PolicyConfig.from_mapping({**policy_parameters(CONFIG), **stored})
    assert (config.jaw_opening_m, config.jaw_grasp_depth_m) == (0.1, 0.04)


def test_a_non_square_grid_is_refused_with_the_fix():
    with pytest.raises(ValueError, match="square"):
        heightmap_size_px({"workspace": [0.0, 0.4, 0.0, 0.2, 0.0, 0.1], "heightmap_resolution": 0.002})
    with pytest.raises(KeyError, match="finger_pad_width_m"):
        field_defaults({"gripper_open_width_m": 0.08, "grasp_depth_m": 0.03})
