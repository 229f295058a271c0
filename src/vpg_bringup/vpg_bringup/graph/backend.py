"""The node graph as an ``episode.Cell`` and ``episode.Agent``: the supervisor's side of a running
graph. The cell resets through /sim/reset and executes through /vpg/execute; the agent asks
/vpg/select_action for a decision on a heightmap rendered after the last change. policy_node
learns from /vpg/transitions itself, so ``learn`` and ``save`` have nothing to do here.
"""
from __future__ import annotations

import dataclasses
import logging

from vpg_executor.robot_ready import REARM_SERVICE

from vpg_bringup.episode import EpisodeStep
from vpg_bringup.graph.client import GraphClient, GraphUnavailable

LOG = logging.getLogger(__name__)


class CellFault(GraphUnavailable):
    """The cell keeps failing its actions (not a failed grasp: the action did not run)."""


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

    def __init__(self, client: GraphClient, rearm_simulated: bool = False, max_failed_in_a_row: int | None = None):
        """``rearm_simulated``: after an action that left the executor waiting for an operator (a
        protective stop, a controller abort), re-arm the cell as an operator would
        (``GraphClient.rearm_simulated_cell``); only for a simulated cell. ``max_failed_in_a_row``:
        raise CellFault after that many actions in a row that did not run (None: never), so that a
        cell that cannot act stops a run instead of filling it with refusals."""
        self.client = client
        self.rearm_simulated = rearm_simulated
        self.max_failed_in_a_row = max_failed_in_a_row
        self.failed_in_a_row = 0
        self.rearms = 0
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
        self.failed_in_a_row = 0 if step.ok else self.failed_in_a_row + 1
        if not step.ok:
            self._after_failure(step)
        return step

    def _after_failure(self, step: EpisodeStep) -> None:
        cell = self.client.cell or "the cell"
        if self.max_failed_in_a_row is not None and self.failed_in_a_row >= self.max_failed_in_a_row:
            raise CellFault(f"{self.failed_in_a_row} actions in a row did not run; the last: {step.message}")
        # The executor names the re-arm service in every refusal that waits for an operator.
        if self.rearm_simulated and REARM_SERVICE in step.message:
            answer = self.client.rearm_simulated_cell()
            self.rearms += 1
            LOG.warning("%s re-armed (simulated cell, re-arm %d): %s; it had: %s", cell, self.rearms, answer,
                        step.message)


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
