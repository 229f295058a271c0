"""Clearing-the-table episodes in one process: the policy library acting on ``InProcessCell``.

The same steps as the graph path (run_loop.run_episode through policy_node and executor_node):
heightmap -> Q maps (``vpg_policy.trainer.Trainer.predict``) -> ``action_selection.select_action``
(epsilon-greedy while training, optional object mask) -> primitive -> reward -> in training one
``Trainer.train_step`` (the executed sample and one prioritised replay), with the lead's
EpisodeTracker deciding when a run ends. No ROS: a step costs physics, a render and the network.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import pathlib
import time
from typing import Callable, Optional

import numpy as np

from vpg_bringup.episode import EpisodeTracker, RunRecord, StepOutcome
from vpg_bringup.inprocess_cell import CellAction, CellStep, InProcessCell

LOG = logging.getLogger(__name__)
# ``vpg`` command spellings -> vpg_policy.config.PolicyConfig.method.
METHOD_NAMES = {"vpg": "vpg", "grasping-only": "grasping_only", "reactive": "reactive"}


def policy_defaults() -> dict:
    """policy_node's parameters from config/policy.yaml (empty when the file is absent)."""
    from vpg_perception.cell_config import find_config_dir, read_node_parameters
    path = find_config_dir() / "policy.yaml"
    return read_node_parameters(path, "policy_node") if path.is_file() else {}


def make_policy_config(method: str, seed: int, overrides: Optional[dict] = None):
    """PolicyConfig from config/policy.yaml's policy_node section, the method, seed and overrides."""
    from vpg_policy.config import PolicyConfig
    values = {k: v for k, v in policy_defaults().items() if k not in ("method", "seed")}
    values.update(overrides or {})
    values["method"] = METHOD_NAMES.get(method, method)
    values["seed"] = seed
    return PolicyConfig.from_mapping(values)


class _ForwardCache:
    """Keeps the last two forward passes keyed by the identity of their input arrays.

    The VPG target of a transition needs Q(s') and the next action needs Q(s') too; the original
    runs that forward pass once, and so does this (the Q maps then lag the last SGD steps by one
    update, as in the original). Only enabled while training with ``reuse_forward``.
    """

    def __init__(self, predict: Callable):
        self._predict = predict
        self._entries: list[tuple[np.ndarray, np.ndarray, dict]] = []

    def __call__(self, color_hm: np.ndarray, height_hm: np.ndarray) -> dict:
        for color, height, maps in self._entries:
            if color is color_hm and height is height_hm:
                return maps
        maps = self._predict(color_hm, height_hm)
        self._entries = [(color_hm, height_hm, maps), *self._entries[:1]]
        return maps

    def clear(self) -> None:
        self._entries = []


