"""``vpg launch``: start a node graph from ``config/graphs/<graph>.yaml``, each node its own process.

Works without launch_ros (not on PyPI): nodes are the venv's console scripts, or
``lib/<package>/<executable>`` of an installed ROS prefix. Ctrl-C or SIGTERM stops every node;
a node that dies is reported by name and exit code and stops the graph (exit 1), unless the graph
file asks for it to be restarted (or, with ``--cells``, it belongs to a cell: see below).

``--cells N`` starts N cells in one graph: every node of the graph file except the ``shared`` ones
(policy_node, the learner) once per cell, in the namespace /cell_<k>, with the drivers' names inside
it (/cell_1/joint_states, /cell_1/vpg/heightmap, ...) and the cell's own simulated clock
(/cell_<k>/clock). The shared learner serves every cell and keeps wall time. A cell's node that
dies takes its cell down (its other nodes are stopped) and the rest go on; the graph stops when the
learner dies or no cell is left.

Across machines: every host runs ``vpg launch`` with the same ROS_DOMAIN_ID and its part of the graph
(``--nodes``), with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (the graph files default to LOCALHOST; the
environment wins); on a network without multicast one host adds ``--start-discovery-server PORT``
(Fast DDS's fast-discovery-server, supervised with the graph) and the others
``--discovery-server HOST:PORT``.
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
# --transport: the Fast DDS profile of every node. udp leaves shared memory out, so that a graph on one
# machine moves its data the way cells and a learner on different hosts must.
FASTDDS_PROFILES = {"shm": FASTDDS_PROFILE, "udp": "fastdds_udp.xml"}
DISCOVERY_SERVER_NAME = "discovery_server"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="vpg launch", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  vpg launch sim\n  vpg launch sim --record demo --test-case test-10-obj-00.txt\n"
               "  vpg launch sim --isolated --nodes sim_node,heightmap_node\n"
               "  vpg launch sim --cells 2          # /cell_1/..., /cell_2/... and one policy_node for both\n"
               "  vpg launch sim --cells 2 -p cell_2/sim_node:seed=7")
    parser.add_argument("graph", help="graph name under config/graphs (sim, real, ...) or a graph YAML path")
    parser.add_argument("--record", metavar="NAME", help="record the run to <repo>/bags/NAME.mcap (executor_node)")
    parser.add_argument("--test-case", metavar="FILE", help="start the simulated cell with this upstream test case "
                        "(a file, or the name of a shipped one such as test-10-obj-03.txt)")
    parser.add_argument("--param", "-p", action="append", default=[], metavar="NODE:NAME=VALUE",
                        help="override one node parameter (repeatable), e.g. policy_node:device=cuda; with "
                             "--cells, NODE is every cell's node, cell_<k>/NODE one cell's")
    parser.add_argument("--cells", type=int, default=0, metavar="N",
                        help="run N cells (N >= 1) under /cell_1 .. /cell_N with one shared learner "
                             "(default: one cell, no namespace)")
    parser.add_argument("--nodes", help="comma-separated subset of the graph's nodes to start")
    parser.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID for every node (default: inherited)")
    parser.add_argument("--transport", choices=sorted(FASTDDS_PROFILES), default=None,
                        help="Fast DDS transports of every node: shm = shared memory + UDP (the default, "
                             "config/fastdds_shm.xml), udp = UDP only (config/fastdds_udp.xml), as between hosts")
    parser.add_argument("--discovery-server", metavar="HOST:PORT",
                        help="find the other nodes through this Fast DDS discovery server (sets "
                             "ROS_DISCOVERY_SERVER for every node), for networks without multicast")
    parser.add_argument("--start-discovery-server", type=int, metavar="PORT",
                        help="also run a Fast DDS discovery server on this UDP port (all interfaces) and use it")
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
    path = folder / f"{node.strip('/').replace('/', '.')}.overrides.yaml"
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


def namespaced_params_file(path: pathlib.Path, namespace: str, folder: pathlib.Path) -> pathlib.Path:
    """A copy of parameter file ``path`` for nodes in ``namespace``: a section named after a node
    (``sim_node:``, which a node matches by its full name ``/sim_node``) becomes
    ``/cell_1/sim_node:``; ``/**`` sections stay as they are."""
    document = yaml.safe_load(pathlib.Path(path).read_text()) or {}
    if not isinstance(document, dict):
        raise ValueError(f"parameter file {path}: expected a mapping of node sections")
    rewritten = {}
    for key, section in document.items():
        key = str(key)
        rewritten[key if key.startswith("/**") else f"{namespace}/{key.lstrip('/')}"] = section
    out = folder / f"{namespace.strip('/')}.{pathlib.Path(path).name}"
    out.write_text(yaml.safe_dump(rewritten, sort_keys=False))
    return out


def check_server_address(address: str) -> str:
    """``HOST:PORT`` of a discovery server, checked; returned as given."""
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"--discovery-server {address!r}: expected HOST:PORT, e.g. 192.168.1.10:11811")
    return address


def discovery_server_spec(port: int, env: dict[str, str]) -> ChildSpec:
    """Fast DDS's discovery server (server id 0, every interface, ``port``), as a graph child.

    The PyPI build installs ``fast-discovery-server`` in the venv but finds its libraries only beside
    the Python wheels, so they go on its LD_LIBRARY_PATH; on a robot PC it is ROS's own."""
    found = shutil.which("fast-discovery-server", path=str(pathlib.Path(sys.prefix) / "bin")) or \
        shutil.which("fast-discovery-server")
    if not found:
        raise FileNotFoundError("fast-discovery-server not found in the venv or on PATH (it comes with Fast DDS)")
    server_env = dict(env)
    server_env.pop("ROS_DISCOVERY_SERVER", None)
    libs = [pathlib.Path(sys.prefix) / "lib"] + sorted(pathlib.Path(sys.prefix).glob("lib/python3*/site-packages/ros_fastrtps.libs"))
    server_env["LD_LIBRARY_PATH"] = os.pathsep.join([str(p) for p in libs if p.is_dir()] +
                                                    [v for v in [env.get("LD_LIBRARY_PATH", "")] if v])
    return ChildSpec(DISCOVERY_SERVER_NAME, [found, "-i", "0", "-l", "0.0.0.0", "-p", str(port)], server_env)


