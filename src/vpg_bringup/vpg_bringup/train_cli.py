"""``vpg train``: self-supervised training in the simulated cell, through the node graph (default),
with the same libraries in this process (--inprocess, faster), or offline from MCAP bags (--bags).

Runs the paper's protocol (vpg_bringup.training): scenes of 10 random objects, epsilon-greedy
actions, learning after every action, a new scene when the table is clear or after more than 10
actions without change. --scenario packed trains on packed scenes instead (blocks set flush, most
of which only a push makes room to grasp), --scenario mixed on a seeded mix of both
(--packed-fraction). Writes a JSON-lines log (train_log.jsonl, one row schema for both paths; each
row says whether its scene was random or packed), train_config.json (the settings and the scene
mix), a plot like the paper's Fig. 4 (train_curve.png) and checkpoints under <out>/checkpoints; a second
call with the same --out resumes: in-process from latest.pt (the log is cut back to it), through
the graph from the log (policy_node resumes its own latest.pt).
"""
from __future__ import annotations

import argparse
import contextlib
import json
import pathlib
import sys

from vpg_bringup import training
from vpg_bringup.cli_args import bag_files, fraction, positive_float, positive_int
from vpg_bringup.policy_settings import METHODS


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vpg train", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--method", choices=METHODS, default="vpg")
    parser.add_argument("--iterations", type=positive_int, default=2500, help="actions to train for (paper: 2500)")
    parser.add_argument("--objects", type=positive_int, default=10, help="random objects per training scene")
    parser.add_argument("--scenario", choices=training.TRAINING_SCENARIOS, default=training.RANDOM,
                        help="training scenes: random = random drops of --objects (the paper's protocol, "
                             "default); packed = a packed scene per episode (vpg_sim_bridge.packed_scenes, "
                             "seed --seed + episode); mixed = each episode packed with probability "
                             "--packed-fraction, else a random drop (drawn from --seed, so a resumed run gets "
                             "the same scenes)")
    parser.add_argument("--packed-scene", action="append", metavar="REQUEST",
                        help="--scenario packed/mixed: the scene request of a packed episode, repeatable (each "
                             "packed episode draws one, seeded): packed (the generator's family draw, default) "
                             "or packed:<family>, e.g. packed:locked_grid (blocks no grasp can start)")
    parser.add_argument("--packed-fraction", type=fraction, metavar="F",
                        help=f"--scenario mixed: share of packed episodes, between 0 and 1 exclusive "
                             f"(default {training.DEFAULT_PACKED_FRACTION})")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/train"))
    parser.add_argument("--record", metavar="NAME", help="also record the training run to bags/NAME.mcap")
    parser.add_argument("--graph-log", type=pathlib.Path, help="write the nodes' output to this file")
    parser.add_argument("--transport", choices=("shm", "udp"),
                        help="through the graph: the nodes' Fast DDS transports (vpg launch --transport; udp "
                             "moves every byte as between hosts)")
    parser.add_argument("--start-discovery-server", type=positive_int, metavar="PORT",
                        help="through the graph: find the nodes through a Fast DDS discovery server on this "
                             "UDP port instead of multicast (vpg launch --start-discovery-server)")
    parser.add_argument("--cells", type=positive_int, metavar="N",
                        help="train in N simulated cells at once (vpg launch sim --cells N): one policy_node "
                             "learns from all of them; each cell has its own scene seeds "
                             "(--seed + 1000 (k - 1) + episode) and the log names the cell of each action. "
                             "With --inprocess: N cells in worker processes, one learner in this process")
    parser.add_argument("--inprocess", action="store_true",
                        help="run the same libraries in this process instead of through the node graph (faster)")
    parser.add_argument("--minutes", type=positive_float, help="stop (and save) after this wall-clock time")
    parser.add_argument("--checkpoint-every", type=positive_int, default=100,
                        help="--inprocess: save <out>/checkpoints/latest.pt every this many iterations "
                             "(through the graph policy_node saves every save_interval)")
    parser.add_argument("--threads", type=positive_int, default=2, help="--inprocess/--bags: torch CPU threads")
    parser.add_argument("--learning-rate", type=positive_float, help="--inprocess/--bags: override config/policy.yaml")
    parser.add_argument("--object-mask", action=argparse.BooleanOptionalAction, default=None,
                        help="--inprocess/--bags: act only at or near objects (default: config/policy.yaml)")
    parser.add_argument("--push-reward", choices=("changed", "in_view"),
                        help="--inprocess/--bags: changed (the paper's 0.5 for any push that changes the scene) "
                             "or in_view (nothing for a push that shoves objects out of the workspace); "
                             "default: config/policy.yaml")
    parser.add_argument("--bags", type=pathlib.Path, nargs="+", metavar="BAG",
                        help="train offline on the transitions recorded in these MCAP bags")
    parser.add_argument("--weights", type=pathlib.Path, help="--bags: start from this checkpoint")
    parser.add_argument("--epochs", type=positive_int, default=3, help="--bags: passes over the training part")
    parser.add_argument("--max-transitions", type=positive_int, metavar="N",
                        help="--bags: use only the first N transitions of each bag")
    parser.add_argument("--holdout", type=fraction, default=0.25,
                        help="--bags: fraction of each bag's transitions (its last ones) held back for testing")
    return parser


