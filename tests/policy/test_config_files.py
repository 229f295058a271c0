"""config/policy.yaml and the node's declared defaults agree, and every key is a real parameter."""
import dataclasses

from vpg_perception.cell_config import find_config_dir
from vpg_policy.config import PolicyConfig

import yaml


def test_policy_yaml_matches_the_node_defaults():
    from vpg_policy.policy_node import NODE_PARAMETERS

    params = yaml.safe_load((find_config_dir() / "policy.yaml").read_text())["policy_node"]["ros__parameters"]
    defaults = {**{f.name: f.default for f in dataclasses.fields(PolicyConfig)}, **NODE_PARAMETERS}
    assert set(params) == set(defaults)
    for name, value in params.items():
        assert value == defaults[name], name
    assert PolicyConfig.from_mapping(params) == PolicyConfig()
