"""The policy's single source of configuration (CleanRL style: one dataclass, a docstring per field).

``policy_node`` fills it from its ROS parameters (``config/policy.yaml`` overlaid on the cell's
``/**`` section, whose jaw becomes the ``jaw_*`` fields: ``CELL_JAW_PARAMETERS``); the library, the
bench and the tests build it directly. ``policy_parameters`` gives the in-process code the values
the node would see. Defaults are the paper's wherever the paper gives one, the jaw the sim cell's.
"""
from __future__ import annotations

import dataclasses
import os
import pathlib
from typing import Any, Mapping

from vpg_perception.cell_config import BUILTIN_SIM_CELL, Workspace, read_node_parameters
from vpg_perception.task import Primitive

from .push_reward import PUSH_REWARDS

NETWORKS = ("fast", "densenet")
METHODS = ("vpg", "reactive", "grasping_only")
# PolicyConfig jaw field -> the shared cell parameter ("/**") it defaults to: the executor's own
# opening and grasp depth, so the grasp check judges the jaw that will really close. Checkpoints
# store the jaw_* names, and `vpg evaluate` sets them to test a model with its training jaw.
CELL_JAW_PARAMETERS = {"jaw_opening_m": "gripper_open_width_m", "jaw_pad_width_m": "finger_pad_width_m",
                       "jaw_grasp_depth_m": "grasp_depth_m"}
# The shared cell parameters policy_node declares: the heightmap grid (its size fixes the network
# input before the first heightmap arrives) and the jaw.
CELL_PARAMETERS = ("workspace", "heightmap_resolution", *CELL_JAW_PARAMETERS.values())


@dataclasses.dataclass
class PolicyConfig:
    network: str = "fast"
    """``fast``: the small CPU FCN (default); ``densenet``: the paper's DenseNet-121 trunks at 640x640."""
    method: str = "vpg"
    """``vpg``: push + grasp Q-learning; ``reactive``: push/grasp FCNs supervised on change/success;
    ``grasping_only``: one grasp FCN supervised on grasp success (the paper's baselines)."""
    num_rotations: int = 16
    """Rotated Q maps per primitive; rotation i has angle i * 2 pi / num_rotations (rad)."""
    discount: float = 0.5
    """Future discount gamma of the Q-learning target r + gamma * max Q(s')."""
    learning_rate: float = 1e-3
    """SGD learning rate. The paper's 1e-4 suits its ImageNet-pretrained DenseNet; the from-scratch
    ``fast`` net learned nothing in 200 steps at 1e-4 and was solid at 1e-3 (1e-2 unstable), see
    docs/benchmarks.md; set 1e-4 for ``densenet``."""
    momentum: float = 0.9
    """SGD momentum (the paper's)."""
    weight_decay: float = 2e-5
    """SGD weight decay (the paper's)."""
    explore_start: float = 0.5
    """Probability of a random primitive at iteration 0 (training exploration)."""
    explore_end: float = 0.1
    """Floor of the exploration probability."""
    explore_decay: float = 0.9998
    """Per-iteration factor: epsilon = max(explore_start * explore_decay**iteration, explore_end)."""
    use_object_mask: bool = False
    """Act only on cells at or near objects (height above ``mask_height_m``, dilated)."""
    mask_height_m: float = 0.01
    """Height above the table (m) that counts as an object for the mask."""
    mask_dilation_m: float = 0.05
    """Dilation of the object mask (m), so pushes may start just beside an object."""
    grasp_top_layer_m: float = 0.02
    """Grasp only cells at most this far (m) below the highest cell of the heightmap (0 = anywhere).
    Piles then come apart from the top: a grasp under another object lifts both, and two objects in
    one grasp leave the table with a single success, so the run can never count as complete."""
    single_object_grasps: bool = True
    """Skip grasps whose jaws would squeeze two objects that the heightmap shows apart (a gap along
    the closing line): the best of the 64 best grasps that pass is taken."""
    jaw_opening_m: float = BUILTIN_SIM_CELL["gripper_open_width_m"]
    """Jaw opening for that check (m); policy_node: the cell's gripper_open_width_m (the executor's)."""
    jaw_pad_width_m: float = BUILTIN_SIM_CELL["finger_pad_width_m"]
    """Finger pad width across the closing direction (m); policy_node: the cell's finger_pad_width_m."""
    jaw_grasp_depth_m: float = BUILTIN_SIM_CELL["grasp_depth_m"]
    """How far below the local top the fingertips go (m); policy_node: the cell's grasp_depth_m
    (the executor's)."""
    jaw_colour_tolerance: float = 0.0
    """Raised cells between the jaws whose chromaticities (channel / sum) differ by more than this
    are two objects, even where touching or stacked blocks show no gap in height (0 = heights only,
    the default: the colour rule relies on flat-coloured blocks, which real objects are not; with
    guarded descents a finger landing on a neighbour is a failed grasp the network learns from)."""
    push_reward: str = "changed"
    """``changed``: the paper's 0.5 for a push that changed the scene; ``in_view``: 0.5 only when the
    occupied top view (cells above ``mask_height_m``) shrank by at most ``push_loss_tolerance``, so a
    push that shoves objects out of the workspace earns nothing, and a next state with nothing in
    view bootstraps no future value (vpg method only; push_reward.py)."""
    push_loss_tolerance: float = 0.05
    """``in_view``: fraction of the occupied top view a push may lose and still be paid (one 5 cm cube
    of a 3 x 3 grid is 11 %)."""
    replay_capacity: int = 4000
    """Transitions kept for prioritised replay (oldest dropped first)."""
    replay_power: float = 2.0
    """Exponent of the power-law draw over surprise ranks (the paper's 2)."""
    huber_delta: float = 1.0
    """Huber (smooth L1) loss threshold."""
    seed: int = 1234
    """Seed of weights, exploration and replay draws."""
    device: str = "auto"
    """``cpu``, ``cuda`` or ``auto`` (CUDA when present, never required)."""
    num_threads: int = 2
    """torch intra-op threads on CPU (the target machine has 2 cores)."""

    def __post_init__(self) -> None:
        # The `vpg` command spells the baseline with a hyphen.
        self.method = self.method.replace("-", "_")
        if self.network not in NETWORKS:
            raise ValueError(f"network must be one of {NETWORKS}, got {self.network!r}")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.num_rotations < 2 or self.num_rotations % 2:
            raise ValueError(f"num_rotations must be even and >= 2 (grasps use the opposite rotation), "
                             f"got {self.num_rotations}")
        if not 0.0 <= self.discount < 1.0:
            raise ValueError(f"discount must be in [0, 1), got {self.discount}")
        if not 0.0 <= self.explore_end <= self.explore_start <= 1.0:
            raise ValueError("exploration needs 0 <= explore_end <= explore_start <= 1")
        if self.learning_rate <= 0:
            raise ValueError(f"learning_rate must be positive, got {self.learning_rate}")
        if self.push_reward not in PUSH_REWARDS:
            raise ValueError(f"push_reward must be one of {PUSH_REWARDS}, got {self.push_reward!r}")
        if not 0.0 <= self.push_loss_tolerance < 1.0:
            raise ValueError(f"push_loss_tolerance must be in [0, 1), got {self.push_loss_tolerance}")
        if self.replay_capacity < 1:
            raise ValueError(f"replay_capacity must be >= 1, got {self.replay_capacity}")

    @property
    def primitives(self) -> tuple[int, ...]:
        """Primitives this method has networks for (PUSH=0, GRASP=1)."""
        return (Primitive.GRASP,) if self.method == "grasping_only" else tuple(Primitive)

    def explore_probability(self, iteration: int) -> float:
        return max(self.explore_start * self.explore_decay ** max(iteration, 0), self.explore_end)

    def architecture(self) -> str:
        """What a checkpoint must match to be loadable into this configuration."""
        return f"{self.network}/{self.method}/r{self.num_rotations}"

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> "PolicyConfig":
        """From a flat mapping (e.g. ROS parameters); unknown keys are ignored, types coerced."""
        kwargs = {}
        for field in dataclasses.fields(cls):
            if field.name in values:
                default = field.default
                kwargs[field.name] = type(default)(values[field.name])
        return cls(**kwargs)

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def jaw_from_cell(cell: Mapping[str, Any]) -> dict[str, float]:
    """The ``jaw_*`` PolicyConfig values that the shared cell parameters ``cell`` give."""
    missing = [name for name in CELL_JAW_PARAMETERS.values() if name not in cell]
    if missing:
        raise KeyError(f"cell parameters lack {', '.join(missing)} (the jaw: \"/**\" of config/sim_cell.yaml "
                       "or config/real_cell.yaml)")
    return {field: float(cell[name]) for field, name in CELL_JAW_PARAMETERS.items()}


