"""``vpg evaluate``: test runs with the paper's metrics per scenario, through the node graph
(default) or with the same libraries in this process (--inprocess).

Each run resets the policy's weights to the checkpoint (as the original's test mode does), resets
the cell to a seeded random scene, a test case or a packed scene, and acts greedily until the table
is clear or more than 10 consecutive actions change nothing. The policy is tested with the settings
stored in its checkpoint on both paths. Writes evaluation.json, evaluation.md and evaluation.png
under --out; --json prints the summary on stdout.

--cells N spreads the runs over the N cells of one graph with one shared policy_node (`vpg launch
sim --cells N`): the same runs and seeds as with one cell, each record naming its cell.

Scenarios: --scenario (repeatable) picks them by kind; --random N and --test-cases DIR add theirs;
with none of these, the paper's: random-30 and the 11 shipped upstream test cases.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import pathlib
import sys

from vpg_bringup import evaluation
from vpg_bringup.cli_args import non_negative_int, positive_int
from vpg_bringup.policy_settings import METHODS


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vpg evaluate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--weights", type=pathlib.Path,
                        help="checkpoint to test (default: the method's shipped weights under weights/)")
    parser.add_argument("--method", choices=METHODS, default="vpg")
    parser.add_argument("--scenario", action="append", choices=evaluation.SCENARIO_KINDS, metavar="NAME",
                        help="add scenarios of this kind (repeatable): random = random drops of --random N "
                             "objects (default 30); test-cases = the files of --test-cases (default the 11 "
                             "shipped upstream cases); packed = a packed scene generated from each run's seed "
                             "(vpg_sim_bridge.packed_scenes, family drawn from the seed); packed-cases = one "
                             "scenario per shipped packed file (packed-<family>-<k>.txt)")
    parser.add_argument("--random", type=positive_int, metavar="N", help="random scenes of N objects (default 30 when "
                        "no scenario option is given)")
    parser.add_argument("--test-cases", type=pathlib.Path, metavar="DIR",
                        help="directory of upstream-format test-case files (default with no scenario "
                             "options: the 11 upstream test cases shipped in vpg_sim_bridge)")
    parser.add_argument("--max-cases", type=positive_int, help="use only the first K files of each test-case "
                        "folder (test-cases, packed-cases)")
    parser.add_argument("--runs", type=positive_int, default=30, help="runs per scenario (paper: 30)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first run; run i uses seed + i")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/evaluate"))
    parser.add_argument("--record", metavar="NAME",
                        help="record the evaluation to bags/NAME.mcap: through the graph every recorded topic "
                             "(executor_node's record_topics); with --inprocess /vpg/heightmap, the wrench, "
                             "/sim/contacts, /vpg/executor_phase and "
                             "/vpg/transitions (an existing bag is not overwritten)")
    parser.add_argument("--attach", action="store_true", help="use an already running graph instead of starting one")
    parser.add_argument("--cells", type=positive_int, metavar="N",
                        help="spread the runs over N simulated cells that share one policy_node (graph path; with "
                             "--attach, the cells cell_1..cell_N of a running `vpg launch sim --cells N`)")
    parser.add_argument("--max-no-change", type=non_negative_int, default=10,
                        help="a run fails after more than this many consecutive actions that change nothing")
    parser.add_argument("--jaw-colour-tolerance", type=float, metavar="T",
                        help="test with this colour rule instead of the checkpoint's: raised cells of two "
                             "chromaticities further apart than T between the jaws are two objects (0 = heights "
                             "only, the default; 0.03 = the rule tuned on the sim's flat-coloured blocks)")
    parser.add_argument("--learn-online", action="store_true",
                        help="--inprocess: learn from every test action, as the original VPG tests (one SGD step "
                             "on the executed sample, no replay; the weights are reset before each run as always); "
                             "by default the weights stay as loaded")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    parser.add_argument("--graph-log", type=pathlib.Path, help="write the nodes' output to this file")
    parser.add_argument("--inprocess", action="store_true",
                        help="run the same libraries in this process instead of through the node graph (faster)")
    return parser


@contextlib.contextmanager
def inprocess_backend(weights: pathlib.Path, method: str, overrides: dict | None = None, record_trace: bool = False,
                      learn_online: bool = False):
    """(cell, agent) in this process; each run as if alone (the cell's clock restarts), so
    `--runs 1 --seed S` repeats run S - seed of a longer evaluation exactly."""
    from vpg_bringup.inprocess.cell import InProcessCell
    from vpg_bringup.inprocess.policy import InProcessPolicy
    from vpg_bringup.policy_settings import checkpoint_config
    agent = InProcessPolicy(checkpoint_config(weights, method, overrides), weights=weights, reuse_forward=False,
                            test_learning=learn_online)
    with InProcessCell(restart_clock=True, record_trace=record_trace) as cell:
        yield cell, agent


def _test_parameters(weights: pathlib.Path, method: str, overrides: dict | None,
                     test_case_dir: pathlib.Path | None) -> list[str]:
    """`vpg launch --param` values that set the graph up to test ``weights``."""
    from vpg_bringup.policy_settings import launch_parameters
    params = launch_parameters(weights, method, overrides)
    if test_case_dir is not None:
        params.append(f"sim_node:test_case_roots={json.dumps([str(test_case_dir.resolve())])}")
    return params


@contextlib.contextmanager
def graph_backend(weights: pathlib.Path, method: str, attach: bool = False, record: str | None = None,
                  log_stream=None, wait_s: float = 120.0, test_case_dir: pathlib.Path | None = None,
                  overrides: dict | None = None):
    """(cell, agent) over a node graph: started here with the policy set up to test ``weights``, or
    (``attach``) one already running. ``test_case_dir``: a folder of test cases besides the shipped
    ones that /sim/reset may open (sim_node opens files under its test_case_roots only)."""
    from vpg_bringup.graph.backend import GraphAgent, GraphCell
    from vpg_bringup.graph.client import GraphClient
    from vpg_bringup.graph.process import launched_graph
    with contextlib.ExitStack() as stack:
        if not attach:
            stack.enter_context(launched_graph("sim", params=_test_parameters(weights, method, overrides, test_case_dir),
                                               record=record, log_stream=log_stream))
        client = GraphClient()
        stack.callback(client.close)
        client.wait_for_graph(timeout_s=wait_s)
        yield GraphCell(client), GraphAgent(client)


@contextlib.contextmanager
def fleet_backend(weights: pathlib.Path, method: str, cells: int, attach: bool = False, record: str | None = None,
                  log_stream=None, wait_s: float = 240.0, test_case_dir: pathlib.Path | None = None,
                  overrides: dict | None = None):
    """[EvaluationCell] of a graph of ``cells`` cells and one policy_node set up to test ``weights``
    (started here, or ``attach``: one already running); ``graph_backend``'s arguments otherwise."""
    from vpg_bringup.graph.backend import GraphAgent, GraphCell
    from vpg_bringup.graph.client import GraphClient
    from vpg_bringup.graph.launcher import cell_names
    from vpg_bringup.graph.process import launched_graph
    with contextlib.ExitStack() as stack:
        if not attach:
            stack.enter_context(launched_graph("sim", params=_test_parameters(weights, method, overrides, test_case_dir),
                                               record=record, log_stream=log_stream, cells=cells))
        fleet = []
        for name in cell_names(cells):
            client = GraphClient(f"vpg_evaluate_{name}", cell=name)
            stack.callback(client.close)
            fleet.append(evaluation.EvaluationCell(name, GraphCell(client), GraphAgent(client)))
        for member in fleet:
            member.cell.client.wait_for_graph(timeout_s=wait_s)
        yield fleet


def inprocess_recorder(name: str | None):
    """The in-process recorder of ``--record NAME`` (None without): bags/NAME.mcap under the
    repository; FileExistsError when that bag exists (a recording is not overwritten)."""
    if not name:
        return None
    from vpg_bringup.inprocess.recording import InProcessRecorder
    from vpg_bringup.policy_settings import repo_root
    bag = repo_root() / "bags" / f"{name}.mcap"
    if bag.exists():
        raise FileExistsError(f"{bag} exists: choose another --record NAME or move that bag away")
    print(f"vpg evaluate: recording /vpg/heightmap, /vpg/transitions, the wrench, /sim/contacts and "
          f"/vpg/executor_phase to {bag}", file=sys.stderr)
    return InProcessRecorder(bag)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from vpg_bringup.graph.client import GraphUnavailable
    from vpg_bringup.policy_settings import existing_weights
    from vpg_policy.checkpoint import CheckpointError
    try:
        scenarios = evaluation.scenarios(args.random, args.test_cases, args.max_cases, kinds=args.scenario or ())
        weights = existing_weights(args.weights, args.method)
    except FileNotFoundError as error:
        print(f"vpg evaluate: {error}", file=sys.stderr)
        return 2
    log_stream = open(args.graph_log, "w") if args.graph_log else None
    recorder = None
    try:
        if args.inprocess:
            recorder = inprocess_recorder(args.record)
        overrides = ({"jaw_colour_tolerance": args.jaw_colour_tolerance}
                     if args.jaw_colour_tolerance is not None else None)
        if args.learn_online and not args.inprocess:
            raise ValueError("--learn-online needs --inprocess (policy_node does not learn in tests yet)")
        if args.cells and args.inprocess:
            raise ValueError("--cells spreads runs over the cells of a node graph; --inprocess runs one cell")
        if args.cells:
            with fleet_backend(weights, args.method, args.cells, args.attach, args.record, log_stream,
                               test_case_dir=args.test_cases, overrides=overrides) as fleet:
                records = evaluation.evaluate_on_cells(fleet, scenarios, args.runs, args.seed, args.max_no_change)
        else:
            backend = (inprocess_backend(weights, args.method, overrides, record_trace=recorder is not None,
                                         learn_online=args.learn_online)
                       if args.inprocess else
                       graph_backend(weights, args.method, args.attach, args.record, log_stream,
                                     test_case_dir=args.test_cases, overrides=overrides))
            on_step = (lambda record, step, decision: recorder.write_step(step, decision)) if recorder else None
            with backend as (cell, agent):
                records = evaluation.evaluate(cell, agent, scenarios, args.runs, args.seed, args.max_no_change,
                                              on_step=on_step, learn_online=args.learn_online)
    except (FileNotFoundError, FileExistsError, ValueError, CheckpointError) as error:
        print(f"vpg evaluate: {error}", file=sys.stderr)
        return 2
    except (GraphUnavailable, RuntimeError) as error:
        print(f"vpg evaluate: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as interrupt:
        print(f"vpg evaluate: interrupted ({interrupt or 'Ctrl-C'}); the graph is stopped, no report written",
              file=sys.stderr)
        return 130
    finally:
        if recorder is not None:
            recorder.close()
        if log_stream:
            log_stream.close()
    summary = evaluation.write_reports(args.out, args.method, records, {
        "weights": str(weights), "seed": args.seed, "runs_per_scenario": args.runs,
        "path": "inprocess" if args.inprocess else "graph", "cells": args.cells or 1,
        "jaw_colour_tolerance_override": args.jaw_colour_tolerance, "learn_online": args.learn_online,
        "scenario_list": [s._asdict() for s in scenarios]})
    print(evaluation.markdown_table((args.method, evaluation.scenario_metrics(n, r)) for n, r in records.items()),
          file=sys.stderr)
    print(f"reports in {args.out}/evaluation.{{json,md,png}}", file=sys.stderr)
    if recorder is not None:
        print(f"bag {recorder.path}", file=sys.stderr)
    if args.json:
        print(json.dumps({"method": summary["method"], "scenarios": summary["scenarios"]}))
    return 0
