"""``vpg launch``: start a node graph from ``config/graphs/<graph>.yaml``, each node its own process.

Works without launch_ros (not on PyPI): nodes are the venv's console scripts, or
``lib/<package>/<executable>`` of an installed ROS prefix. Ctrl-C or SIGTERM stops every node;
a node that dies is reported by name and exit code and stops the graph (exit 1), unless the graph
file asks for it to be restarted.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import random
import re
import shutil
import signal
import sys
import tempfile
import threading

import yaml

from vpg_bringup.graph.graph_file import GraphFileError, GraphSpec, NodeSpec, load_graph, resolve_graph_path
from vpg_bringup.graph.process_supervisor import ChildSpec, ProcessSupervisor
from vpg_perception.cell_config import find_config_dir

FASTDDS_PROFILE = "fastdds_shm.xml"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vpg launch", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  vpg launch sim\n  vpg launch sim --record demo --test-case test-10-obj-00.txt\n"
               "  vpg launch sim --isolated --nodes sim_node,heightmap_node")
    parser.add_argument("graph", help="graph name under config/graphs (sim, real, ...) or a graph YAML path")
    parser.add_argument("--record", metavar="NAME", help="record the run to <repo>/bags/NAME.mcap (executor_node)")
    parser.add_argument("--test-case", metavar="FILE", help="start the simulated cell with this upstream test case "
                        "(a file, or the name of a shipped one such as test-10-obj-03.txt)")
    parser.add_argument("--param", "-p", action="append", default=[], metavar="NODE:NAME=VALUE",
                        help="override one node parameter (repeatable), e.g. policy_node:device=cuda")
    parser.add_argument("--nodes", help="comma-separated subset of the graph's nodes to start")
    parser.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID for every node (default: inherited)")
    parser.add_argument("--isolated", action="store_true", help="pick a random ROS_DOMAIN_ID in 120..219")
    parser.add_argument("--grace", type=float, default=5.0, help="seconds between SIGINT and SIGKILL on stop")
    parser.add_argument("--config-dir", type=pathlib.Path, help="config folder (default: the repository's config/)")
    parser.add_argument("--dry-run", action="store_true", help="print the commands and exit")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout at exit")
    return parser


def find_executable(spec: NodeSpec) -> str:
    for folder in (pathlib.Path(sys.prefix) / "bin", pathlib.Path(sys.prefix) / "lib" / spec.package):
        path = folder / spec.executable
        if path.is_file() and os.access(path, os.X_OK):
            return str(path)
    found = shutil.which(spec.executable)
    if found:
        return found
    raise FileNotFoundError(f"node {spec.name}: executable {spec.executable!r} of package {spec.package} not found "
                            f"in {sys.prefix}/bin or on PATH; run `make setup`")


def parse_overrides(items: list[str]) -> dict[str, dict[str, object]]:
    """``NODE:NAME=VALUE`` items -> {node: {name: value}}, values typed as YAML would type them."""
    overrides: dict[str, dict[str, object]] = {}
    for item in items:
        node, sep, assignment = item.partition(":")
        if not sep or "=" not in assignment:
            raise ValueError(f"--param {item!r}: expected NODE:NAME=VALUE")
        name, value = assignment.split("=", 1)
        try:
            typed = yaml.safe_load(value) if value else ""
        except yaml.YAMLError:
            typed = value
        overrides.setdefault(node, {})[name] = typed
    return overrides


def write_override_file(node: str, values: dict[str, object], folder: pathlib.Path) -> pathlib.Path:
    """A parameter file with a section for ``node`` only.

    ``-p name:=value`` on the command line counts as a ``/**`` entry, which a node's own section
    in a parameter file beats; a node-specific file passed last wins over both.
    """
    path = folder / f"{node}.overrides.yaml"
    path.write_text(yaml.safe_dump({node: {"ros__parameters": values}}))
    return path


def rename_arguments(node: NodeSpec) -> list[str]:
    """The remap that gives the node its graph name. Our executables name their node after
    themselves, so the rule is aimed at that node (`-r sim_node:__node:=...`): a bare `__node:=`
    renames every node of the process, its hidden helper nodes too. A command with arguments (a
    script run by an interpreter) names its node in a way only it knows: the bare rule then."""
    own = node.executable.rsplit("/", 1)[-1]
    if node.args or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", own):
        return ["-r", f"__node:={node.name}"]
    return [] if own == node.name else ["-r", f"{own}:__node:={node.name}"]


def child_specs(graph: GraphSpec, args: argparse.Namespace, config_dir: pathlib.Path,
                override_dir: pathlib.Path) -> list[ChildSpec]:
    overrides = parse_overrides(args.param)
    if args.record:
        overrides.setdefault("executor_node", {}).update(record=True, record_name=args.record,
                                                         record_dir=str(config_dir.parent / "bags"))
    if args.test_case:
        # A file here is passed as an absolute path (the nodes run elsewhere); anything else, such as
        # a shipped case's bare name, goes to sim_node as given, which resolves it.
        case = pathlib.Path(args.test_case)
        overrides.setdefault("sim_node", {})["test_case"] = str(case.resolve()) if case.exists() else args.test_case
    selected = graph.nodes
    if args.nodes:
        wanted = [n.strip() for n in args.nodes.split(",") if n.strip()]
        selected = tuple(graph.node(name) for name in wanted)
    unknown = sorted(set(overrides) - {n.name for n in graph.nodes})
    if unknown:
        raise ValueError(f"--param/--record/--test-case name nodes not in graph {graph.name}: {', '.join(unknown)}")

    env = dict(os.environ)
    env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(config_dir / FASTDDS_PROFILE))
    env.setdefault("VPG_CONFIG_DIR", str(config_dir))
    env["PYTHONUNBUFFERED"] = "1"
    env.update(graph.env)
    if args.isolated:
        env["ROS_DOMAIN_ID"] = str(random.randint(120, 219))
    if args.domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(args.domain_id)

    specs = []
    for node in selected:
        argv = [find_executable(node), *node.args, "--ros-args"] + rename_arguments(node)
        for params in node.params:
            argv += ["--params-file", str(params)]
        if overrides.get(node.name):
            argv += ["--params-file", str(write_override_file(node.name, overrides[node.name], override_dir))]
        specs.append(ChildSpec(node.name, argv, env, restart=node.restart, max_restarts=node.max_restarts))
    return specs


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="vpg-launch-") as override_dir:
        return launch(args, pathlib.Path(override_dir))


def launch(args: argparse.Namespace, override_dir: pathlib.Path) -> int:
    try:
        config_dir = args.config_dir or find_config_dir()
        graph = load_graph(resolve_graph_path(args.graph, config_dir))
        specs = child_specs(graph, args, config_dir, override_dir)
    except (GraphFileError, FileNotFoundError, KeyError, ValueError) as error:
        print(f"vpg launch: {error}", file=sys.stderr)
        return 2
    domain = specs[0].env.get("ROS_DOMAIN_ID", "0") if specs else "0"
    if args.dry_run:
        for spec in specs:
            print(f"{spec.name}: {' '.join(spec.argv)}")
            for path in spec.argv:
                if path.endswith(".overrides.yaml"):
                    print(f"  {path}: {pathlib.Path(path).read_text().strip()}")
        return 0

    stop = threading.Event()
    received: list[str] = []

    def request_stop(signum, _frame):
        received.append(signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGINT, request_stop)
    signal.signal(signal.SIGTERM, request_stop)
    log_out = sys.stderr if args.json else sys.stdout
    supervisor = ProcessSupervisor(specs, out=log_out, grace_s=args.grace)
    print(f"vpg launch: graph {graph.name} ({len(specs)} nodes) on ROS_DOMAIN_ID={domain}; Ctrl-C stops it",
          file=log_out, flush=True)
    death = None
    try:
        supervisor.start_all()
        death = supervisor.supervise(stop.is_set)
    except RuntimeError as error:
        print(f"vpg launch: {error}", file=sys.stderr)
        death = None
        received.append("start failure")
    finally:
        codes = supervisor.stop_all()
    if death is not None:
        print(f"vpg launch: node {death.describe()}; stopped the graph", file=sys.stderr, flush=True)
    if args.json:
        print(json.dumps({"graph": graph.name, "ros_domain_id": domain, "stopped_by": received or None,
                          "failed_node": death.name if death else None,
                          "failed_returncode": death.returncode if death else None, "exit_codes": codes}))
    if death is not None:
        return 1
    return 1 if "start failure" in received else 0


if __name__ == "__main__":
    sys.exit(main())
