"""``vpg demo``: the README's main job.

Starts the whole simulated graph on this CPU (sim_node, heightmap_node, policy_node with the
shipped weights, executor_node recording to bags/), clears a shipped packed scene (blocks set flush,
which only pushes make room to grasp), a few upstream test cases and one random scene with the
greedy policy, and prints the paper's metrics table (with pushes per run), what the bag holds, and
the contact check of the bag (`vpg bag contacts`: no finger pressed on a neighbour, no push
pressed too hard).
"""
from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import sys

from vpg_bringup import evaluation
from vpg_bringup.cli_args import non_negative_int


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vpg demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--packed", type=non_negative_int, default=1,
                        help="how many shipped packed scenes to clear (vpg_sim_bridge/packed_cases, in name order)")
    parser.add_argument("--cases", type=non_negative_int, default=2, help="how many upstream test cases to clear")
    parser.add_argument("--random", type=non_negative_int, default=10, help="objects in the random scene (0: none)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--record", default=None, help="bag name (default: demo-<time>)")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/demo"))
    parser.add_argument("--graph-log", type=pathlib.Path, default=pathlib.Path("runs/demo/graph.log"),
                        help="where the nodes' own output goes")
    parser.add_argument("--json", action="store_true")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from vpg_bringup.evaluate_cli import graph_backend
    from vpg_bringup.graph.client import GraphUnavailable
    from vpg_bringup.policy_settings import default_weights
    from vpg_perception.cell_config import find_config_dir
    from vpg_sim_bridge.test_cases import packed_test_cases, test_cases_dir

    record = args.record or f"demo-{datetime.datetime.now():%Y%m%d-%H%M%S}"
    cases = sorted(test_cases_dir().glob("*.txt"))[: args.cases]
    scenarios = [evaluation.Scenario(p.stem, 0, p.name) for p in packed_test_cases()[: args.packed]]
    scenarios += [evaluation.Scenario(p.stem, 0, str(p)) for p in cases]
    if args.random:
        scenarios.append(evaluation.Scenario(f"random-{args.random}", args.random, ""))
    args.out.mkdir(parents=True, exist_ok=True)
    args.graph_log.parent.mkdir(parents=True, exist_ok=True)
    print(f"vpg demo: starting the simulated graph (node logs: {args.graph_log}), recording bags/{record}.mcap",
          file=sys.stderr, flush=True)
    with open(args.graph_log, "w") as log_stream:
        try:
            with graph_backend(default_weights("vpg"), "vpg", record=record, log_stream=log_stream,
                               wait_s=180) as (cell, agent):
                records = evaluation.evaluate(cell, agent, scenarios, runs=1, seed=args.seed, max_no_change=10)
        except (GraphUnavailable, RuntimeError) as error:
            print(f"vpg demo: {error} (node output in {args.graph_log})", file=sys.stderr)
            return 1
        except KeyboardInterrupt as interrupt:
            print(f"vpg demo: interrupted ({interrupt or 'Ctrl-C'}); the graph is stopped", file=sys.stderr)
            return 130
    summary = evaluation.write_reports(args.out, "vpg", records, {
        "weights": "shipped default", "seed": args.seed, "runs_per_scenario": 1, "bag": f"bags/{record}.mcap"})
    print(evaluation.markdown_table(("vpg", evaluation.scenario_metrics(n, r)) for n, r in records.items()))
    bag = find_config_dir().parent / "bags" / f"{record}.mcap"
    if bag.exists():
        from vpg_bringup.cli import main as vpg
        vpg(["bag", "info", str(bag)])
        vpg(["bag", "contacts", str(bag)])
    print(f"reports in {args.out}/evaluation.{{json,md,png}}; recording {bag}", file=sys.stderr)
    if args.json:
        print(json.dumps({"scenarios": summary["scenarios"], "bag": str(bag)}))
    return 0
