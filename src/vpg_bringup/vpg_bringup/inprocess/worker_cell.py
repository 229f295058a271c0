"""A simulated cell in a worker process of its own, for ``vpg train --inprocess --cells N``.

The worker runs an ``InProcessCell`` (physics, rendering, heightmaps, the executor's primitives);
``WorkerCell`` is the ``episode.Cell`` on this side, forwarding each call over a pipe. N of them feed
one learner in this process, as N namespaced cells feed one policy_node through the graph, and for
the same reason: one cell's simulation runs while the learner decides or learns for another.

A worker that dies (killed, out of memory) makes the call in hand raise ``WorkerCellDied``; the
fleet trainer reports that cell and goes on with the others.
"""
from __future__ import annotations

import dataclasses
import multiprocessing
import time

# A primitive takes seconds of physics; a reset with settling a few more. Far past either, a
# worker that still has not answered is stuck, and its cell is given up.
CALL_TIMEOUT_S = 600.0
START_TIMEOUT_S = 180.0


class WorkerCellDied(RuntimeError):
    """The worker process of a cell exited or stopped answering."""


@dataclasses.dataclass(frozen=True)
class WorkerDecision:
    """What the executor needs of a decision (``inprocess.cell.request_of``), small to send."""

    primitive: int
    row: int
    col: int
    rotation: int
    angle_rad: float
    grasp_depth_m: float = 0.0

    @classmethod
    def of(cls, decision) -> "WorkerDecision":
        return cls(int(decision.primitive), int(decision.row), int(decision.col), int(decision.rotation),
                   float(decision.angle_rad), float(getattr(decision, "grasp_depth_m", 0.0)))


def serve_cell(connection, restart_clock: bool) -> None:
    """The worker's loop: (method, args) in, ("ok", value) or ("error", text) out, until "close"."""
    from vpg_bringup.inprocess.cell import InProcessCell
    try:
        cell = InProcessCell(restart_clock=restart_clock)
    except Exception as error:  # say why instead of dying silently
        connection.send(("error", f"the cell did not start: {type(error).__name__}: {error}"))
        return
    with cell:
        connection.send(("ok", None))
        while True:
            try:
                method, args = connection.recv()
            except (EOFError, OSError):
                return  # the trainer went away
            if method == "close":
                return
            try:
                connection.send(("ok", getattr(cell, method)(*args)))
            except Exception as error:
                connection.send(("error", f"{type(error).__name__}: {error}"))


class WorkerCell:
    """An ``episode.Cell`` whose ``InProcessCell`` runs in a spawned worker process.

    ``observe`` after a ``step`` is answered here with that step's after heightmap (the worker's cell
    caches it the same way), which saves a transfer and lets the learner reuse the forward pass of
    its training target for the next decision (``inprocess.policy._ForwardCache`` keys by object)."""

    def __init__(self, name: str, restart_clock: bool = False, start_timeout_s: float = START_TIMEOUT_S):
        self.name = name
        # spawn, not fork: the learner's torch threads must not be forked into the workers.
        context = multiprocessing.get_context("spawn")
        self._connection, child = context.Pipe()
        self.process = context.Process(target=serve_cell, args=(child, restart_clock), name=f"vpg-{name}",
                                       daemon=True)
        self.process.start()
        child.close()
        self._latest = None
        self._answer(start_timeout_s)

    @property
    def pid(self) -> int:
        return int(self.process.pid)

    def _answer(self, timeout_s: float):
        deadline = time.monotonic() + timeout_s
        try:
            while not self._connection.poll(1.0):
                if not self.process.is_alive():
                    raise WorkerCellDied(f"{self.name}: its worker process {self.pid} exited (code "
                                         f"{self.process.exitcode})")
                if time.monotonic() > deadline:
                    raise WorkerCellDied(f"{self.name}: its worker process {self.pid} has not answered in "
                                         f"{timeout_s:.0f} s")
            status, value = self._connection.recv()
        except (EOFError, OSError) as error:
            raise WorkerCellDied(f"{self.name}: its worker process {self.pid} went away ({error or 'pipe closed'}; "
                                 f"exit code {self.process.exitcode})") from error
        if status != "ok":
            raise RuntimeError(f"{self.name}: {value}")
        return value

    def _call(self, method: str, *args):
        try:
            self._connection.send((method, args))
        except (OSError, ValueError) as error:
            raise WorkerCellDied(f"{self.name}: its worker process {self.pid} went away ({error})") from error
        return self._answer(CALL_TIMEOUT_S)

    def reset(self, num_objects: int, test_case: str, seed: int) -> int:
        self._latest = None
        return self._call("reset", num_objects, test_case, seed)

    def observe(self):
        if self._latest is None:
            self._latest = self._call("observe")
        return self._latest

    def step(self, decision):
        step = self._call("step", WorkerDecision.of(decision))
        self._latest = step.after
        return step

    def close(self) -> None:
        if self.process.is_alive():
            try:
                self._connection.send(("close", ()))
            except (OSError, ValueError):
                pass
            self.process.join(timeout=30.0)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(timeout=10.0)
        self._connection.close()

    def __enter__(self) -> "WorkerCell":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