def field_defaults(cell: Mapping[str, Any]) -> dict[str, Any]:
    """policy_node's declared default of every PolicyConfig field: the dataclass defaults, with the
    jaw taken from the shared cell parameters ``cell``."""
    return {**{f.name: f.default for f in dataclasses.fields(PolicyConfig)}, **jaw_from_cell(cell)}


def heightmap_size_px(params: Mapping[str, Any]) -> int:
    """Side (cells) of the square heightmap that ``workspace`` and ``heightmap_resolution`` give."""
    rows, cols = Workspace.from_flat(params["workspace"]).grid_shape(float(params["heightmap_resolution"]))
    if rows != cols or rows < 1:
        raise ValueError(f"the policy needs a square heightmap; workspace {list(params['workspace'])} at "
                         f"{params['heightmap_resolution']} m gives {rows} x {cols} cells: make its x and y "
                         "spans equal")
    return rows


def policy_parameters(config_dir: str | os.PathLike, cell_file: str = "sim_cell.yaml") -> dict[str, Any]:
    """The parameters policy_node sees in the graph (``--params-file`` the cell file, then policy.yaml),
    without ROS: ``CELL_PARAMETERS`` from the cell file's ``/**`` section (also as the ``jaw_*`` fields),
    overlaid with policy.yaml's ``policy_node`` section. ``cell_file``: a name in ``config_dir`` (or a path)."""
    config_dir = pathlib.Path(config_dir)
    shared = read_node_parameters(config_dir / cell_file)
    missing = [name for name in CELL_PARAMETERS if name not in shared]
    if missing:
        raise KeyError(f"{config_dir / cell_file} lacks {', '.join(missing)} in its \"/**\" section")
    params: dict[str, Any] = {name: shared[name] for name in CELL_PARAMETERS}
    params.update(jaw_from_cell(shared))
    params.update(read_node_parameters(config_dir / "policy.yaml", "policy_node"))
    return params