class InProcessPolicy:
    """policy_node's core (``vpg_policy.policy_core.PolicyCore``) fed directly, as the node feeds it.

    ``weights``: checkpoint loaded at start and restored by ``reset_weights`` (testing);
    ``checkpoint_dir``: where ``save`` writes latest.pt; ``resume``: start from that latest.pt.
    ``reuse_forward``: share the Q(s') forward pass of a training target with the next action
    choice (see _ForwardCache); off for greedy testing (nothing learns there anyway).
    """

    def __init__(self, config, weights: Optional[pathlib.Path] = None, checkpoint_dir: Optional[pathlib.Path] = None,
                 resume: bool = False, reuse_forward: bool = True):
        from vpg_perception.cell_config import load_cell_config
        from vpg_policy.policy_core import PolicyCore
        size = load_cell_config().grid_shape[0]
        self.core = PolicyCore(config, size, 16, str(weights) if weights else "",
                               str(checkpoint_dir) if checkpoint_dir else "", resume)
        self.reuse_forward = reuse_forward
        self._install_cache()
        self.last_train = None

    def _install_cache(self) -> None:
        trainer = self.core.trainer
        if self.reuse_forward and not isinstance(trainer.predict, _ForwardCache):
            trainer.predict = _ForwardCache(trainer.predict)

    @property
    def config(self):
        return self.core.config

    @property
    def trainer(self):
        return self.core.trainer

    def reset_weights(self) -> str:
        """Testing protocol: back to the checkpoint before each run (PolicyCore.reset_weights)."""
        message = self.core.reset_weights()
        self._install_cache()
        if isinstance(self.core.trainer.predict, _ForwardCache):
            self.core.trainer.predict.clear()
        return message

    def save(self) -> pathlib.Path:
        return self.core.save()

    def observe(self, hm) -> None:
        """Hand a heightmap (``HeightmapData``) to the core, as heightmap_callback does."""
        self.core.add_heightmap(hm.stamp_ns, hm.color, hm.height, hm.workspace, hm.resolution)

    def choose(self, hm, explore: bool):
        """An ``ActionChoice`` on ``hm`` (greedy unless ``explore``), as select_callback does."""
        self.observe(hm)
        return self.core.decide(explore, (), 0.0).choice

    def learn(self, step: CellStep, choice) -> object:
        """Rebuild the sample from the two heightmap stamps (as transition_callback) and train."""
        self.observe(step.after)
        transition = self.core.transition_from_stamps(step.before.stamp_ns, step.after.stamp_ns, choice.primitive,
                                                      choice.row, choice.col, choice.rotation, step.reward,
                                                      step.grasp_success, step.change_detected)
        self.last_train = self.core.train(transition)
        return self.last_train


def action_of(choice) -> CellAction:
    return CellAction(int(choice.primitive), int(choice.row), int(choice.col), int(choice.rotation),
                      float(choice.angle_rad), float(choice.grasp_depth_m))


def run_episode(cell: InProcessCell, policy: InProcessPolicy, scenario: str, num_objects: int, test_case: str,
                seed: int, explore: bool, train: bool, reset_weights: bool, max_no_change: int = 10,
                max_actions: int | None = None, learn_from_failures: bool = True,
                on_step: Callable | None = None) -> RunRecord:
    """One run, as ``run_loop.run_episode`` but in-process; ``train`` learns after every action.

    ``learn_from_failures``: a primitive the executor refused or that failed while moving (say a
    grasp blocked on the way down) is learnt as a failure (no grasp, no change, reward 0) instead
    of being dropped as the graph's policy_node does (the executor publishes no Transition then),
    so the policy learns to stop choosing it.
    ``on_step(record, outcome, step, choice)`` is called after each action.
    """
    started = time.monotonic()
    if reset_weights:
        policy.reset_weights()
    n = cell.reset(num_objects, test_case, seed)
    record = RunRecord(scenario=scenario, seed=seed, num_objects=n, objects_left=n)
    tracker = EpisodeTracker(record, max_no_change=max_no_change, max_actions=max_actions)
    while not tracker.done():
        choice = policy.choose(cell.observe(), explore)
        step = cell.step(action_of(choice))
        outcome = StepOutcome(primitive=choice.primitive, grasp_success=step.grasp_success,
                              change_detected=step.change_detected, reward=step.reward,
                              objects_left=step.objects_left, explored=choice.explored, q_value=choice.q_value,
                              ok=step.ok, message=step.message)
        if train and (step.ok or learn_from_failures):
            policy.learn(step, choice)
        tracker.add(outcome)
        if on_step is not None:
            on_step(record, outcome, step, choice)
        if not step.ok:
            LOG.info("%s seed %d: action %d failed: %s", scenario, seed, record.actions, step.message)
    record.wall_time_s = time.monotonic() - started
    return record


@dataclasses.dataclass
class StepLog:
    """One action as the training log writes it (train_cli's row plus the learner's figures)."""

    iteration: int
    episode: int
    primitive: int
    grasp_success: bool
    change_detected: bool
    reward: float
    explored: bool
    q_value: float
    ok: bool
    wall_s: float
    row: int = 0
    col: int = 0
    rotation: int = 0
    objects_left: int = 0
    td_loss: float = math.nan
    label: float = math.nan
