"""One clearing-the-table run, written once for every backend: a ``Cell`` (reset / observe / step)
and an ``Agent`` (choose / learn), with the run-ending rule of the original VPG code (main.py):
- a run ends when the workspace is clear, or fails after more than ``max_no_change`` consecutive
  actions that changed nothing (10 in the original), or at a safety cap of actions;
- a run is complete when its successful grasps reach the scene's object count N.

The backends: ``graph.backend`` (GraphCell / GraphAgent over a running node graph) and
``inprocess`` (InProcessCell / InProcessPolicy, the same libraries in one process).
"""
from __future__ import annotations

import dataclasses
import logging
import time
from typing import Any, Callable, Optional, Protocol

from vpg_perception.task import Primitive

LOG = logging.getLogger(__name__)


@dataclasses.dataclass
class EpisodeStep:
    """What one executed action did, as a run counts it. ``ok`` False (with ``message``) when the
    primitive was refused or failed; ``objects_left`` None when the cell cannot tell (a real cell).
    In-process steps also carry the heightmaps (``before``/``after``) and the executor's ``score``,
    and, when the cell records one, ``trace``: the wrench, the simulator's contacts and the
    executor's phase at every control period (``inprocess.trace.TraceSample``)."""

    primitive: Primitive
    grasp_success: bool
    change_detected: bool
    reward: float
    objects_left: Optional[int] = None
    ok: bool = True
    message: str = ""
    gripper_width_m: float = 0.0
    before: Any = None
    after: Any = None
    score: Any = None
    trace: Any = None


class Decision(Protocol):
    """An agent's choice (vpg_policy.records.ActionChoice has these fields; so does GraphDecision)."""

    primitive: int
    row: int
    col: int
    rotation: int
    angle_rad: float
    explored: bool
    q_value: float


class Cell(Protocol):
    def reset(self, num_objects: int, test_case: str, seed: int) -> int:
        """New scene (seeded random drop of ``num_objects``, or a test-case file); objects in the workspace."""

    def observe(self) -> Any:
        """What the agent decides on (a heightmap, or the stamp a fresh one must be newer than)."""

    def step(self, decision: Decision) -> EpisodeStep:
        """Execute ``decision`` and report what it did."""


class Agent(Protocol):
    def reset_weights(self) -> None:
        """Back to the tested checkpoint (the testing protocol resets before every run)."""

    def choose(self, observation: Any, explore: bool) -> Decision:
        ...

    def learn(self, step: EpisodeStep, decision: Decision) -> None:
        """Train on the executed step (a no-op where the learner is elsewhere, e.g. policy_node)."""


@dataclasses.dataclass
class RunRecord:
    """Counts of one run; ``num_objects`` is N, the objects in the workspace at the start."""

    scenario: str
    seed: int
    num_objects: int
    actions: int = 0
    grasp_attempts: int = 0
    grasp_successes: int = 0
    pushes: int = 0
    # Grasps right after a push, and how many held: the paper's push-then-grasp success (Fig. 4).
    grasps_after_push: int = 0
    grasp_successes_after_push: int = 0
    # Primitives a guarded motion stopped on contact, and the largest flange force of the run (N).
    contact_stops: int = 0
    max_force_n: float = 0.0
    failed_actions: int = 0
    consecutive_no_change: int = 0
    objects_left: int | None = None
    end_reason: str = ""
    wall_time_s: float = 0.0
    # The cell that ran it ("" for a graph of one cell or in-process): `vpg evaluate --cells N`.
    cell: str = ""

    @property
    def complete(self) -> bool:
        return self.grasp_successes >= self.num_objects

    def as_dict(self) -> dict:
        return {**dataclasses.asdict(self), "complete": self.complete}


class EpisodeTracker:
    """Feeds steps into a RunRecord and says when the run is over."""

    def __init__(self, record: RunRecord, max_no_change: int = 10, max_actions: int | None = None):
        self.record = record
        self.max_no_change = max_no_change
        self.max_actions = max_actions if max_actions is not None else 5 * max(record.num_objects, 1) + 10
        self._last_primitive: Primitive | None = None

    def add(self, step: EpisodeStep) -> None:
        record = self.record
        if not step.ok:
            record.failed_actions += 1
        record.actions += 1
        if step.primitive == Primitive.GRASP:
            record.grasp_attempts += 1
            record.grasp_successes += int(step.grasp_success)
            if self._last_primitive == Primitive.PUSH:
                record.grasps_after_push += 1
                record.grasp_successes_after_push += int(step.grasp_success)
        else:
            record.pushes += 1
        self._last_primitive = Primitive.parse(step.primitive)
        score = step.score
        if score is not None:
            record.contact_stops += int(bool(getattr(score, "contact_stop", False)))
            record.max_force_n = max(record.max_force_n, float(getattr(score, "max_force_n", 0.0)))
        changed = step.change_detected or step.grasp_success
        record.consecutive_no_change = 0 if changed else record.consecutive_no_change + 1
        if step.objects_left is not None:
            record.objects_left = step.objects_left

    def done(self) -> bool:
        record = self.record
        if record.complete or record.objects_left == 0:
            record.end_reason = record.end_reason or "cleared"
            return True
        if record.consecutive_no_change > self.max_no_change:
            record.end_reason = f"more than {self.max_no_change} consecutive actions without change"
            return True
        if record.actions >= self.max_actions:
            record.end_reason = f"action cap {self.max_actions} reached"
            return True
        return False


OnStep = Callable[[RunRecord, EpisodeStep, Decision], None]


def run_episode(cell: Cell, agent: Agent, scenario: str, num_objects: int, test_case: str, seed: int,
                explore: bool, train: bool, reset_weights: bool, max_no_change: int = 10,
                max_actions: int | None = None, on_step: OnStep | None = None) -> RunRecord:
    """Testing (explore=False, train=False, reset_weights=True) or training (explore=True,
    train=True) run of one scene. ``on_step(record, step, decision)`` after each action."""
    started = time.monotonic()
    if reset_weights:
        agent.reset_weights()
    n = cell.reset(num_objects, test_case, seed)
    record = RunRecord(scenario=scenario, seed=seed, num_objects=n, objects_left=n)
    tracker = EpisodeTracker(record, max_no_change=max_no_change, max_actions=max_actions)
    while not tracker.done():
        decision = agent.choose(cell.observe(), explore)
        step = cell.step(decision)
        if train:
            agent.learn(step, decision)
        tracker.add(step)
        if on_step is not None:
            on_step(record, step, decision)
        if not step.ok:
            LOG.warning("%s seed %d: action %d failed: %s", scenario, seed, record.actions, step.message)
    record.wall_time_s = time.monotonic() - started
    return record