def inprocess_learner(args, run: training.TrainingRun, log_path: pathlib.Path):
    """(InProcessPolicy, log rows kept, the checkpoint resumed from or ""): resumed from
    <out>/checkpoints/latest.pt when there is one, the log cut back to it; else a fresh network and
    no log."""
    from vpg_bringup.inprocess.policy import InProcessPolicy
    from vpg_bringup.policy_settings import make_policy_config
    latest = args.out / "checkpoints" / "latest.pt"
    overrides = {"device": "cpu", "num_threads": args.threads}
    if args.learning_rate is not None:
        overrides["learning_rate"] = args.learning_rate
    if args.object_mask is not None:
        overrides["use_object_mask"] = args.object_mask
    if args.push_reward is not None:
        overrides["push_reward"] = args.push_reward
    config = make_policy_config(args.method, args.seed, overrides)
    resume = latest.is_file()
    agent = InProcessPolicy(config, checkpoint_dir=latest.parent, resume=resume)
    run.iteration = agent.trainer.iteration
    rows = training.cut_log(log_path, run.iteration) if resume else []
    if not resume and log_path.exists():
        log_path.unlink()
    return agent, rows, str(latest) if resume else ""


@contextlib.contextmanager
def inprocess_backend(args, run: training.TrainingRun, log_path: pathlib.Path):
    """(cell, agent, recorder) in this process; resumes from <out>/checkpoints/latest.pt."""
    from vpg_bringup.inprocess.cell import InProcessCell
    from vpg_bringup.policy_settings import repo_root
    agent, rows, resumed = inprocess_learner(args, run, log_path)
    config = agent.config
    _resume_from(rows, run, resumed)
    (args.out / "train_config.json").write_text(json.dumps(
        {"method": args.method, "objects": args.objects, "seed": args.seed, "iterations": args.iterations,
         **training.scenario_summary(run), "path": "inprocess", "policy": config.as_dict()}, indent=2))
    recorder = None
    if args.record:
        from vpg_bringup.inprocess.recording import InProcessRecorder
        bag = repo_root() / "bags" / f"{args.record}.mcap"
        if bag.exists():
            bag = bag.with_name(f"{args.record}_from{run.iteration}.mcap")
        recorder = InProcessRecorder(bag)
        print(f"vpg train: recording /vpg/heightmap and /vpg/transitions to {bag}", file=sys.stderr)
    try:
        with InProcessCell() as cell:
            yield cell, agent, recorder
    finally:
        if recorder is not None:
            recorder.close()
        # The log ends where the checkpoint does, so a resumed run repeats nothing.
        training.cut_log(log_path, agent.trainer.iteration)


# Training in simulated cells: a stopped cell is re-armed as an operator would, and a cell whose
# actions keep not running (5 in a row, re-arms included) stops instead of filling the run with refusals.
SIM_TRAINING_FAULTS = {"rearm_simulated": True, "max_failed_in_a_row": 5}


@contextlib.contextmanager
def graph_backend(args, run: training.TrainingRun, log_path: pathlib.Path):
    """(cell, agent, None) over a graph started here; policy_node learns from /vpg/transitions and
    resumes from <out>/checkpoints/latest.pt; the log says where the run was."""
    from vpg_bringup.graph.backend import GraphAgent, GraphCell
    from vpg_bringup.graph.client import GraphClient
    from vpg_bringup.graph.process import launched_graph
    rows = training.read_log(log_path)
    run.iteration = rows[-1]["iteration"] if rows else 0
    if run.iteration >= args.iterations:  # nothing to do: do not start a graph for it
        yield None, None, None
        return
    _resume_from(rows, run, str(log_path) if rows else "")
    (args.out / "train_config.json").write_text(json.dumps(
        {"method": args.method, "objects": args.objects, "seed": args.seed, "iterations": args.iterations,
         **training.scenario_summary(run), "path": "graph"}, indent=2))
    # weights= (empty): train from the seeded initial network, not from config/policy.yaml's shipped weights.
    params = [f"policy_node:method={args.method}", "policy_node:training=true", "policy_node:weights=",
              f"policy_node:checkpoint_dir={(args.out / 'checkpoints').resolve()}", "policy_node:resume=true"]
    graph_log = open(args.graph_log, "w") if args.graph_log else None
    try:
        with launched_graph("sim", params=params, record=args.record, log_stream=graph_log,
                            discovery_server_port=args.start_discovery_server, transport=args.transport):
            client = GraphClient()
            try:
                client.wait_for_graph(timeout_s=180)
                yield GraphCell(client, **SIM_TRAINING_FAULTS), GraphAgent(client), None
            finally:
                client.close()
    finally:
        if graph_log:
            graph_log.close()


