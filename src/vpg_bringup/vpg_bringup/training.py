"""The paper's training protocol for either backend, read top to bottom: scenes of random objects
(or, by choice, packed scenes or a seeded mix of both: ``episode_scene``), epsilon-greedy actions,
learning after every action, a new scene when the table is clear or after
more than 10 actions without change; one log row per action (``TrainLogRow``, the one schema of
train_log.jsonl), a progress bar, checkpoints, and the Fig. 4 curve.

Stops after ``iterations`` actions, at a deadline, or on Ctrl-C / SIGTERM, after the current action.
"""
from __future__ import annotations

import dataclasses
import json
import math
import pathlib
import signal
import sys
import time
from typing import Optional

import numpy as np

from vpg_bringup.episode import Agent, Cell, EpisodeStep, RunRecord, run_episode
from vpg_perception.task import Primitive


RANDOM, PACKED, MIXED = "random", "packed", "mixed"
# ``vpg train --scenario``: every scene a random drop (the paper), every scene packed, or a mix.
TRAINING_SCENARIOS = (RANDOM, PACKED, MIXED)
DEFAULT_PACKED_FRACTION = 0.5


@dataclasses.dataclass
class TrainLogRow:
    """One action of a training run. ``td_loss``/``label``: the learner's figures where it runs in this
    process (NaN through the graph, where policy_node learns)."""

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
    scenario: str = RANDOM  # the episode's scene: RANDOM or PACKED
    scene: str = ""  # a packed episode's request ("packed", "packed:<family>"); "" for a random drop
    cell: str = ""  # the fleet cell that acted (``vpg train --cells N``); "" for a run of one cell

    @classmethod
    def of(cls, iteration: int, episode: int, step, decision, wall_s: float, result, scene,
           cell: str = "") -> "TrainLogRow":
        """The row of one executed ``step`` chosen by ``decision``; ``result`` is the learner's
        training step on it (None where the learner runs elsewhere: NaN loss and label)."""
        return cls(iteration, episode, int(step.primitive), bool(step.grasp_success), bool(step.change_detected),
                   float(step.reward), bool(decision.explored), float(decision.q_value), bool(step.ok),
                   round(wall_s, 2), int(decision.row), int(decision.col), int(decision.rotation),
                   int(step.objects_left or 0), result.loss if result is not None else math.nan,
                   result.label if result is not None else math.nan, scene.kind, scene.test_case, cell)


def read_log(path: pathlib.Path) -> list[dict]:
    if not path.exists():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break  # a line cut by a kill: everything before it is good
    return rows


def cut_log(path: pathlib.Path, iteration: int) -> list[dict]:
    """Keep only log rows up to ``iteration`` (a checkpoint's), rewriting the file."""
    rows = [r for r in read_log(path) if r["iteration"] <= iteration]
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return rows


