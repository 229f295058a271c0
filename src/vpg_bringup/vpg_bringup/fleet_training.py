"""``vpg train --cells N``: the paper's training protocol in N cells at once, one learner for all.

Each cell runs its own episodes on a thread of its own (the supervisor's side of
``vpg launch sim --cells N``: reset, ask the shared policy_node, execute), with its own scene
seeds (``--seed`` + 1000 (k - 1) + episode); policy_node learns from every cell's transitions.
With ``--inprocess`` the cells are worker processes (``inprocess.worker_cell``) and the learner is
an ``InProcessPolicy`` in this process, shared by the cells' threads (``CellAgent``).
One log row per action, in the order the actions end, each naming its cell (``TrainLogRow.cell``);
``iteration`` counts the actions of all cells together.

A cell that fails (its nodes died, a service stopped answering) is reported and stops; the others
and the learner go on. The run stops at ``iterations`` actions, at the deadline, on Ctrl-C or
SIGTERM, or when no cell is left.
"""
from __future__ import annotations

import dataclasses
import json
import pathlib
import sys
import threading
import time
from typing import Optional

from vpg_bringup.episode import Agent, Cell, EpisodeStep, RunRecord, run_episode
from vpg_bringup.training import ProgressBar, TrainingRun, TrainLogRow, episode_scene

# Scene seeds of cell k start at --seed + SEED_STRIDE * (k - 1): no two cells share a scene in a run
# of fewer than SEED_STRIDE episodes a cell.
SEED_STRIDE = 1000
EVERY_CELL_FAILED = "every cell failed"
# How long a stop waits for the cells' actions in hand (a primitive takes seconds; a call to a cell
# that went away would wait its whole time-out).
STOP_GRACE_S = 60.0


@dataclasses.dataclass
class FleetCell:
    """One cell of the fleet as the trainer drives it; ``episode`` and ``actions`` are its own."""

    name: str
    cell: Cell
    agent: Agent
    seed: int
    episode: int = 0
    actions: int = 0
    failure: str = ""


class _Stop(Exception):
    pass


def cell_seed(run_seed: int, k: int) -> int:
    """The first scene seed of cell ``k`` (1-based)."""
    return run_seed + SEED_STRIDE * (k - 1)


def resume_cells(cells: list[FleetCell], rows: list[dict]) -> None:
    """Each cell goes on from the episode after its last logged one."""
    for fc in cells:
        own = [r for r in rows if r.get("cell") == fc.name]
        fc.episode = own[-1]["episode"] + 1 if own else 0
        fc.actions = len(own)


class FleetProgress:
    """The overall bar, then each cell's actions and the learner's weights version."""

    def __init__(self, run: TrainingRun, deadline: Optional[float], weights_version=None, stream=None):
        self.bar = ProgressBar(run.iterations, run.iteration, deadline, stream=stream)
        self.stream = self.bar.stream
        self.weights_version = weights_version

    def update(self, iteration: int, cells: list[FleetCell]) -> None:
        self.bar.update(iteration)
        parts = [f"{fc.name} {fc.actions}{' (stopped)' if fc.failure else ''}" for fc in cells]
        version = self.weights_version() if self.weights_version else None
        learner = f" | learner {version}" if version is not None else ""
        print(f" | {', '.join(parts)}{learner}   ", end="", file=self.stream, flush=True)


def train_fleet(cells: list[FleetCell], run: TrainingRun, log_path: pathlib.Path,
                stop: threading.Event, weights_version=None) -> tuple[int, str]:
    """Train with every cell of ``cells`` until ``run.iterations`` actions in all, the deadline,
    ``stop`` (set it from a signal handler), or until every cell has failed. Returns the last
    iteration and why it stopped."""
    lock = threading.Lock()
    reason = {"why": ""}
    started = time.monotonic()
    deadline = started + run.minutes * 60.0 if run.minutes else None
    progress = FleetProgress(run, deadline, weights_version)

    with open(log_path, "a") as log_file:
        def worker(fc: FleetCell) -> None:
            cell_run = dataclasses.replace(run, seed=fc.seed)
            scene = None

            def on_step(record: RunRecord, step: EpisodeStep, decision) -> None:
                # Logged even after a stop: the action ran and the learner has it (an action in hand
                # when another cell reached --iterations makes the log one or more rows longer).
                with lock:
                    run.iteration += 1
                    fc.actions += 1
                    # The learner's figures where it runs in this process (NaN through the graph).
                    result = getattr(fc.agent, "last_train", None)
                    row = TrainLogRow.of(run.iteration, fc.episode, step, decision,
                                         run.wall_offset_s + time.monotonic() - started, result, scene, fc.name)
                    log_file.write(json.dumps(dataclasses.asdict(row)) + "\n")
                    log_file.flush()
                    progress.update(run.iteration, cells)
                    if run.iteration >= run.iterations:
                        reason["why"] = reason["why"] or "iterations reached"
                    if deadline is not None and time.monotonic() >= deadline:
                        reason["why"] = reason["why"] or f"--minutes {run.minutes} reached"
                    if reason["why"] or stop.is_set():
                        stop.set()
                        raise _Stop

            try:
                while not stop.is_set():
                    scene = episode_scene(cell_run, fc.episode)
                    run_episode(fc.cell, fc.agent, f"train-{scene.kind}", scene.num_objects, scene.test_case,
                                scene.seed, explore=True, train=True, reset_weights=False, on_step=on_step)
                    fc.episode += 1
            except _Stop:
                pass
            except Exception as error:  # this cell is out; the learner and the other cells go on
                fc.failure = str(error) or type(error).__name__
                with lock:
                    print(f"\nvpg train: {fc.name} stopped after {fc.actions} actions: {fc.failure}; the other "
                          "cells go on", file=sys.stderr, flush=True)

        threads = [threading.Thread(target=worker, args=(fc,), name=fc.name, daemon=True) for fc in cells]
        for thread in threads:
            thread.start()
        try:
            while any(t.is_alive() for t in threads) and not stop.is_set():
                for thread in threads:
                    thread.join(timeout=0.5)
        except KeyboardInterrupt:
            stop.set()
            reason["why"] = reason["why"] or "Ctrl-C"
        # Stopping: the actions in hand finish. A cell that went away mid-call is not waited for past
        # STOP_GRACE_S (its call would wait out its own time-out, minutes); its thread ends with us.
        grace_until = time.monotonic() + STOP_GRACE_S
        for thread in threads:
            thread.join(timeout=max(0.0, grace_until - time.monotonic()))
        for fc, thread in zip(cells, threads):
            if thread.is_alive():
                print(f"\nvpg train: {fc.name} did not finish its action in hand within {STOP_GRACE_S:g} s of the "
                      "stop; left behind", file=sys.stderr, flush=True)
    if not reason["why"]:
        reason["why"] = "stopped" if stop.is_set() else EVERY_CELL_FAILED
    return run.iteration, reason["why"]