def train_cells(args, run: training.TrainingRun, log_path: pathlib.Path) -> tuple[int, str]:
    """``--cells N``: a graph of N cells and one learner, one episode loop per cell
    (vpg_bringup.fleet_training); resumes from the log like the graph path."""
    import signal
    import threading
    from vpg_bringup import fleet_training
    from vpg_bringup.graph.backend import GraphAgent, GraphCell
    from vpg_bringup.graph.client import GraphClient
    from vpg_bringup.graph.launcher import cell_names
    from vpg_bringup.graph.process import launched_graph
    rows = training.read_log(log_path)
    run.iteration = rows[-1]["iteration"] if rows else 0
    run.wall_offset_s = rows[-1]["wall_s"] if rows else 0.0
    if run.iteration >= args.iterations:
        print(f"vpg train: {args.out} already holds {run.iteration} iterations (>= --iterations)", file=sys.stderr)
        return run.iteration, ""
    names = cell_names(args.cells)
    (args.out / "train_config.json").write_text(json.dumps(
        {"method": args.method, "objects": args.objects, "seed": args.seed, "iterations": args.iterations,
         **training.scenario_summary(run), "path": "graph", "cells": names,
         "cell_seeds": {n: fleet_training.cell_seed(args.seed, k) for k, n in enumerate(names, 1)}}, indent=2))
    params = [f"policy_node:method={args.method}", "policy_node:training=true", "policy_node:weights=",
              f"policy_node:checkpoint_dir={(args.out / 'checkpoints').resolve()}", "policy_node:resume=true"]
    stop = threading.Event()
    graph_log = open(args.graph_log, "w") if args.graph_log else None
    clients = []
    try:
        with launched_graph("sim", params=params, record=args.record, log_stream=graph_log, cells=args.cells,
                            discovery_server_port=args.start_discovery_server, transport=args.transport):
            # SIGTERM ends the run after the actions in hand, like Ctrl-C.
            previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
            try:
                clients = [GraphClient(f"vpg_supervisor_{n}", cell=n) for n in names]
                for client in clients:
                    client.wait_for_graph(timeout_s=240)
                cells = [fleet_training.FleetCell(n, GraphCell(c, **SIM_TRAINING_FAULTS), GraphAgent(c),
                                                   fleet_training.cell_seed(args.seed, k))
                         for k, (n, c) in enumerate(zip(names, clients), 1)]
                fleet_training.resume_cells(cells, rows)
                if rows:
                    print(f"vpg train: resuming from {log_path} at iteration {run.iteration}", file=sys.stderr)
                return fleet_training.train_fleet(cells, run, log_path, stop,
                                                  weights_version=lambda: clients[0].weights_version)
            finally:
                signal.signal(signal.SIGTERM, previous)
                for client in clients:
                    client.close()
    finally:
        if graph_log:
            graph_log.close()


def train_cells_inprocess(args, run: training.TrainingRun, log_path: pathlib.Path) -> tuple[int, str]:
    """``--inprocess --cells N``: N simulated cells in worker processes (inprocess.worker_cell), one
    learner in this process (vpg_bringup.fleet_training, as through the graph); resumes from
    <out>/checkpoints/latest.pt, the log cut back to it."""
    import signal
    import threading
    from vpg_bringup import fleet_training
    from vpg_bringup.graph.launcher import cell_names
    from vpg_bringup.inprocess.worker_cell import WorkerCell
    policy, rows, resumed = inprocess_learner(args, run, log_path)
    if run.iteration >= args.iterations:
        print(f"vpg train: {args.out} already holds {run.iteration} iterations (>= --iterations)", file=sys.stderr)
        return run.iteration, ""
    run.wall_offset_s = rows[-1]["wall_s"] if rows else 0.0
    if resumed:
        print(f"vpg train: resuming from {resumed} at iteration {run.iteration}", file=sys.stderr)
    names = cell_names(args.cells)
    (args.out / "train_config.json").write_text(json.dumps(
        {"method": args.method, "objects": args.objects, "seed": args.seed, "iterations": args.iterations,
         **training.scenario_summary(run), "path": "inprocess", "cells": names,
         "cell_seeds": {n: fleet_training.cell_seed(args.seed, k) for k, n in enumerate(names, 1)},
         "policy": policy.config.as_dict()}, indent=2))
    stop = threading.Event()
    workers = []
    previous = signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        for name in names:
            workers.append(WorkerCell(name))
            print(f"vpg train: {name} runs in worker process {workers[-1].pid}", file=sys.stderr, flush=True)
        cells = [fleet_training.FleetCell(n, w, policy.for_cell(n, args.checkpoint_every),
                                          fleet_training.cell_seed(args.seed, k))
                 for k, (n, w) in enumerate(zip(names, workers), 1)]
        fleet_training.resume_cells(cells, rows)
        return fleet_training.train_fleet(cells, run, log_path, stop,
                                          weights_version=lambda: policy.trainer.iteration)
    finally:
        signal.signal(signal.SIGTERM, previous)
        policy.save()
        # The log ends where the checkpoint does, so a resumed run repeats nothing.
        training.cut_log(log_path, policy.trainer.iteration)
        for worker in workers:
            worker.close()


