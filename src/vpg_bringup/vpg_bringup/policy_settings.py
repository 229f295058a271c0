"""Which policy a run uses, for either backend: method names, the shipped weights of each method,
and the settings a checkpoint was trained with, which testing must use too.

The graph backend hands these to policy_node as parameters (``launch_parameters``); the in-process
backend builds the same ``PolicyConfig`` from them (``checkpoint_config``), so a model is tested
alike on both paths.
"""
from __future__ import annotations

import pathlib
from typing import Optional

METHODS = ("vpg", "grasping-only", "reactive")
# ``vpg`` command spellings -> vpg_policy.config.PolicyConfig.method.
METHOD_NAMES = {"vpg": "vpg", "grasping-only": "grasping_only", "reactive": "reactive"}
SHIPPED_WEIGHTS = {"vpg": "weights/vpg_default.pt", "grasping-only": "weights/grasping_only.pt",
                   "reactive": "weights/reactive.pt"}
# Action-selection settings a checkpoint was trained with, which testing must use too.
TESTED_SETTINGS = ("use_object_mask", "mask_height_m", "mask_dilation_m", "grasp_top_layer_m",
                   "single_object_grasps", "jaw_opening_m", "jaw_pad_width_m", "jaw_grasp_depth_m",
                   "jaw_colour_tolerance")


def repo_root() -> pathlib.Path:
    from vpg_perception.cell_config import find_config_dir
    return find_config_dir().parent


def policy_defaults() -> dict:
    """The parameters policy_node sees in the simulated graph: the cell geometry and gripper from
    config/sim_cell.yaml's ``/**``, then config/policy.yaml's policy_node section."""
    from vpg_perception.cell_config import find_config_dir
    from vpg_policy.config import policy_parameters
    return policy_parameters(find_config_dir())


def default_weights(method: str) -> pathlib.Path:
    """The shipped weights of ``method``: config/policy.yaml ``weights`` for vpg, else weights/<method>.pt
    (relative paths are taken from the repository root)."""
    name = policy_defaults().get("weights") if method == "vpg" else ""
    path = pathlib.Path(name or SHIPPED_WEIGHTS[method])
    return path if path.is_absolute() else repo_root() / path


def existing_weights(weights: Optional[pathlib.Path], method: str) -> pathlib.Path:
    """``weights``, or the method's shipped weights; FileNotFoundError when the file is not there."""
    path = weights or default_weights(method)
    if not path.is_file():
        raise FileNotFoundError(f"weights file {path} does not exist: train first or pass --weights")
    return path


def make_policy_config(method: str, seed: int, overrides: Optional[dict] = None):
    """PolicyConfig from config/policy.yaml's policy_node section, the method, seed and overrides."""
    from vpg_policy.config import PolicyConfig
    values = {k: v for k, v in policy_defaults().items() if k not in ("method", "seed")}
    values.update(overrides or {})
    values["method"] = METHOD_NAMES.get(method, method)
    values["seed"] = seed
    return PolicyConfig.from_mapping(values)


def checkpoint_config(weights: pathlib.Path, method: str, overrides: Optional[dict] = None):
    """PolicyConfig stored in ``weights`` (CPU), test-time settings it lacks from the config files,
    then ``overrides`` (test-time settings to try, e.g. the colour rule); ValueError when it was
    trained for another method, CheckpointError when it cannot be read."""
    from vpg_policy.checkpoint import read_checkpoint
    from vpg_policy.config import PolicyConfig
    stored = read_checkpoint(weights)["config"]
    if stored.get("method") != METHOD_NAMES[method]:
        raise ValueError(f"{weights} holds a {stored.get('method')} policy, not {METHOD_NAMES[method]}: "
                         "pass --method to match, or other --weights")
    # A test-time setting the checkpoint does not store comes from the config files, as policy_node
    # takes it from its parameter files on the graph path.
    defaults = {k: v for k, v in policy_defaults().items() if k in TESTED_SETTINGS}
    return PolicyConfig.from_mapping({**defaults, **stored, **(overrides or {}), "device": "cpu"})


def launch_parameters(weights: pathlib.Path, method: str, overrides: Optional[dict] = None) -> list[str]:
    """policy_node parameters (``node:name=value``) that test ``weights`` as the in-process path does."""
    config = checkpoint_config(weights, method, overrides)
    params = [f"policy_node:method={method}", "policy_node:training=false",
              f"policy_node:weights={weights.resolve()}"]
    params += [f"policy_node:{k}={str(v).lower() if isinstance(v, bool) else v}"
               for k, v in config.as_dict().items() if k in TESTED_SETTINGS]
    return params
