"""`vpg bench fleet`: training throughput of N simulated cells and one learner against one cell,
measured back to back on this machine, with the CPU of every process.

Each phase runs `vpg train` through the node graph (one cell, then `--cells N`; with --inprocess,
`vpg train --inprocess`, the cells of the second phase in worker processes), waits for the first
logged action (the graph is up and acting), then measures for ``--minutes``: actions logged by the
supervisors (per cell), training iterations the learner made (policy_node's "iteration K" lines),
transitions it dropped, and the CPU each node process used (from /proc). Then it stops the run with
SIGTERM (after the actions in hand) and goes on to the next phase. Nothing of the runs is kept
unless ``--keep DIR``.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import tempfile
import time

from vpg_bringup.decision_bench import cpu_seconds, descendants, node_name
from vpg_bringup.training import read_log

LEARNER_LINE = re.compile(r"\[policy_node\s*\].*\]: iteration (\d+)")
DROPPED_LINE = re.compile(r"\[policy_node\s*\].*transition not learned from")


def learner_state(graph_log: pathlib.Path) -> tuple[int, int]:
    """(latest learner iteration, transitions dropped so far) from the nodes' output."""
    iteration, dropped = 0, 0
    if graph_log.exists():
        for line in graph_log.read_text(errors="replace").splitlines():
            match = LEARNER_LINE.search(line)
            if match:
                iteration = int(match.group(1))
            elif DROPPED_LINE.search(line):
                dropped += 1
    return iteration, dropped


def process_name(pid: int, command: str, trainer_pid: int) -> str:
    """A node's name (decision_bench.node_name); in-process, the trainer (which holds the learner)
    and each cell's worker process."""
    if pid == trainer_pid:
        return "vpg train (learner, supervisors)"
    try:
        argv = pathlib.Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        argv = b""
    if b"spawn_main" in argv:
        return f"cell worker (pid {pid})"
    return node_name(pid, command)


def snapshot(proc: subprocess.Popen, out: pathlib.Path, inprocess: bool = False) -> dict:
    pids = descendants(proc.pid)
    if inprocess:
        pids[proc.pid] = "vpg train"
    rows = read_log(out / "train_log.jsonl")
    # In-process every logged action is one learner step; through the graph, policy_node says.
    iteration, dropped = (len(rows), 0) if inprocess else learner_state(out / "graph.log")
    per_cell: dict[str, int] = {}
    for row in rows:
        per_cell[row.get("cell") or "cell"] = per_cell.get(row.get("cell") or "cell", 0) + 1
    return {"t": time.monotonic(), "rows": len(rows), "per_cell": per_cell, "learner": iteration,
            "dropped": dropped,
            "cpu": {pid: (process_name(pid, cmd, proc.pid), cpu_seconds(pid)) for pid, cmd in pids.items()}}


