"""The policy in one process: policy_node's core (``vpg_policy.policy_core.PolicyCore``) fed
directly, as the node feeds it: heightmap -> Q maps -> ``action_selection.select_action``
(epsilon-greedy while training, optional object mask) -> after the step, one
``Trainer.train_step`` (the executed sample and one prioritised replay). No ROS.
"""
from __future__ import annotations

import logging
import pathlib
from typing import Callable, Optional

import numpy as np

from vpg_bringup.episode import EpisodeStep

LOG = logging.getLogger(__name__)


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
    ``learn_from_failures``: a primitive the executor refused or that failed while moving (say a
    grasp blocked on the way down) is learnt as a failure (no grasp, no change, reward 0) instead
    of being dropped as the graph's policy_node does (the executor publishes no Transition then),
    so the policy learns to stop choosing it. ``test_learning``: ``learn`` takes one step on the
    executed sample only (``Trainer.test_step``, the original's test protocol) instead of a
    training step with replay. It is an ``episode.Agent``.
    """

    def __init__(self, config, weights: Optional[pathlib.Path] = None, checkpoint_dir: Optional[pathlib.Path] = None,
                 resume: bool = False, reuse_forward: bool = True, learn_from_failures: bool = True,
                 test_learning: bool = False):
        from vpg_perception.cell_config import find_config_dir
        from vpg_policy.config import heightmap_size_px, policy_parameters
        from vpg_policy.policy_core import PolicyCore
        size = heightmap_size_px(policy_parameters(find_config_dir()))
        self.core = PolicyCore(config, size, 16, str(weights) if weights else "",
                               str(checkpoint_dir) if checkpoint_dir else "", resume)
        self.reuse_forward = reuse_forward
        self.learn_from_failures = learn_from_failures
        self.test_learning = test_learning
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

    def observe(self, hm, cell: str = "") -> None:
        """Hand a heightmap (``HeightmapData``) of ``cell`` to the core, as heightmap_callback does."""
        self.core.add_heightmap(hm.stamp_ns, hm.color, hm.height, hm.workspace, hm.resolution, cell=cell)

    def choose(self, hm, explore: bool, cell: str = ""):
        """An ``ActionChoice`` on ``hm`` (greedy unless ``explore``), as select_callback does."""
        self.observe(hm, cell)
        return self.core.decide(explore, (), 0.0, cell).choice

    def learn(self, step: EpisodeStep, choice, cell: str = "") -> object:
        """Rebuild the sample from the two heightmap stamps (as transition_callback) and train."""
        if not (step.ok or self.learn_from_failures):
            return None
        self.observe(step.after, cell)
        transition = self.core.transition_from_stamps(step.before.stamp_ns, step.after.stamp_ns, choice.primitive,
                                                      choice.row, choice.col, choice.rotation, step.reward,
                                                      step.grasp_success, step.change_detected, cell=cell)
        self.last_train = (self.core.test_learn if self.test_learning else self.core.train)(transition)
        return self.last_train

    def for_cell(self, cell: str, checkpoint_every: int = 0) -> "CellAgent":
        """The ``episode.Agent`` of one of several cells that this policy learns from at once."""
        return CellAgent(self, cell, checkpoint_every)


class CellAgent:
    """One cell's view of a learner shared by several cells (``vpg train --inprocess --cells N``):
    its heightmaps go under its own name, as policy_node keeps each cell's, since every cell's
    simulated clock starts at 0 and stamps alone would mix the cells' frames. The learner is saved
    every ``checkpoint_every`` of its training steps, whichever cell made them (0: never here)."""

    def __init__(self, policy: InProcessPolicy, cell: str, checkpoint_every: int = 0):
        self.policy, self.cell, self.checkpoint_every = policy, cell, checkpoint_every
        self.last_train = None  # this cell's last step (the policy's may be another cell's)

    def reset_weights(self) -> str:
        raise RuntimeError("a learner shared by several cells is not reset by one of them")

    def choose(self, hm, explore: bool):
        return self.policy.choose(hm, explore, self.cell)

    def learn(self, step: EpisodeStep, choice) -> object:
        result = self.last_train = self.policy.learn(step, choice, self.cell)
        if result is not None and self.checkpoint_every and result.iteration % self.checkpoint_every == 0:
            self.policy.save()
        return result


def export_weights(checkpoint: pathlib.Path, out: pathlib.Path) -> pathlib.Path:
    """A small copy of ``checkpoint`` for shipping: weights, optimiser and iteration, no replay."""
    from vpg_policy.checkpoint import load_checkpoint, read_checkpoint, save_checkpoint
    from vpg_policy.config import PolicyConfig
    from vpg_policy.trainer import Trainer
    payload = read_checkpoint(checkpoint)
    trainer = Trainer(PolicyConfig.from_mapping({**payload["config"], "device": "cpu"}))
    load_checkpoint(trainer, checkpoint, resume=True)
    return save_checkpoint(trainer, out, include_replay=False)
