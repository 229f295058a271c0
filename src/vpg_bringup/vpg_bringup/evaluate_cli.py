"""``vpg evaluate``: test runs through the node graph, with the paper's metrics per scenario.

Each run resets the policy's weights to the checkpoint (as the original's test mode does), resets
the cell to a seeded random scene or a test case, and acts greedily until the table is clear or
more than 10 consecutive actions change nothing. Writes evaluation.json, evaluation.md and
evaluation.png under --out; --json prints the summary on stdout.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

from vpg_bringup.episode import RunRecord, markdown_table, scenario_metrics

METHODS = ("vpg", "grasping-only", "reactive")


def default_test_case_dir() -> pathlib.Path:
    from vpg_perception.cell_config import find_config_dir
    return find_config_dir().parent.parent / "shared" / "vpg_objects" / "test-cases"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vpg evaluate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--weights", type=pathlib.Path, help="checkpoint to test (default: the shipped weights)")
    parser.add_argument("--method", choices=METHODS, default="vpg")
    parser.add_argument("--random", type=int, metavar="N", help="random scenes of N objects (default 30 when "
                        "neither --random nor --test-cases is given)")
    parser.add_argument("--test-cases", type=pathlib.Path, metavar="DIR",
                        help="directory of upstream-format test-case files (default with no scenario "
                             "options: ../shared/vpg_objects/test-cases)")
    parser.add_argument("--max-cases", type=int, help="use only the first K test-case files")
    parser.add_argument("--runs", type=int, default=30, help="runs per scenario (paper: 30)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first run; run i uses seed + i")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/evaluate"))
    parser.add_argument("--record", metavar="NAME", help="record the whole evaluation to bags/NAME.mcap")
    parser.add_argument("--attach", action="store_true", help="use an already running graph instead of starting one")
    parser.add_argument("--max-no-change", type=int, default=10)
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--graph-log", type=pathlib.Path, help="write the nodes' output to this file")
    parser.add_argument("--inprocess", action="store_true",
                        help="run the same libraries in this process instead of through the node graph (faster)")
    return parser


def scenarios_of(args) -> list[tuple[str, int, str]]:
    """(scenario name, num_objects, test_case path) for every scenario to run."""
    scenarios = []
    use_defaults = args.random is None and args.test_cases is None
    if args.random is not None or use_defaults:
        n = args.random if args.random is not None else 30
        scenarios.append((f"random-{n}", n, ""))
    if args.test_cases is not None or use_defaults:
        folder = args.test_cases or default_test_case_dir()
        files = sorted(p for p in pathlib.Path(folder).glob("*.txt"))
        if not files:
            raise FileNotFoundError(f"no test-case .txt files in {folder}")
        for path in files[: args.max_cases] if args.max_cases else files:
            scenarios.append((path.stem, 0, str(path.resolve())))
    return scenarios


SHIPPED_WEIGHTS = pathlib.Path("weights/vpg_default.pt")
# Action-selection settings a checkpoint was trained with, which testing must use too.
TESTED_SETTINGS = ("use_object_mask", "mask_height_m", "mask_dilation_m", "grasp_top_layer_m",
                   "single_object_grasps", "jaw_opening_m", "jaw_pad_width_m", "jaw_grasp_depth_m",
                   "jaw_colour_tolerance")


def shipped_weights() -> pathlib.Path:
    from vpg_perception.cell_config import find_config_dir
    return find_config_dir().parent / SHIPPED_WEIGHTS


def checkpoint_settings(path: pathlib.Path) -> dict:
    """The stored policy settings of a vpg_policy checkpoint ({} when it has none)."""
    import torch
    try:
        stored = torch.load(path, map_location="cpu", weights_only=True).get("config", {})
    except Exception as error:  # noqa: BLE001 - any unreadable file gets the same clear message
        raise FileNotFoundError(f"cannot read checkpoint {path}: {error}") from error
    return {k: stored[k] for k in TESTED_SETTINGS if k in stored}


def policy_params(args) -> list[str]:
    weights = args.weights or shipped_weights()
    if not weights.is_file():
        raise FileNotFoundError(f"weights file {weights} does not exist")
    params = [f"policy_node:method={args.method}", "policy_node:training=false",
              f"policy_node:weights={weights.resolve()}"]
    params += [f"policy_node:{k}={str(v).lower() if isinstance(v, bool) else v}"
               for k, v in checkpoint_settings(weights).items()]
    return params


def evaluate_scenarios(client, scenarios, runs: int, seed: int, max_no_change: int, progress=sys.stderr):
    from vpg_bringup.run_loop import run_episode
    records: dict[str, list[RunRecord]] = {}
    total = len(scenarios) * runs
    started = time.monotonic()
    done = 0
    for name, num_objects, test_case in scenarios:
        for i in range(runs):
            record = run_episode(client, name, num_objects, test_case, seed + i, explore=False,
                                 reset_weights=True, max_no_change=max_no_change)
            records.setdefault(name, []).append(record)
            done += 1
            elapsed = time.monotonic() - started
            eta = elapsed / done * (total - done)
            print(f"[evaluate {done}/{total}, ETA {eta / 60:.1f} min] {name} seed {seed + i}: "
                  f"{record.grasp_successes}/{record.num_objects} objects in {record.actions} actions "
                  f"({record.grasp_attempts} grasps), {record.end_reason}", file=progress, flush=True)
    return records


def write_reports(out: pathlib.Path, method: str, records: dict[str, list[RunRecord]], extra: dict) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    metrics = {name: scenario_metrics(name, runs) for name, runs in records.items()}
    summary = {
        "method": method,
        **extra,
        "scenarios": {name: m.as_dict() for name, m in metrics.items()},
        "runs": {name: [r.as_dict() for r in runs] for name, runs in records.items()},
    }
    (out / "evaluation.json").write_text(json.dumps(summary, indent=2))
    table = markdown_table((method, m) for m in metrics.values())
    (out / "evaluation.md").write_text(f"# Evaluation ({method})\n\n{table}\n")
    plot_metrics(out / "evaluation.png", method, metrics)
    return summary


def plot_metrics(path: pathlib.Path, method: str, metrics) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    names = list(metrics)
    fig, ax = plt.subplots(figsize=(max(6, 0.7 * len(names) + 3), 4))
    width = 0.27
    for k, (key, label) in enumerate([("completion", "completion"), ("grasp_success", "grasp success"),
                                      ("action_efficiency", "action efficiency")]):
        ax.bar([i + (k - 1) * width for i in range(len(names))], [getattr(metrics[n], key) for n in names],
               width, label=label)
    ax.set_xticks(range(len(names)), names, rotation=45, ha="right")
    ax.set_ylabel("%")
    ax.set_ylim(0, 105)
    ax.set_title(f"VPG-ROS evaluation: {method}")
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        scenarios = scenarios_of(args)
        params = policy_params(args)
    except FileNotFoundError as error:
        print(f"vpg evaluate: {error}", file=sys.stderr)
        return 2
    if args.inprocess:
        return _main_inprocess(args, scenarios)
    from vpg_bringup.graph_client import GraphClient, GraphUnavailable
    from vpg_bringup.graph_process import launched_graph

    log_stream = open(args.graph_log, "w") if args.graph_log else None
    try:
        if args.attach:
            client = GraphClient()
            records = _run(client, scenarios, args)
        else:
            with launched_graph("sim", params=params, record=args.record, log_stream=log_stream):
                client = GraphClient()
                records = _run(client, scenarios, args)
    except (GraphUnavailable, RuntimeError) as error:
        print(f"vpg evaluate: {error}", file=sys.stderr)
        return 1
    finally:
        if log_stream:
            log_stream.close()
    summary = write_reports(args.out, args.method, records, {
        "weights": str(args.weights) if args.weights else "shipped default", "seed": args.seed,
        "runs_per_scenario": args.runs})
    print(markdown_table((args.method, scenario_metrics(n, r)) for n, r in records.items()), file=sys.stderr)
    print(f"reports in {args.out}/evaluation.{{json,md,png}}", file=sys.stderr)
    if args.json:
        print(json.dumps({"method": summary["method"], "scenarios": summary["scenarios"]}))
    return 0


def _main_inprocess(args, scenarios) -> int:
    from vpg_bringup.inprocess_evaluate import evaluate_inprocess
    from vpg_policy.checkpoint import CheckpointError
    try:
        records, weights = evaluate_inprocess(args, scenarios)
    except (FileNotFoundError, ValueError, CheckpointError) as error:
        print(f"vpg evaluate: {error}", file=sys.stderr)
        return 2
    summary = write_reports(args.out, args.method, records, {
        "weights": weights, "seed": args.seed, "runs_per_scenario": args.runs, "path": "inprocess"})
    print(markdown_table((args.method, scenario_metrics(n, r)) for n, r in records.items()), file=sys.stderr)
    print(f"reports in {args.out}/evaluation.{{json,md,png}}", file=sys.stderr)
    if args.json:
        print(json.dumps({"method": summary["method"], "scenarios": summary["scenarios"]}))
    return 0


def _run(client, scenarios, args):
    try:
        client.wait_for_graph()
        return evaluate_scenarios(client, scenarios, args.runs, args.seed, args.max_no_change)
    finally:
        client.close()
