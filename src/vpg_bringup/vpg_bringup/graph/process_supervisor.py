"""Runs a node graph as child processes: prefixed logs, restart policy, and a clean stop.

Each child runs in its own process group (so a stop reaches the processes it spawns too) and
gets ``PR_SET_PDEATHSIG`` on Linux, so even a SIGKILLed launcher leaves no orphan nodes.
Stop order: SIGINT to every group, then SIGKILL to whatever is left after the grace period.

Children may belong to a cell (``ChildSpec.cell``, a fleet of ``vpg launch --cells N``): a cell's node
that dies for good takes only its cell down (its other nodes are stopped), and the graph goes on
while a cell is left; a node of no cell (the shared learner) that dies stops the graph.
"""
from __future__ import annotations

import ctypes
import dataclasses
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from typing import Callable, TextIO

log = logging.getLogger(__name__)

PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    """preexec_fn: the child gets SIGTERM when its parent dies, however it dies (Linux)."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


@dataclasses.dataclass
class ChildSpec:
    name: str
    argv: list[str]
    env: dict[str, str]
    restart: bool = False
    max_restarts: int = 3
    cell: str = ""  # the fleet cell it belongs to; "" for a node of the whole graph


@dataclasses.dataclass
class ChildExit:
    name: str
    returncode: int

    def describe(self) -> str:
        if self.returncode < 0:
            return f"{self.name} was killed by {signal.Signals(-self.returncode).name}"
        return f"{self.name} exited with code {self.returncode}"


class ProcessSupervisor:
    """Starts children, relays their output as ``[name] line``, and stops them all."""

    def __init__(self, specs: list[ChildSpec], out: TextIO | None = None, grace_s: float = 5.0):
        self.specs = {spec.name: spec for spec in specs}
        self.out = out or sys.stdout
        self.grace_s = grace_s
        self.procs: dict[str, subprocess.Popen] = {}
        self.restarts: dict[str, int] = {spec.name: 0 for spec in specs}
        self._write_lock = threading.Lock()
        self._stopping = threading.Event()
        self._width = max((len(name) for name in self.specs), default=4)
        self.cells_out: dict[str, str] = {}  # cell -> why it was taken down

    def emit(self, name: str, line: str) -> None:
        with self._write_lock:
            self.out.write(f"[{name:<{self._width}}] {line.rstrip()}\n")
            self.out.flush()

    def start_all(self) -> None:
        for name in self.specs:
            self._start(name)

    def _start(self, name: str) -> None:
        spec = self.specs[name]
        try:
            proc = subprocess.Popen(spec.argv, env=spec.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, start_new_session=True, preexec_fn=die_with_parent,
                                    text=True, bufsize=1, errors="replace")
        except OSError as error:
            raise RuntimeError(f"cannot start {name} ({' '.join(spec.argv[:1])}): {error}") from error
        self.procs[name] = proc
        self.emit(name, f"started (pid {proc.pid}): {' '.join(spec.argv)}")
        threading.Thread(target=self._relay, args=(name, proc), daemon=True).start()

    def _relay(self, name: str, proc: subprocess.Popen) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            self.emit(name, line)

    def pids(self) -> list[int]:
        return [proc.pid for proc in self.procs.values() if proc.poll() is None]

    def supervise(self, should_stop: Callable[[], bool], poll_s: float = 0.1) -> ChildExit | None:
        """Block until ``should_stop()`` or a child dies for good; the fatal exit, or None."""
        while not should_stop():
            for name, proc in list(self.procs.items()):
                spec = self.specs[name]
                if spec.cell in self.cells_out:
                    continue
                code = proc.poll()
                if code is None:
                    continue
                death = ChildExit(name, code)
                if spec.restart and self.restarts[name] < spec.max_restarts:
                    self.restarts[name] += 1
                    self.emit(name, f"{death.describe()}; restarting ({self.restarts[name]}/{spec.max_restarts})")
                    self._start(name)
                    continue
                self.emit(name, death.describe())
                live_cells = {s.cell for s in self.specs.values() if s.cell and s.cell not in self.cells_out}
                if spec.cell and live_cells - {spec.cell}:
                    self._take_cell_down(spec.cell, death)
                    continue
                return death
            time.sleep(poll_s)
        return None

    def _take_cell_down(self, cell: str, death: ChildExit) -> None:
        """Stop the rest of ``cell`` (SIGINT, SIGKILL after the grace period); the graph goes on."""
        self.cells_out[cell] = death.describe()
        members = [n for n, s in self.specs.items() if s.cell == cell and self.procs[n].poll() is None]
        self.emit(cell, f"cell {cell} is out ({death.describe()}): stopping {', '.join(members) or 'nothing'}; "
                        "the learner and the other cells go on")
        for name in members:
            _signal_group(self.procs[name], signal.SIGINT)
        deadline = time.monotonic() + self.grace_s
        for name in members:
            try:
                self.procs[name].wait(timeout=max(0.05, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal_group(self.procs[name], signal.SIGKILL)
                self.procs[name].wait()

    def stop_all(self) -> dict[str, int]:
        """SIGINT every child group, SIGKILL what is left after the grace period; exit codes by name."""
        self._stopping.set()
        for proc in self.procs.values():
            _signal_group(proc, signal.SIGINT)
        deadline = time.monotonic() + self.grace_s
        codes: dict[str, int] = {}
        for name, proc in self.procs.items():
            try:
                codes[name] = proc.wait(timeout=max(0.05, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                self.emit(name, f"still running {self.grace_s:.0f} s after SIGINT: SIGKILL")
                _signal_group(proc, signal.SIGKILL)
                codes[name] = proc.wait()
            # The group may hold grandchildren that outlived their parent.
            _signal_group(proc, signal.SIGKILL)
        return codes


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
