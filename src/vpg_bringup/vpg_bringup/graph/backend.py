"""The node graph as an ``episode.Cell`` and ``episode.Agent``: the supervisor's side of a running
graph. The cell resets through /sim/reset and executes through /vpg/execute; the agent asks
/vpg/select_action for a decision on a heightmap rendered after the last change. policy_node
learns from /vpg/transitions itself, so ``learn`` and ``save`` have nothing to do here.
"""
from __future__ import annotations

import dataclasses

from vpg_bringup.episode import EpisodeStep
from vpg_bringup.graph.client import GraphClient


@dataclasses.dataclass(frozen=True)
class GraphDecision:
    """A vpg_interfaces/Action from /vpg/select_action, with the fields of an ``episode.Decision``."""

    primitive: int
    row: int
    col: int
    rotation: int
    angle_rad: float
    explored: bool
    q_value: float
    grasp_depth_m: float
    action: object

    @classmethod
    def of(cls, action) -> "GraphDecision":
        return cls(int(action.primitive), int(action.pixel_row), int(action.pixel_col), int(action.rotation_index),
                   float(action.angle), bool(action.explored), float(action.q_value), float(action.grasp_depth),
                   action)


class GraphCell:
    """``observe`` gives the simulated time a decision's heightmap must be newer than: every decision
    sees the scene as it is now, rendered after the last change."""

    def __init__(self, client: GraphClient):
        self.client = client
        self._fresh_after_ns = 0

    def reset(self, num_objects: int, test_case: str, seed: int) -> int:
        count = self.client.reset_scene(num_objects, test_case, seed)
        self._fresh_after_ns = self.client.sim_now_ns()
        return count

    def observe(self) -> int:
        return self._fresh_after_ns

    def step(self, decision: GraphDecision) -> EpisodeStep:
        step = self.client.execute(decision.action)
        finished = self.client.sim_now_ns()
        left = self.client.objects_left_after(finished)
        if left is not None:
            step.objects_left = left
        self._fresh_after_ns = finished
        return step


class GraphAgent:
    def __init__(self, client: GraphClient):
        self.client = client
        self.last_train = None  # the learner's figures stay in policy_node

    def reset_weights(self) -> None:
        self.client.reset_weights()

    def choose(self, fresh_after_ns: int, explore: bool) -> GraphDecision:
        return GraphDecision.of(self.client.select(explore=explore, fresh_after_ns=fresh_after_ns).action)

    def learn(self, step: EpisodeStep, decision: GraphDecision) -> None:
        """policy_node learns from the Transition the executor published."""

    def save(self) -> None:
        """policy_node saves its own checkpoints (save_interval, and at shutdown)."""
