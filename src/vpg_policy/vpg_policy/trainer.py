"""Q-learning of the push and grasp FCNs (the paper's trainer) and its supervised baselines.

- ``vpg``: target ``r + discount * max_{p, r', cell} Q(s')`` with r = 1 for a successful grasp,
  0.5 for a push that changed the scene, else 0; the future term is 0 when nothing changed and
  nothing was grasped (the scene is the same, so its value would only echo the network).
  With ``push_reward: in_view`` a push that shoves objects out of view earns 0, and an empty
  workspace has no future (push_reward.py).
- ``reactive``: push target = change detected, grasp target = grasp success (0/1), no future.
- ``grasping_only``: one grasp FCN, target = grasp success.
The loss is the Huber loss at the executed cell of the executed rotation only (a grasp also at
the 180-degree rotation: the jaws are symmetric). Each step backpropagates the executed sample,
then replays one sample drawn by surprise (replay.py), re-labelled with the current network.
"""
from __future__ import annotations

import logging
import time
from typing import Optional

import numpy as np
import torch
import torch.nn.functional as F

from vpg_perception import task
from vpg_perception.task import Primitive

from .config import PolicyConfig
from .networks import QNetwork, build_network, heightmap_tensor
from .push_reward import lost_from_view, workspace_empty
from .records import Transition, TrainStepResult
from .replay import ReplayBuffer

LOG = logging.getLogger(__name__)


def resolve_device(name: str) -> torch.device:
    """``auto`` -> CUDA when present, else CPU; ``cuda`` without a GPU falls back to CPU (logged)."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        LOG.warning("device 'cuda' requested but no CUDA device is present: using the CPU")
        return torch.device("cpu")
    if name not in ("cpu", "cuda"):
        raise ValueError(f"device must be cpu, cuda or auto, got {name!r}")
    return torch.device(name)


def immediate_reward(transition: Transition) -> float:
    """The paper's reward from the outcome flags: 1 grasp success, 0.5 push with change, else 0."""
    return task.reward(transition.primitive, transition.grasp_success, transition.change_detected)


def pixel_huber_loss(maps: torch.Tensor, row: int, col: int, label: float,
                     delta: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Summed Huber loss of ``[R, H, W]`` Q maps against ``label`` at cell (row, col) of every
    map, nothing elsewhere (the original's label weights: 1 at the executed pixel, 0 around it).
    Returns (loss, the R predicted values)."""
    q = maps[:, row, col]
    return F.smooth_l1_loss(q, torch.full_like(q, float(label)), reduction="sum", beta=delta), q


class Trainer:
    """Owns the network, its SGD optimiser, the replay buffer and the iteration count."""

    def __init__(self, config: PolicyConfig, network: Optional[QNetwork] = None, heightmap_size_px: int = 224):
        self.config = config
        self.device = resolve_device(config.device)
        if self.device.type == "cpu":
            torch.set_num_threads(max(1, config.num_threads))
        self.network = (network or build_network(config, heightmap_size_px)).to(self.device)
        self.optimizer = torch.optim.SGD(self.network.parameters(), lr=config.learning_rate,
                                         momentum=config.momentum, weight_decay=config.weight_decay)
        self.replay = ReplayBuffer(config.replay_capacity)
        self.rng = np.random.default_rng(config.seed)
        self.iteration = 0

    @torch.no_grad()
    def predict(self, color_hm: np.ndarray, height_hm: np.ndarray) -> dict[int, np.ndarray]:
        """{primitive: ``[R, H, W]`` float32} Q maps of all rotations (evaluation mode)."""
        self.network.eval()
        maps = self.network(heightmap_tensor(color_hm, height_hm, self.device))
        return {p: m.float().cpu().numpy() for p, m in maps.items()}

    def label(self, transition: Transition) -> float:
        """Regression target of ``transition`` for this method (see the module docstring)."""
        if transition.primitive not in self.network.primitives:
            raise ValueError(f"method {self.config.method} has no network for primitive {transition.primitive}")
        if self.config.method == "reactive":
            flag = transition.change_detected if transition.primitive == Primitive.PUSH else transition.grasp_success
            return 1.0 if flag else 0.0
        if self.config.method == "grasping_only":
            return 1.0 if transition.grasp_success else 0.0
        reward = immediate_reward(transition)
        if not (transition.change_detected or transition.grasp_success):
            return reward
        if self.config.push_reward == "in_view":
            cfg = self.config
            if transition.primitive == Primitive.PUSH and lost_from_view(
                    transition.height_hm, transition.next_height_hm, cfg.mask_height_m, cfg.push_loss_tolerance):
                reward = 0.0
            if workspace_empty(transition.next_height_hm, cfg.mask_height_m):
                return reward
        future = max(float(q.max()) for q in self.predict(transition.next_color_hm, transition.next_height_hm).values())
        return reward + self.config.discount * future

    def executed_rotations(self, transition: Transition) -> list[int]:
        """The executed rotation, and for a grasp also the 180-degree one (symmetric jaws)."""
        rotations = [transition.rotation]
        if transition.primitive == Primitive.GRASP:
            rotations.append((transition.rotation + self.config.num_rotations // 2) % self.config.num_rotations)
        return rotations

    def _backprop(self, transition: Transition, label: float) -> tuple[float, float]:
        """One SGD step on the Huber loss at the executed cell; returns (Q before the step, loss)."""
        rotations = self.executed_rotations(transition)
        self.network.train()
        self.optimizer.zero_grad(set_to_none=True)
        maps = self.network(heightmap_tensor(transition.color_hm, transition.height_hm, self.device), rotations)
        loss, q = pixel_huber_loss(maps[transition.primitive], transition.row, transition.col, label,
                                   self.config.huber_delta)
        loss.backward()
        self.optimizer.step()
        return float(q[0].detach()), float(loss.detach()) / len(rotations)

    def train_step(self, transition: Transition) -> TrainStepResult:
        """Learn from one executed transition plus one replayed sample; the iteration count grows by 1."""
        start = time.perf_counter()
        transition.validate(self.config.num_rotations)
        label = self.label(transition)
        predicted, loss = self._backprop(transition, label)
        self.replay.add(transition, label, abs(predicted - label))
        replay_index, replay_loss = self.replay_step(transition.primitive, transition.reward)
        self.iteration += 1
        return TrainStepResult(self.iteration, label, predicted, loss, replay_index, replay_loss,
                               (time.perf_counter() - start) * 1000.0)

    def test_step(self, transition: Transition) -> TrainStepResult:
        """Learn from one executed transition only, as the original VPG does while testing (main.py
        backpropagates every test action, without replay, and reloads the snapshot after each
        run): nothing enters the replay and the iteration count stays (testing is not training)."""
        start = time.perf_counter()
        transition.validate(self.config.num_rotations)
        label = self.label(transition)
        predicted, loss = self._backprop(transition, label)
        return TrainStepResult(self.iteration, label, predicted, loss, None, None,
                               (time.perf_counter() - start) * 1000.0)

    def replay_step(self, primitive: int, reward: float) -> tuple[Optional[int], Optional[float]]:
        index = self.replay.sample(primitive, reward, self.rng, self.config.replay_power)
        if index is None:
            return None, None
        sample = self.replay.transition(index)
        label = self.label(sample)
        predicted, loss = self._backprop(sample, label)
        self.replay.update(index, label, abs(predicted - label))
        return index, loss
