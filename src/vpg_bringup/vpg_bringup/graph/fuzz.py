"""Random requests against a running graph: /sim/reset, /vpg/select_action and /vpg/execute with
random field values (NaN, infinities, huge numbers, random strings, out-of-range indices), to show
that every node keeps answering and refuses what it cannot do, with a reason.

``python -m vpg_bringup.graph.fuzz --requests 1000`` starts the sim graph recording a bag, sends the
requests, then one normal reset + select + grasp, and checks every trajectory of the bag against
the joint limits; it prints a JSON report (counts, refusal reasons). Seeded: the same --seed sends
the same requests.
"""
from __future__ import annotations

import argparse
import collections
import json
import math
import pathlib
import random
import re
import string
import sys
import time

HUGE = (1e30, -1e30, 1e308, -1e308, float("nan"), float("inf"), -float("inf"))


def _float(rng: random.Random, sane: tuple[float, float]) -> float:
    return rng.choice(HUGE) if rng.random() < 0.5 else rng.uniform(*sane)


def _int(rng: random.Random, bits: int, signed: bool, sane: tuple[int, int]) -> int:
    if rng.random() < 0.5:
        return rng.randint(*sane)
    low, high = (-(1 << (bits - 1)), (1 << (bits - 1)) - 1) if signed else (0, (1 << bits) - 1)
    return rng.choice((low, high, rng.randint(low, high)))


def _text(rng: random.Random) -> str:
    choices = ["", "test-10-obj-00.txt", "../../etc/passwd", "/etc/passwd", "/", "/dev/zero", "nan", "\x00",
               "test-10-obj-99.txt", "a" * 5000]
    if rng.random() < 0.5:
        return rng.choice(choices)
    return "".join(rng.choice(string.printable) for _ in range(rng.randint(1, 60)))


def reset_request(rng: random.Random):
    from vpg_interfaces.srv import ResetScene
    return ResetScene.Request(num_objects=_int(rng, 32, False, (0, 4)),
                              test_case=_text(rng) if rng.random() < 0.7 else "",
                              seed=_int(rng, 64, True, (0, 1000)))


def select_request(rng: random.Random):
    from vpg_interfaces.srv import SelectAction
    allowed = [rng.randint(0, 255) if rng.random() < 0.5 else rng.randint(0, 1) for _ in range(rng.randint(0, 4))]
    return SelectAction.Request(explore=rng.random() < 0.5, allowed_primitives=allowed)


def execute_goal(rng: random.Random):
    from vpg_interfaces.action import ExecutePrimitive
    goal = ExecutePrimitive.Goal()
    a = goal.action
    a.primitive = _int(rng, 8, False, (0, 1))
    a.pixel_row = _int(rng, 32, True, (0, 223))
    a.pixel_col = _int(rng, 32, True, (0, 223))
    a.rotation_index = _int(rng, 32, True, (0, 15))
    a.angle = _float(rng, (-7.0, 7.0))
    a.grasp_depth = _float(rng, (0.0, 0.05)) if rng.random() < 0.5 else 0.0
    if rng.random() < 0.5:
        a.pose.header.frame_id = rng.choice(["base", "", "base_link", "map", _text(rng)])
        a.pose.pose.position.x = _float(rng, (-0.8, -0.2))
        a.pose.pose.position.y = _float(rng, (-0.3, 0.3))
        a.pose.pose.position.z = _float(rng, (-0.1, 0.3))
    return goal


def reason_of(message: str) -> str:
    """A refusal message with its numbers taken out, so equal reasons count together."""
    return re.sub(r"-?\d+(\.\d+)?(e[-+]?\d+)?|nan|inf", "#", message)[:120]


class Tally:
    def __init__(self):
        self.sent = 0
        self.answered = 0
        self.succeeded = 0
        self.refused: collections.Counter = collections.Counter()
        self.unanswered = 0

    def add(self, answered: bool, success: bool = False, message: str = "") -> None:
        self.sent += 1
        if not answered:
            self.unanswered += 1
            return
        self.answered += 1
        if success:
            self.succeeded += 1
        else:
            self.refused[reason_of(message)] += 1

    def as_dict(self) -> dict:
        return {"sent": self.sent, "answered": self.answered, "succeeded": self.succeeded,
                "refused": sum(self.refused.values()), "unanswered": self.unanswered,
                "refusal_reasons": dict(self.refused.most_common())}