def _resume_from(rows: list[dict], run: training.TrainingRun, source: str) -> None:
    run.episode = rows[-1]["episode"] + 1 if rows else 0
    run.wall_offset_s = rows[-1]["wall_s"] if rows else 0.0
    if source:
        print(f"vpg train: resuming from {source} at iteration {run.iteration}, episode {run.episode}",
              file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.packed_fraction is not None and args.scenario != training.MIXED:
        parser.error(f"--packed-fraction applies to --scenario mixed only (got --scenario {args.scenario})")
    if args.bags and args.scenario != training.RANDOM:
        parser.error("--scenario chooses the scenes of training in the cell; --bags trains on recorded transitions")
    if args.bags and args.cells:
        parser.error("--cells trains in running cells; --bags trains on recorded transitions (of any cells)")
    if args.bags:
        from vpg_bringup.offline.train import train_offline
        try:
            args.bags = bag_files(args.bags)
        except FileNotFoundError as error:
            print(f"vpg train: {error}", file=sys.stderr)
            return 2
        return train_offline(args)
    from vpg_bringup.graph.client import GraphUnavailable
    args.out.mkdir(parents=True, exist_ok=True)
    log_path = args.out / "train_log.jsonl"
    packed_fraction = (args.packed_fraction if args.packed_fraction is not None
                       else training.DEFAULT_PACKED_FRACTION)
    if args.packed_scene and args.scenario == training.RANDOM:
        parser.error("--packed-scene applies to --scenario packed or mixed")
    try:
        run = training.TrainingRun(args.iterations, args.objects, args.seed, checkpoint_every=args.checkpoint_every,
                                   minutes=args.minutes, scenario=args.scenario, packed_fraction=packed_fraction,
                                   packed_requests=tuple(args.packed_scene or ("packed",)))
    except ValueError as error:
        parser.error(str(error))
    if args.inprocess and (args.transport or args.start_discovery_server):
        parser.error("--transport and --start-discovery-server configure the node graph; not with --inprocess")
    if args.cells and args.inprocess and args.record:
        parser.error("--record with --inprocess records one cell; --cells N records a bag per cell through the graph")
    backend = inprocess_backend if args.inprocess else graph_backend
    reason = ""
    try:
        if args.cells and args.inprocess:
            _, reason = train_cells_inprocess(args, run, log_path)
        elif args.cells:
            _, reason = train_cells(args, run, log_path)
        else:
            with backend(args, run, log_path) as (cell, agent, recorder):
                if run.iteration >= args.iterations:
                    print(f"vpg train: {args.out} already holds {run.iteration} iterations (>= --iterations)",
                          file=sys.stderr)
                else:
                    _, reason = training.train(cell, agent, run, log_path, recorder)
    except (GraphUnavailable, RuntimeError) as error:
        print(f"\nvpg train: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as interrupt:
        print(f"\nvpg train: interrupted ({interrupt or 'Ctrl-C'}) before training started; the graph is stopped",
              file=sys.stderr)
        return 130
    rows = training.read_log(log_path)
    training.plot_training(rows, args.out / "train_curve.png")
    last = rows[-1]["iteration"] if rows else 0
    if reason:
        print(f"\nvpg train: stopped ({reason}) at iteration {last}; log {log_path}, curve "
              f"{args.out / 'train_curve.png'}, checkpoints {args.out / 'checkpoints'}", file=sys.stderr)
    from vpg_bringup.fleet_training import EVERY_CELL_FAILED
    return 1 if reason == EVERY_CELL_FAILED else 0