def plot_training(rows: list[dict], path: pathlib.Path, window: int = 200) -> None:
    """Trailing-window grasp success and push-then-grasp success over training steps (Fig. 4)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    grasps = [(r["iteration"], r["grasp_success"]) for r in rows if r["primitive"] == Primitive.GRASP]
    after_push = [(r["iteration"], r["grasp_success"]) for prev, r in zip(rows, rows[1:])
                  if r["primitive"] == Primitive.GRASP and prev["primitive"] == Primitive.PUSH
                  and prev.get("episode") == r.get("episode")]

    def trailing(points):
        xs, ys = [], []
        for i, (it, _) in enumerate(points):
            recent = [s for jt, s in points[: i + 1] if jt > it - window]
            xs.append(it)
            ys.append(100.0 * sum(recent) / len(recent))
        return xs, ys

    fig, ax = plt.subplots(figsize=(7, 4))
    for points, label in ((grasps, "grasp success"), (after_push, "push-then-grasp success")):
        if points:
            ax.plot(*trailing(points), label=label)
    ax.set_xlabel("training step")
    ax.set_ylabel(f"% (trailing {window} steps)")
    ax.set_ylim(0, 100)
    ax.legend(loc="lower right")
    ax.set_title("VPG-ROS training")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


class ProgressBar:
    """``[####----] 120/2500 80.1 it/min ETA 29.7 min`` on one line of stderr."""

    def __init__(self, total: int, first_iteration: int, deadline: Optional[float], stream=None):
        # sys.stderr looked up now, not at import: it may have been replaced since (pytest does).
        self.total, self.first, self.deadline = total, first_iteration, deadline
        self.stream = sys.stderr if stream is None else stream
        self.started = time.monotonic()

    def update(self, iteration: int) -> None:
        rate = (iteration - self.first) / max(time.monotonic() - self.started, 1e-6)
        eta_s = (self.total - iteration) / rate if rate > 0 else float("inf")
        if self.deadline is not None:
            eta_s = min(eta_s, max(self.deadline - time.monotonic(), 0.0))
        done = min(iteration / self.total, 1.0)
        bar = "#" * int(30 * done) + "-" * (30 - int(30 * done))
        print(f"\r[{bar}] {iteration}/{self.total} {rate * 60:4.1f} it/min ETA {eta_s / 60:5.1f} min",
              end="", file=self.stream, flush=True)


@dataclasses.dataclass
class TrainingRun:
    """Where a run starts and when it stops. ``wall_offset_s``: wall time already spent (resume).
    ``scenario`` (``TRAINING_SCENARIOS``) and ``packed_fraction`` (used by MIXED): which scenes
    the episodes get (``episode_scene``)."""

    iterations: int
    objects: int
    seed: int
    iteration: int = 0
    episode: int = 0
    wall_offset_s: float = 0.0
    checkpoint_every: int = 100
    minutes: Optional[float] = None
    scenario: str = RANDOM
    packed_fraction: float = DEFAULT_PACKED_FRACTION
    # The scene requests a packed episode draws from (one per episode, seeded): "packed" (the
    # generator's own family draw) and/or "packed:<family>".
    packed_requests: tuple[str, ...] = ("packed",)

    def __post_init__(self):
        from vpg_sim_bridge.scenes import is_packed_request
        if self.scenario not in TRAINING_SCENARIOS:
            raise ValueError(f"scenario must be one of {', '.join(TRAINING_SCENARIOS)}, got {self.scenario!r}")
        if not 0.0 <= self.packed_fraction <= 1.0:
            raise ValueError(f"packed_fraction must be in 0..1, got {self.packed_fraction}")
        bad = [r for r in self.packed_requests if not is_packed_request(r) or not _known_family(r)]
        if not self.packed_requests or bad:
            from vpg_sim_bridge.packed_scenes import FAMILIES
            raise ValueError(f"packed scene requests must be 'packed' or 'packed:<family>' with a family of "
                             f"{', '.join(FAMILIES)}; got {list(self.packed_requests) if not bad else bad}")


def _known_family(request: str) -> bool:
    from vpg_sim_bridge.packed_scenes import FAMILIES
    return ":" not in request or request.split(":", 1)[1] in FAMILIES


@dataclasses.dataclass(frozen=True)
class EpisodeScene:
    """The scene of one training episode, as ``Cell.reset`` takes it, and its kind for the log."""

    kind: str  # RANDOM or PACKED
    num_objects: int
    test_case: str
    seed: int


def episode_scene(run: TrainingRun, episode: int) -> EpisodeScene:
    """Episode ``episode``'s scene, seeded ``run.seed + episode``: a random drop of ``run.objects``,
    or a packed scene (test_case "packed"); for MIXED packed with probability ``packed_fraction``.

    The MIXED draw for episode k is the k-th uniform number of ``numpy.random.default_rng(run.seed)``,
    so it depends on the seed and k alone: a resumed run (which starts at a later episode) gets the
    scenes an uninterrupted run would have had.
    """
    seed = run.seed + episode
    if run.scenario == MIXED:
        packed = bool(np.random.default_rng(run.seed).random(episode + 1)[episode] < run.packed_fraction)
    else:
        packed = run.scenario == PACKED
    if packed:
        requests = run.packed_requests
        # Its own stream (seed, 1), so that adding requests leaves the packed/random draw alone.
        k = int(np.random.default_rng([run.seed, 1]).integers(len(requests), size=episode + 1)[episode])
        return EpisodeScene(PACKED, 0, requests[k] if len(requests) > 1 else requests[0], seed)
    return EpisodeScene(RANDOM, run.objects, "", seed)


def scenario_summary(run: TrainingRun) -> dict:
    """What train_config.json records of the scene mix."""
    return {"scenario": run.scenario,
            "packed_fraction": {RANDOM: 0.0, PACKED: 1.0}.get(run.scenario, run.packed_fraction),
            "packed_requests": list(run.packed_requests)}


class _Stop(Exception):
    pass


def train(cell: Cell, agent: Agent, run: TrainingRun, log_path: pathlib.Path, recorder=None) -> tuple[int, str]:
    """Train until ``run.iterations`` actions (or the deadline, or a signal); returns the last
    iteration and why it stopped. ``agent.save()`` every ``checkpoint_every`` and at the end."""
    stop = {"reason": ""}
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.update(reason="SIGTERM"))
    started = time.monotonic()
    deadline = started + run.minutes * 60.0 if run.minutes else None
    progress = ProgressBar(run.iterations, run.iteration, deadline)

    with open(log_path, "a") as log_file:
        def on_step(record: RunRecord, step: EpisodeStep, decision) -> None:
            run.iteration += 1
            if recorder is not None:
                recorder.write_step(step, decision)
            result = getattr(agent, "last_train", None)
            row = TrainLogRow.of(run.iteration, run.episode, step, decision,
                                 run.wall_offset_s + time.monotonic() - started, result, scene)
            log_file.write(json.dumps(dataclasses.asdict(row)) + "\n")
            log_file.flush()
            progress.update(run.iteration)
            if run.iteration % run.checkpoint_every == 0:
                agent.save()
            if run.iteration >= run.iterations:
                stop["reason"] = stop["reason"] or "iterations reached"
            if deadline is not None and time.monotonic() >= deadline:
                stop["reason"] = stop["reason"] or f"--minutes {run.minutes} reached"
            if stop["reason"]:
                raise _Stop

        try:
            while not stop["reason"]:
                scene = episode_scene(run, run.episode)
                run_episode(cell, agent, f"train-{scene.kind}", scene.num_objects, scene.test_case, scene.seed,
                            explore=True, train=True, reset_weights=False, on_step=on_step)
                run.episode += 1
        except (_Stop, KeyboardInterrupt):
            stop["reason"] = stop["reason"] or "Ctrl-C"
        finally:
            agent.save()
            signal.signal(signal.SIGTERM, previous)
    return run.iteration, stop["reason"]