def fuzz(client, requests: int, seed: int, timeout_s: float = 120.0, progress=sys.stderr) -> dict:
    """Send ``requests`` random requests to each of the three interfaces (interleaved)."""
    from vpg_bringup.graph.client import GraphUnavailable
    rng = random.Random(seed)
    tallies = {"/sim/reset": Tally(), "/vpg/select_action": Tally(), "/vpg/execute": Tally()}
    started = time.monotonic()
    for k in range(requests):
        for name in tallies:
            try:
                if name == "/sim/reset":
                    answer = client._call(client.reset_client, reset_request(rng), timeout_s, name)
                    tallies[name].add(True, answer.success, answer.message)
                elif name == "/vpg/select_action":
                    answer = client._call(client.select_client, select_request(rng), timeout_s, name)
                    tallies[name].add(True, answer.success, answer.message)
                else:
                    step = client.execute(execute_goal(rng).action, timeout_s=timeout_s)
                    tallies[name].add(True, step.ok, step.message)
            except GraphUnavailable:
                tallies[name].add(False)
        if progress is not None and (k + 1) % 10 == 0:
            print(f"[fuzz {k + 1}/{requests}, {time.monotonic() - started:.0f} s]", file=progress, flush=True)
    return {name: tally.as_dict() for name, tally in tallies.items()}


def normal_step(client) -> dict:
    """A reset to a shipped test case, a greedy decision and its execution: the graph still works."""
    n = client.reset_scene(0, "test-10-obj-00.txt", 0)
    response = client.select(explore=False, fresh_after_ns=client.sim_now_ns())
    step = client.execute(response.action)
    return {"objects": n, "decision": response.message, "ok": step.ok, "message": step.message,
            "grasp_success": step.grasp_success}


def trajectories_within_limits(bag: pathlib.Path) -> dict:
    """Every joint trajectory the executor sent in ``bag`` (its /vpg/executor_trajectory copy,
    whichever interface carried it), recomputed against the sim cell's joint limits."""
    import numpy as np
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory
    from vpg_executor.config import ExecutorConfig, executor_parameters
    from vpg_executor.recorder import read_messages
    from vpg_executor.trajectory import check_limits
    from vpg_perception.cell_config import find_config_dir
    limits = ExecutorConfig.from_parameters(executor_parameters(find_config_dir())).limits
    count, worst = 0, 0.0
    for record in read_messages(bag):
        if record.topic != "/vpg/executor_trajectory":  # whichever interface carried it
            continue
        msg = deserialize_message(record.data, JointTrajectory)
        times = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points])
        positions = np.array([p.positions for p in msg.points])
        report = check_limits(times, positions, limits)
        count += 1
        worst = max(worst, report.position_ratio, report.velocity_ratio, report.acceleration_ratio)
    return {"trajectories": count, "worst_limit_ratio": worst, "within_limits": worst <= 1.0}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m vpg_bringup.graph.fuzz", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--requests", type=int, default=1000, help="random requests per interface")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--record", default=f"fuzz-{int(time.time())}", help="bag name under bags/")
    parser.add_argument("--graph-log", type=pathlib.Path, help="write the nodes' output to this file")
    args = parser.parse_args(argv)
    from vpg_bringup.graph.client import GraphClient
    from vpg_bringup.graph.process import launched_graph
    from vpg_bringup.policy_settings import repo_root
    log_stream = open(args.graph_log, "w") if args.graph_log else None
    started = time.monotonic()
    try:
        with launched_graph("sim", record=args.record, log_stream=log_stream):
            client = GraphClient()
            try:
                client.wait_for_graph(timeout_s=180)
                report = {"requests_per_interface": args.requests, "seed": args.seed,
                          "interfaces": fuzz(client, args.requests, args.seed)}
                report["normal_step_after"] = normal_step(client)
            finally:
                client.close()
    finally:
        if log_stream:
            log_stream.close()
    bag = repo_root() / "bags" / f"{args.record}.mcap"
    report["bag"] = str(bag)
    report["bag_trajectories"] = trajectories_within_limits(bag)
    report["wall_s"] = round(time.monotonic() - started, 1)
    print(json.dumps(report, indent=1, default=lambda v: None if isinstance(v, float) and math.isnan(v) else v))
    ok = (all(t["unanswered"] == 0 for t in report["interfaces"].values()) and report["normal_step_after"]["ok"]
          and report["bag_trajectories"]["within_limits"])
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
