"""`vpg bench decision`: how long one cell's `/vpg/select_action` takes inside the running sim graph,
measured from another process, and where the graph's CPU goes meanwhile.

It starts `vpg launch sim` (sim_node, heightmap_node, policy_node, executor_node; the shipped
default policy) on a private ROS domain, waits for the first heightmap to reach the policy, then
calls `/vpg/select_action` ``--calls`` times, ``--gap-s`` apart, greedy, as a supervisor would with
the arm at home. Per call it keeps the round trip and the ``inference_ms`` the server reports; per
node process the CPU it used over the timed stretch (from /proc). ``-p NODE:NAME=VALUE`` is handed
to `vpg launch`, so a setting can be measured on and off back to back. ``--moving`` turns the
executor's autonomous loop on, so the calls compete with an arm that is working.

``--cells N`` (N >= 2) measures a fleet against one cell, back to back: first the graph of one cell
as above, then `vpg launch sim --cells N` with one caller per cell, all at once (each its own
process context and thread, as each cell's supervisor would call), and reports each cell's p50 and
p95 over the one-cell figures (target: at most 1.5x). ``--arrivals`` says when the callers call:
``lockstep`` (the default, the worst case) starts them together, ``--gap-s`` after each answer, so
their calls collide every time and one waits for the other's decision; ``independent`` gives each
caller seeded exponential pauses of mean ``--gap-s`` (Poisson arrivals, as supervisors whose actions
take their own time), in the one-cell phase too, so both phases see the same arrivals.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import random
import statistics
import sys
import time
from typing import Callable

TARGET_P50_MS = 150.0
TARGET_P95_MS = 300.0
TARGET_FLEET_RATIO = 1.5
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")
ARRIVALS = ("lockstep", "independent")


def make_pauses(arrivals: str, gap_s: float, seed: int) -> Callable[[], float]:
    """The pause before each call (s): ``gap_s`` every time (lockstep), or exponential draws of
    mean ``gap_s`` from a generator seeded ``seed`` (independent)."""
    if arrivals == "lockstep":
        return lambda: gap_s
    if arrivals != "independent":
        raise ValueError(f"arrivals must be one of {', '.join(ARRIVALS)}, got {arrivals!r}")
    if not gap_s > 0:
        raise ValueError("independent arrivals need a mean gap > 0 s")
    draws = random.Random(seed)
    return lambda: draws.expovariate(1.0 / gap_s)


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def summary(values: list[float]) -> dict:
    return {"n": len(values), "p50_ms": round(statistics.median(values), 1), "p95_ms": round(percentile(values, 0.95), 1),
            "min_ms": round(min(values), 1), "max_ms": round(max(values), 1)}


def descendants(root: int) -> dict[int, str]:
    """pid -> command name of every process below ``root`` (the launcher's nodes)."""
    parents: dict[int, int] = {}
    names: dict[int, str] = {}
    for entry in pathlib.Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        name = stat[stat.index("(") + 1:stat.rindex(")")]
        parents[int(entry.name)] = int(stat[stat.rindex(")") + 2:].split()[1])
        names[int(entry.name)] = name
    found, frontier = {}, [root]
    while frontier:
        parent = frontier.pop()
        for pid, ppid in parents.items():
            if ppid == parent and pid not in found:
                found[pid] = names[pid]
                frontier.append(pid)
    return found


def cpu_seconds(pid: int) -> float | None:
    try:
        fields = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS   # utime + stime


def node_name(pid: int, command: str) -> str:
    """The node an executable runs; a child process of a node (sim_node's renderer) is named
    after that node."""
    try:
        argv = pathlib.Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        parent = int(pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, ValueError, IndexError):
        return command
    namespace = next((a.decode(errors="replace").split(":=", 1)[1].strip("/") for a in argv
                      if a.startswith(b"__ns:=")), "")
    for part in argv[:3]:
        base = os.path.basename(part.decode(errors="replace"))
        if base.endswith("_node") or base.startswith("vpg_"):
            return f"{namespace}/{base}" if namespace else base
    if parent != pid and parent > 1:
        owner = node_name(parent, "")
        if owner.endswith("_node"):  # cell_1/sim_node too
            return f"{owner} (child process)"
    return command


def timed_calls(node, client, calls: int, pause_s: Callable[[], float], label: str, progress, before_call=None,
                executor=None) -> dict:
    """``calls`` greedy select_action round trips after one untimed answered call, each followed by a
    pause of ``pause_s()`` seconds (the first comes before the first timed call)."""
    import rclpy
    from vpg_interfaces.srv import SelectAction

    def call():
        if before_call:
            before_call()
        sent = time.perf_counter()
        future = client.call_async(SelectAction.Request(explore=False, allowed_primitives=[0, 1]))
        rclpy.spin_until_future_complete(node, future, executor=executor, timeout_sec=60.0)
        return (time.perf_counter() - sent) * 1000.0, future.result()

    deadline = time.monotonic() + 120.0
    while True:  # warm-up: the first answer proves the policy holds a heightmap
        _, answer = call()
        if answer is not None and answer.success:
            break
        if time.monotonic() > deadline:
            raise RuntimeError(f"{label}: select_action never succeeded: {answer}")
    def pause() -> None:
        pause_until = time.monotonic() + pause_s()
        while time.monotonic() < pause_until:
            rclpy.spin_once(node, executor=executor, timeout_sec=max(0.0, pause_until - time.monotonic()))

    round_trips, inference, failed = [], [], 0
    for index in range(calls):
        pause()
        elapsed_ms, answer = call()
        if answer is None or not answer.success:
            failed += 1
        else:
            round_trips.append(elapsed_ms)
            inference.append(answer.inference_ms)
        if progress and (index + 1) % 10 == 0:
            print(f"  {label}: {index + 1} / {calls} calls, last {elapsed_ms:.0f} ms", file=progress)
    if not round_trips:
        raise RuntimeError(f"{label}: none of the {calls} select_action calls succeeded")
    return {"failed": failed, "round_trip": summary(round_trips), "server_inference": summary(inference)}


def run(calls: int, gap_s: float, overrides: list[str], moving: bool, startup_s: float, baseline: bool,
        progress, arrivals: str = "lockstep") -> dict:
    from vpg_bringup.graph.process import launched_graph

    domain = 150 + os.getpid() % 60
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    import rclpy
    from vpg_interfaces.msg import Heightmap
    from vpg_interfaces.srv import SelectAction

    rclpy.init()
    node = rclpy.create_node("decision_bench")
    latest = {"msg": None, "count": 0}   # the newest heightmap only: they are 350 kB each

    def on_heightmap(msg) -> None:
        latest["msg"], latest["count"] = msg, latest["count"] + 1

    node.create_subscription(Heightmap, "/vpg/heightmap", on_heightmap, 2)
    client = node.create_client(SelectAction, "/vpg/select_action")
    result: dict = {"calls": calls, "gap_s": gap_s, "arrivals": arrivals, "moving": moving, "overrides": overrides}
    params = overrides + (["executor_node:autonomous=true"] if moving else [])
    with launched_graph("sim", params=params, domain_id=domain) as launcher:
        deadline = time.monotonic() + startup_s
        while not (client.service_is_ready() and latest["msg"] is not None):
            if time.monotonic() > deadline or launcher.poll() is not None:
                raise RuntimeError(f"the sim graph did not serve /vpg/select_action with a heightmap within "
                                   f"{startup_s:.0f} s (launcher exit {launcher.poll()})")
            rclpy.spin_once(node, timeout_sec=0.1)
        count_before, started = latest["count"], time.monotonic()
        timed = {}
        pauses = make_pauses(arrivals, gap_s, 0)
        cpu = graph_cpu(launcher.pid, lambda: timed.update(timed_calls(node, client, calls, pauses, "graph", progress)))
        window_s = time.monotonic() - started
        result["graph"] = timed
        result["graph"]["heightmaps_per_s"] = round((latest["count"] - count_before) / window_s, 2)
        result["graph"]["cpu_percent_per_process"] = cpu
        result["load_avg_1min"] = round(os.getloadavg()[0], 2)
        captured = latest["msg"]
    if baseline:
        # The baseline, same run: policy_node alone (same parameter files), answering on the last
        # heightmap the graph made, republished before every call; nothing else runs.
        publisher = node.create_publisher(Heightmap, "/vpg/heightmap", 2)
        policy_params = [o for o in overrides if o.startswith("policy_node:")]
        with launched_graph("sim", params=policy_params, domain_id=domain, nodes="policy_node") as alone:
            deadline = time.monotonic() + startup_s
            while not (client.service_is_ready() and publisher.get_subscription_count()):
                if time.monotonic() > deadline or alone.poll() is not None:
                    raise RuntimeError("policy_node alone did not serve /vpg/select_action")
                rclpy.spin_once(node, timeout_sec=0.1)
            result["alone"] = timed_calls(node, client, calls, make_pauses(arrivals, gap_s, 0), "policy_node alone",
                                          progress, before_call=lambda: publisher.publish(captured))
        result["ratio_p50"] = round(result["graph"]["round_trip"]["p50_ms"] / result["alone"]["round_trip"]["p50_ms"], 2)
        result["ratio_p95"] = round(result["graph"]["round_trip"]["p95_ms"] / result["alone"]["round_trip"]["p95_ms"], 2)
    node.destroy_node()
    rclpy.try_shutdown()
    result["targets"] = {"p50_ms": TARGET_P50_MS, "p95_ms": TARGET_P95_MS}
    return result


def graph_cpu(launcher_pid: int, window) -> dict:
    """CPU % per node process over ``window()`` (a callable that does the timed work)."""
    pids = descendants(launcher_pid)
    names = {pid: node_name(pid, cmd) for pid, cmd in pids.items()}
    before = {pid: cpu_seconds(pid) for pid in pids}
    started = time.monotonic()
    window()
    window_s = time.monotonic() - started
    cpu = {}
    for pid, first in before.items():
        last = cpu_seconds(pid)
        if first is not None and last is not None and last - first > 0.01 * window_s:
            cpu[names[pid]] = round(100.0 * (last - first) / window_s, 1)
    return dict(sorted(cpu.items(), key=lambda kv: -kv[1]))


def fleet_run(cells: int, calls: int, gap_s: float, overrides: list[str], startup_s: float, progress,
              arrivals: str = "lockstep") -> dict:
    """One cell, then ``cells`` cells with a concurrent caller each; per-cell figures and ratios."""
    import threading

    one = run(calls, gap_s, overrides, False, startup_s, False, progress, arrivals)
    from vpg_bringup.graph.process import launched_graph
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from vpg_interfaces.msg import Heightmap
    from vpg_interfaces.srv import SelectAction

    domain = 150 + os.getpid() % 60
    callers = []
    for k in range(1, cells + 1):
        context = rclpy.context.Context()
        rclpy.init(context=context)
        node = rclpy.create_node(f"decision_bench_cell_{k}", context=context)
        seen = {"count": 0}
        node.create_subscription(Heightmap, f"/cell_{k}/vpg/heightmap",
                                 lambda _msg, seen=seen: seen.update(count=seen["count"] + 1), 2)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        seen["executor"] = executor
        callers.append((f"cell_{k}", context, node, node.create_client(SelectAction, f"/cell_{k}/vpg/select_action"),
                        seen))
    result = {"calls": calls, "gap_s": gap_s, "arrivals": arrivals, "cells": cells, "one_cell": one["graph"], "fleet": {}}
    with launched_graph("sim", params=overrides, domain_id=domain, cells=cells) as launcher:
        deadline = time.monotonic() + startup_s
        for name, _context, node, client, seen in callers:
            while not (client.service_is_ready() and seen["count"] > 0):
                if time.monotonic() > deadline or launcher.poll() is not None:
                    raise RuntimeError(f"{name} did not serve select_action with a heightmap within {startup_s:.0f} s "
                                       f"(launcher exit {launcher.poll()})")
                seen["executor"].spin_once(timeout_sec=0.1)

        def all_cells() -> None:
            errors = []

            def one_caller(name, node, client, executor, seed):
                try:
                    result["fleet"][name] = timed_calls(node, client, calls, make_pauses(arrivals, gap_s, seed), name,
                                                        progress, executor=executor)
                except Exception as error:  # reported below, after the other callers finish
                    errors.append(f"{name}: {error}")

            # cell_k's pauses come from seed k - 1: the one-cell phase drew cell_1's.
            threads = [threading.Thread(target=one_caller, args=(name, node, client, seen["executor"], k))
                       for k, (name, _c, node, client, seen) in enumerate(callers)]
            for thread in threads:
                thread.start()
            for thread in threads:
                thread.join()
            if errors:
                raise RuntimeError("; ".join(errors))

        result["fleet_cpu_percent_per_process"] = graph_cpu(launcher.pid, all_cells)
        result["load_avg_1min"] = round(os.getloadavg()[0], 2)
    for _name, context, node, _client, seen in callers:
        seen["executor"].shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    base = one["graph"]["round_trip"]
    result["ratios"] = {name: {"p50": round(f["round_trip"]["p50_ms"] / base["p50_ms"], 2),
                               "p95": round(f["round_trip"]["p95_ms"] / base["p95_ms"], 2)}
                        for name, f in result["fleet"].items()}
    result["target_ratio"] = TARGET_FLEET_RATIO
    return result


def print_fleet(result: dict) -> None:
    one = result["one_cell"]["round_trip"]
    print(f"select_action from another process, {result['calls']} calls per cell, {result['arrivals']} arrivals "
          f"(gap {result['gap_s']:g} s), arm at home, load avg {result['load_avg_1min']:.1f}")
    print(f"  one cell            p50 {one['p50_ms']:6.1f} ms  p95 {one['p95_ms']:6.1f} ms")
    for name, phase in result["fleet"].items():
        rt, ratio = phase["round_trip"], result["ratios"][name]
        print(f"  {result['cells']} cells, {name:7s} p50 {rt['p50_ms']:6.1f} ms  p95 {rt['p95_ms']:6.1f} ms "
              f"({phase['failed']} failed): {ratio['p50']:.2f}x and {ratio['p95']:.2f}x the one cell")
    print(f"  target: each cell at most {result['target_ratio']:g}x the one cell")
    print("  CPU, one cell: " + ", ".join(f"{k} {v:.0f}%" for k, v in result["one_cell"]["cpu_percent_per_process"].items()))
    print(f"  CPU, {result['cells']} cells: " + ", ".join(f"{k} {v:.0f}%"
                                               for k, v in result["fleet_cpu_percent_per_process"].items()))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="vpg bench decision", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="example: vpg bench decision --calls 60 -p sim_node:camera_rate_hz=2")
    parser.add_argument("--calls", type=int, default=60, help="timed select_action calls per phase (default 60)")
    parser.add_argument("--gap-s", type=float, default=0.5,
                        help="pause between calls, s (default 0.5); with --arrivals independent, the mean pause")
    parser.add_argument("--arrivals", choices=ARRIVALS, default="lockstep",
                        help="lockstep (default): every caller pauses --gap-s after each answer, so with --cells "
                             "the calls collide (the worst case); independent: seeded exponential pauses per caller")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NODE:NAME=VALUE",
                        help="a node parameter for `vpg launch sim` (repeatable)")
    parser.add_argument("--moving", action="store_true", help="run the executor's autonomous loop meanwhile")
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip the baseline (policy_node alone on the graph's last heightmap)")
    parser.add_argument("--startup-s", type=float, default=180.0, help="how long the graph may take to serve (s)")
    parser.add_argument("--cells", type=int, default=0, metavar="N",
                        help="N >= 2: one cell, then N cells with a caller each at once; per-cell ratios")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args(argv)
    if args.calls < 1 or args.gap_s < 0:
        parser.error("--calls must be >= 1 and --gap-s >= 0")
    if args.arrivals == "independent" and not args.gap_s > 0:
        parser.error("--arrivals independent needs a mean --gap-s > 0")
    if args.cells == 1 or args.cells < 0:
        parser.error("--cells compares N >= 2 cells with one")
    if args.cells:
        if args.moving:
            parser.error("--moving applies to the one-cell measurement only")
        try:
            result = fleet_run(args.cells, args.calls, args.gap_s, args.param, args.startup_s, sys.stderr,
                               args.arrivals)
        except RuntimeError as error:
            print(f"vpg bench decision: {error}", file=sys.stderr)
            return 1
        if args.json:
            print(json.dumps(result, indent=2))
        else:
            print_fleet(result)
        return 0
    try:
        result = run(args.calls, args.gap_s, args.param, args.moving, args.startup_s, not args.no_baseline,
                     sys.stderr, args.arrivals)
    except RuntimeError as error:
        print(f"vpg bench decision: {error}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    graph = result["graph"]
    print(f"select_action from another process, {args.calls} calls a phase, "
          f"{'arm working' if result['moving'] else 'arm at home'}, load avg {result['load_avg_1min']:.1f}")
    for label, phase in (("in the sim graph", graph), ("policy_node alone", result.get("alone"))):
        if phase is None:
            continue
        rt, inf = phase["round_trip"], phase["server_inference"]
        print(f"  {label:18s} round trip p50 {rt['p50_ms']:6.1f} ms  p95 {rt['p95_ms']:6.1f} ms "
              f"(min {rt['min_ms']:.1f}, max {rt['max_ms']:.1f}, {phase['failed']} failed); "
              f"inference p50 {inf['p50_ms']:.1f} ms")
    if "ratio_p50" in result:
        print(f"  graph / alone: p50 {result['ratio_p50']:.2f}x, p95 {result['ratio_p95']:.2f}x")
    print(f"  targets in the graph: p50 <= {TARGET_P50_MS:g} ms, p95 <= {TARGET_P95_MS:g} ms")
    print(f"  heightmaps reaching this process: {graph['heightmaps_per_s']:.1f} per s")
    print("  CPU in the graph: " + ", ".join(f"{k} {v:.0f}%" for k, v in graph["cpu_percent_per_process"].items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