def cell_names(count: int) -> list[str]:
    return [f"cell_{k}" for k in range(1, count + 1)]


def child_specs(graph: GraphSpec, args: argparse.Namespace, config_dir: pathlib.Path,
                override_dir: pathlib.Path) -> list[ChildSpec]:
    overrides = parse_overrides(args.param)
    cells = cell_names(args.cells) if getattr(args, "cells", 0) else []
    if getattr(args, "cells", 0) < 0:
        raise ValueError(f"--cells must be at least 1, got {args.cells}")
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
    known = {n.name for n in graph.nodes} | {f"{c}/{n.name}" for c in cells for n in graph.nodes if not n.shared}
    unknown = sorted(set(overrides) - known)
    if unknown:
        raise ValueError(f"--param/--record/--test-case name nodes not in graph {graph.name}: {', '.join(unknown)}"
                         + ("" if cells else " (cell_<k>/NODE needs --cells)"))

    env = dict(os.environ)
    transport = getattr(args, "transport", None)
    if transport:
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(config_dir / FASTDDS_PROFILES[transport])
    env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(config_dir / FASTDDS_PROFILE))
    env.setdefault("VPG_CONFIG_DIR", str(config_dir))
    env["PYTHONUNBUFFERED"] = "1"
    # The graph file's environment is a default: a setting the user exported wins (a fleet across
    # hosts needs ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET where the sim graph defaults to LOCALHOST).
    for name, value in graph.env.items():
        env.setdefault(name, value)
    server_port = getattr(args, "start_discovery_server", None)
    if server_port is not None and getattr(args, "discovery_server", None):
        raise ValueError("give --discovery-server or --start-discovery-server, not both")
    if server_port is not None:
        if not 1 <= server_port <= 65535:
            raise ValueError(f"--start-discovery-server: {server_port} is not a UDP port")
        env["ROS_DISCOVERY_SERVER"] = f"127.0.0.1:{server_port}"
    elif getattr(args, "discovery_server", None):
        env["ROS_DISCOVERY_SERVER"] = check_server_address(args.discovery_server)
    if args.isolated:
        env["ROS_DOMAIN_ID"] = str(random.randint(120, 219))
    if args.domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(args.domain_id)

    specs = []
    if server_port is not None:
        specs.append(discovery_server_spec(server_port, env))
    for node in selected:
        if not cells or node.shared:
            values = dict(overrides.get(node.name, {}))
            if cells:
                # The learner of every cell: their names, and wall time (each cell has its own sim clock).
                values = {"cells": ",".join(cells), "use_sim_time": False, **values}
            argv = [find_executable(node), *node.args, "--ros-args"] + rename_arguments(node)
            for params in node.params:
                argv += ["--params-file", str(params)]
            if values:
                argv += ["--params-file", str(write_override_file(node.name, values, override_dir))]
            specs.append(ChildSpec(node.name, argv, env, restart=node.restart, max_restarts=node.max_restarts))
            continue
        for cell in cells:
            namespace = f"/{cell}"
            argv = [find_executable(node), *node.args, "--ros-args", "-r", f"__ns:={namespace}",
                    "-r", "/clock:=clock"] + rename_arguments(node)
            for params in node.params:
                argv += ["--params-file", str(namespaced_params_file(params, namespace, override_dir))]
            values = {**overrides.get(node.name, {}), **overrides.get(f"{cell}/{node.name}", {})}
            if node.name == "executor_node" and values.get("record_name"):
                values["record_name"] = f"{values['record_name']}-{cell}"  # one bag per cell
            if values:
                argv += ["--params-file", str(write_override_file(f"{namespace}/{node.name}", values, override_dir))]
            specs.append(ChildSpec(f"{cell}/{node.name}", argv, env, restart=node.restart,
                                   max_restarts=node.max_restarts, cell=cell))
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
        shown = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DISCOVERY_SERVER", "FASTRTPS_DEFAULT_PROFILES_FILE")
        if specs:
            print("environment: " + ", ".join(f"{k}={specs[-1].env[k]}" for k in shown if k in specs[-1].env))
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
    server = specs[-1].env.get("ROS_DISCOVERY_SERVER") if specs else None
    print(f"vpg launch: graph {graph.name} ({len(specs)} processes) on ROS_DOMAIN_ID={domain}"
          f"{f', discovery server {server}' if server else ''}; Ctrl-C stops it", file=log_out, flush=True)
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
                          "failed_returncode": death.returncode if death else None, "exit_codes": codes,
                          "cells_out": supervisor.cells_out}))
    if death is not None:
        return 1
    return 1 if "start failure" in received else 0


if __name__ == "__main__":
    sys.exit(main())
