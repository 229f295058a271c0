"""One test or training run of clearing the table, and the paper's metrics over many runs.

The rules follow the original VPG code (main.py / evaluate.py):
- a run ends when the workspace is clear, or fails after more than ``max_no_change`` consecutive
  actions that changed nothing (10 in the original), or at a safety cap of actions;
- a run is complete when its successful grasps reach the scene's object count N;
- completion = complete runs / runs; grasp success = mean over complete runs of
  successes / grasp attempts; action efficiency = mean over complete runs of N / actions.
"""
from __future__ import annotations

import dataclasses
from typing import Iterable

PUSH, GRASP = 0, 1


@dataclasses.dataclass
class StepOutcome:
    primitive: int
    grasp_success: bool
    change_detected: bool
    reward: float
    objects_left: int | None = None
    explored: bool = False
    q_value: float = 0.0
    ok: bool = True
    message: str = ""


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
    failed_actions: int = 0
    consecutive_no_change: int = 0
    objects_left: int | None = None
    end_reason: str = ""
    wall_time_s: float = 0.0

    @property
    def complete(self) -> bool:
        return self.grasp_successes >= self.num_objects

    def as_dict(self) -> dict:
        return {**dataclasses.asdict(self), "complete": self.complete}


class EpisodeTracker:
    """Feeds step outcomes into a RunRecord and says when the run is over."""

    def __init__(self, record: RunRecord, max_no_change: int = 10, max_actions: int | None = None):
        self.record = record
        self.max_no_change = max_no_change
        self.max_actions = max_actions if max_actions is not None else 5 * max(record.num_objects, 1) + 10

    def add(self, step: StepOutcome) -> None:
        record = self.record
        if not step.ok:
            record.failed_actions += 1
        record.actions += 1
        if step.primitive == GRASP:
            record.grasp_attempts += 1
            record.grasp_successes += int(step.grasp_success)
        else:
            record.pushes += 1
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


@dataclasses.dataclass
class ScenarioMetrics:
    scenario: str
    runs: int
    complete_runs: int
    completion: float
    grasp_success: float
    action_efficiency: float
    grasp_attempts: int
    grasp_successes: int
    actions: int

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def scenario_metrics(scenario: str, records: Iterable[RunRecord]) -> ScenarioMetrics:
    """The paper's three metrics, in percent, over the runs of one scenario."""
    records = list(records)
    complete = [r for r in records if r.complete]
    grasp_rates = [r.grasp_successes / r.grasp_attempts for r in complete if r.grasp_attempts]
    efficiencies = [r.num_objects / r.actions for r in complete if r.actions]
    return ScenarioMetrics(
        scenario=scenario,
        runs=len(records),
        complete_runs=len(complete),
        completion=100.0 * len(complete) / len(records) if records else 0.0,
        grasp_success=100.0 * sum(grasp_rates) / len(grasp_rates) if grasp_rates else 0.0,
        action_efficiency=100.0 * sum(efficiencies) / len(efficiencies) if efficiencies else 0.0,
        grasp_attempts=sum(r.grasp_attempts for r in records),
        grasp_successes=sum(r.grasp_successes for r in records),
        actions=sum(r.actions for r in records),
    )


def markdown_table(rows: Iterable[tuple[str, ScenarioMetrics]]) -> str:
    lines = ["| method | scenario | runs | completion % | grasp success % | action efficiency % |",
             "|---|---|---:|---:|---:|---:|"]
    for method, m in rows:
        lines.append(f"| {method} | {m.scenario} | {m.runs} | {m.completion:.1f} | {m.grasp_success:.1f} | "
                     f"{m.action_efficiency:.1f} |")
    return "\n".join(lines)
