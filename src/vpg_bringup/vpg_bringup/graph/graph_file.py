"""Node-graph files (``config/graphs/<name>.yaml``): which nodes a launch starts and how.

A graph file reads::

    description: what this graph is for
    env: {NAME: value}                 # extra environment for every node (optional)
    nodes:
      - name: sim_node                 # ROS node name (also the log prefix)
        package: vpg_sim_bridge        # for ``ros2 run`` on robot PCs
        executable: sim_node           # console script / lib/<package>/<executable>
        params: [sim_cell.yaml]        # parameter files, relative to config/
        args: []                       # extra command-line arguments (optional)
        restart: false                 # restart when it dies (optional; default: stop the graph)
        max_restarts: 3                # (optional)
        shared: false                  # with `vpg launch --cells N`: one for all cells (the learner),
                                       # not one per cell under /cell_<k> (optional)

Paths of parameter files are resolved against the config folder that holds the graph's folder.
"""
from __future__ import annotations

import dataclasses
import pathlib
import re
from typing import Any

import yaml

NAME_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


@dataclasses.dataclass(frozen=True)
class NodeSpec:
    name: str
    package: str
    executable: str
    params: tuple[pathlib.Path, ...] = ()
    args: tuple[str, ...] = ()
    restart: bool = False
    max_restarts: int = 3
    shared: bool = False


@dataclasses.dataclass(frozen=True)
class GraphSpec:
    name: str
    description: str
    nodes: tuple[NodeSpec, ...]
    env: dict[str, str] = dataclasses.field(default_factory=dict)
    source: pathlib.Path | None = None

    def node(self, name: str) -> NodeSpec:
        for spec in self.nodes:
            if spec.name == name:
                return spec
        raise KeyError(f"graph {self.name!r} has no node {name!r} (it has {', '.join(n.name for n in self.nodes)})")


class GraphFileError(ValueError):
    """A graph file that cannot be used; the message says which file, which entry and why."""


def resolve_graph_path(name_or_path: str, config_dir: pathlib.Path) -> pathlib.Path:
    """``sim`` -> ``config/graphs/sim.yaml``; an existing path is taken as it is."""
    candidate = pathlib.Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") and candidate.is_file():
        return candidate
    path = config_dir / "graphs" / f"{name_or_path}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in (config_dir / "graphs").glob("*.yaml"))
        raise GraphFileError(f"no graph {name_or_path!r}: {path} does not exist (known graphs: {', '.join(known) or 'none'})")
    return path


def load_graph(path: pathlib.Path) -> GraphSpec:
    path = pathlib.Path(path)
    try:
        document = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise GraphFileError(f"cannot read graph file {path}: {error}") from error
    if not isinstance(document, dict) or not isinstance(document.get("nodes"), list) or not document["nodes"]:
        raise GraphFileError(f"{path}: needs a non-empty 'nodes:' list")
    config_dir = path.resolve().parent.parent
    nodes = tuple(_parse_node(entry, index, path, config_dir) for index, entry in enumerate(document["nodes"]))
    names = [n.name for n in nodes]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise GraphFileError(f"{path}: node names must be unique, repeated: {', '.join(duplicates)}")
    env = {str(k): str(v) for k, v in (document.get("env") or {}).items()}
    return GraphSpec(name=path.stem, description=str(document.get("description", "")), nodes=nodes, env=env,
                     source=path)


def _parse_node(entry: Any, index: int, path: pathlib.Path, config_dir: pathlib.Path) -> NodeSpec:
    where = f"{path}: nodes[{index}]"
    if not isinstance(entry, dict):
        raise GraphFileError(f"{where} must be a mapping with name, package, executable")
    missing = [k for k in ("name", "package", "executable") if k not in entry]
    if missing:
        raise GraphFileError(f"{where} lacks {', '.join(missing)}")
    name = str(entry["name"])
    if not NAME_PATTERN.match(name):
        raise GraphFileError(f"{where}: {name!r} is not a valid ROS node name (letters, digits, _)")
    params = []
    for param in entry.get("params") or []:
        param_path = (config_dir / str(param)).resolve()
        if not param_path.is_file():
            raise GraphFileError(f"{where} ({name}): parameter file {param_path} does not exist")
        params.append(param_path)
    return NodeSpec(
        name=name,
        package=str(entry["package"]),
        executable=str(entry["executable"]),
        params=tuple(params),
        args=tuple(str(a) for a in entry.get("args") or []),
        restart=bool(entry.get("restart", False)),
        max_restarts=int(entry.get("max_restarts", 3)),
        shared=bool(entry.get("shared", False)),
    )
