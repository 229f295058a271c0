"""The ``vpg`` command: one entry point for the jobs a user runs.

Each sub-command lives in the package that owns it and is imported only when called, so
``vpg --help`` is instant and a broken optional part never takes the others down.
Every handler is ``main(argv: list[str]) -> int`` with its own argparse ``--help``; a module
holding several (``module:function``) names the one to call.
"""
from __future__ import annotations

import importlib
import sys

# command words -> (module, summary)
COMMANDS: dict[tuple[str, ...], tuple[str, str]] = {
    ("launch",): ("vpg_bringup.graph.launcher", "start the node graph (sim or real), each node its own process"),
    ("demo",): ("vpg_bringup.demo", "the README demo: graph + shipped policy on test cases and a random scene"),
    ("train",): ("vpg_bringup.train_cli", "train a policy in the simulated cell or offline from bags"),
    ("evaluate",): ("vpg_bringup.evaluate_cli", "test runs with the paper's metrics, JSON + Markdown + plot"),
    ("bench", "perception"): ("vpg_perception.bench", "heightmap speed against a straight port of the original"),
    ("bench", "policy"): ("vpg_policy.bench", "select_action latency and training step time"),
    ("bench", "executor"): ("vpg_executor.bench", "UR5 IK/FK and trajectory planning speed"),
    ("bench", "recording"): ("vpg_executor.recording_bench", "how much of the fast topics executor_node's bag keeps"),
    ("bench", "decision"): ("vpg_bringup.decision_bench", "select_action latency inside the running sim graph, CPU per node"),
    ("bench", "fleet"): ("vpg_bringup.fleet_bench", "training throughput of N sim cells and one learner against one cell"),
    ("bench", "camera"): ("vpg_sim_bridge.bench", "simulated camera frame rate, at rest and with the arm moving"),
    ("calibrate",): ("vpg_bringup.calibration.cli", "camera pose in the robot frame from a checkerboard on the tool"),
    ("bag", "info"): ("vpg_executor.bag_cli", "topics, message counts and duration of a recorded bag"),
    ("bag", "repair"): ("vpg_executor.bag_repair_cli", "a complete, readable copy of a bag whose recorder was killed"),
    ("bag", "contacts"): ("vpg_executor.bag_cli:contacts_main",
                          "collisions recomputed from a simulated run's wrench and contact log"),
}


def usage() -> str:
    lines = ["usage: vpg <command> [options]   (vpg <command> --help for its options)", "", "commands:"]
    for words, (_, summary) in COMMANDS.items():
        lines.append(f"  {' '.join(words):<18} {summary}")
    return "\n".join(lines)


def resolve(argv: list[str]) -> tuple[str, list[str]] | None:
    for length in (2, 1):
        key = tuple(argv[:length])
        if key in COMMANDS:
            return COMMANDS[key][0], argv[length:]
    return None


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    found = resolve(argv)
    if found is None:
        print(f"vpg: unknown command {' '.join(argv[:2])!r}\n\n{usage()}", file=sys.stderr)
        return 2
    target, rest = found
    module_name, _, function = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as error:
        print(f"vpg: {' '.join(argv[:2])} is not available in this install ({error})", file=sys.stderr)
        return 2
    return int(getattr(module, function or "main")(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