def phase(cells: int, minutes: float, seed: int, folder: pathlib.Path, startup_s: float, progress,
          inprocess: bool = False) -> dict:
    out = folder / (f"cells_{cells}" if cells else "one_cell")
    argv = [sys.executable, "-m", "vpg_bringup.cli", "train", "--iterations", "1000000", "--seed", str(seed),
            "--out", str(out)] + (["--inprocess"] if inprocess else ["--graph-log", str(out / "graph.log")])
    if cells:
        argv += ["--cells", str(cells)]
    out.mkdir(parents=True, exist_ok=True)
    label = f"{cells} cells" if cells else "one cell"
    with open(out / "train.stderr", "w") as stderr:
        proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=stderr, start_new_session=True)
    try:
        deadline = time.monotonic() + startup_s
        while not read_log(out / "train_log.jsonl"):
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"{label}: no action logged within {startup_s:.0f} s (exit {proc.poll()}); "
                                   f"see {out / 'train.stderr'}")
            time.sleep(1.0)
        first = snapshot(proc, out, inprocess)
        end = first["t"] + minutes * 60.0
        while time.monotonic() < end:
            time.sleep(min(60.0, max(0.0, end - time.monotonic())))
            now = snapshot(proc, out, inprocess)
            print(f"  {label}: {(now['t'] - first['t']) / 60:.1f} / {minutes:g} min, {now['rows'] - first['rows']} "
                  f"actions, learner at {now['learner']}", file=progress, flush=True)
            if proc.poll() is not None:
                raise RuntimeError(f"{label}: vpg train ended early (exit {proc.returncode}); see {out}")
        last = snapshot(proc, out, inprocess)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=300)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
    hours = (last["t"] - first["t"]) / 3600.0
    cpu = {}
    for pid, (name, before) in first["cpu"].items():
        after = last["cpu"].get(pid, (name, None))[1]
        if before is not None and after is not None and after - before > 0.005 * hours * 3600:
            cpu[name] = cpu.get(name, 0.0) + round(100.0 * (after - before) / (hours * 3600.0), 1)
    return {"cells": max(cells, 1), "measured_min": round(hours * 60, 2),
            "actions_per_hour": round((last["rows"] - first["rows"]) / hours, 1),
            "learner_iterations_per_hour": round((last["learner"] - first["learner"]) / hours, 1),
            "actions_per_hour_per_cell": {c: round((n - first["per_cell"].get(c, 0)) / hours, 1)
                                          for c, n in last["per_cell"].items()},
            "dropped_transitions": last["dropped"] - first["dropped"],
            "cpu_percent_per_process": dict(sorted(cpu.items(), key=lambda kv: -kv[1])),
            "cpu_percent_total": round(sum(cpu.values()), 1), "load_avg_1min": round(os.getloadavg()[0], 2)}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="vpg bench fleet", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="example: vpg bench fleet --cells 2 --minutes 30 --one-cell-minutes 15")
    parser.add_argument("--cells", type=int, default=2, help="cells of the fleet phase (default 2)")
    parser.add_argument("--minutes", type=float, default=30.0, help="measured minutes of the fleet phase (default 30)")
    parser.add_argument("--one-cell-minutes", type=float, help="measured minutes of the one-cell phase (default: --minutes)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--startup-s", type=float, default=600.0, help="how long a phase may take to log its first action")
    parser.add_argument("--keep", type=pathlib.Path, help="keep both runs (logs, checkpoints) in this folder")
    parser.add_argument("--inprocess", action="store_true",
                        help="`vpg train --inprocess` in both phases: the cells in worker processes, the learner "
                             "in the trainer's process (no ROS)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args(argv)
    if args.cells < 2 or args.minutes <= 0:
        parser.error("--cells must be at least 2 and --minutes positive")
    one_minutes = args.one_cell_minutes or args.minutes
    with tempfile.TemporaryDirectory(prefix="vpg-bench-fleet-") as scratch:
        folder = args.keep or pathlib.Path(scratch)
        try:
            one = phase(0, one_minutes, args.seed, folder, args.startup_s, sys.stderr, args.inprocess)
            fleet = phase(args.cells, args.minutes, args.seed, folder, args.startup_s, sys.stderr, args.inprocess)
        except RuntimeError as error:
            print(f"vpg bench fleet: {error}", file=sys.stderr)
            return 1
    result = {"one_cell": one, "fleet": fleet,
              "ratio_learner_iterations": round(fleet["learner_iterations_per_hour"]
                                                / max(one["learner_iterations_per_hour"], 1e-9), 2),
              "ratio_actions": round(fleet["actions_per_hour"] / max(one["actions_per_hour"], 1e-9), 2),
              "cpu_count": os.cpu_count(), "path": "inprocess" if args.inprocess else "graph"}
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    path = "in this process (cells in worker processes)" if args.inprocess else "through the node graph"
    print(f"training {path} on {os.cpu_count()} CPUs, back to back")
    for label, r in (("one cell", one), (f"{fleet['cells']} cells", fleet)):
        print(f"  {label:8s} ({r['measured_min']:.1f} min): learner {r['learner_iterations_per_hour']:.0f} "
              f"iterations/h, {r['actions_per_hour']:.0f} actions/h "
              f"({', '.join(f'{c} {v:.0f}' for c, v in r['actions_per_hour_per_cell'].items())}), "
              f"{r['dropped_transitions']} transitions dropped, CPU {r['cpu_percent_total']:.0f} %, "
              f"load {r['load_avg_1min']:.1f}")
        print("    CPU: " + ", ".join(f"{k} {v:.0f}%" for k, v in r["cpu_percent_per_process"].items()))
    print(f"  {fleet['cells']} cells / one cell: learner iterations {result['ratio_learner_iterations']:.2f}x, "
          f"actions {result['ratio_actions']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
