"""policy_node's ``weights`` parameter: the checkpoint file it names, or a refusal to start.

ROS parameter precedence can hide a caller's choice: rcl files a plain ``-p weights:=X`` under
``/**``, and when a parameter file's ``/**`` section came first (``vpg launch`` passes the cell
file, then policy.yaml), the ``policy_node`` section of policy.yaml is applied after it, so the
node silently got policy.yaml's default weights. Every ``weights`` value on the command line must
therefore name an existing file and be the one the node got; ``""`` means the seeded initial weights.
No rclpy here: the command line is read as plain strings.
"""
from __future__ import annotations

import os
import re

import yaml

from .checkpoint import CheckpointError


def resolve_weights_path(path: str) -> str:
    """A relative ``weights`` path is taken from the working directory, else from the repository
    (so the shipped default works wherever the node is started); "" stays "" (seeded weights)."""
    if not path or os.path.isabs(path) or os.path.exists(path):
        return path
    try:
        from vpg_perception.cell_config import find_config_dir
        candidate = find_config_dir().parent / path
    except FileNotFoundError:
        return path
    return str(candidate) if candidate.exists() else path


def command_line_weights(argv: list[str], node_name: str) -> list[tuple[str, str]]:
    """(rule, value) of each ``-p [node:]weights:=value`` in ``argv``'s ``--ros-args`` that names
    this node (``node_name``, fully qualified) or no node."""
    found, ros_args, k = [], False, 0
    while k < len(argv):
        arg = argv[k]
        if arg == "--ros-args":
            ros_args = True
        elif arg == "--":
            ros_args = False
        elif ros_args and arg in ("-p", "--param") and k + 1 < len(argv):
            k += 1
            name, sep, value = argv[k].partition(":=")
            node, _, parameter = name.rpartition(":")
            if sep and parameter == "weights" and (not node or node_matches(node, node_name)):
                try:
                    typed = yaml.safe_load(value) if value else ""   # as rcl types it
                except yaml.YAMLError:
                    typed = value
                found.append((f"-p {argv[k]}", "" if typed is None else str(typed)))
        k += 1
    return found


def node_matches(pattern: str, node_name: str) -> bool:
    """Whether rcl's node pattern (``**``: any number of name parts, ``*``: one) names ``node_name``."""
    regex = "/".join(".*" if part == "**" else re.escape(part).replace(r"\*", "[^/]*")
                     for part in pattern.strip("/").split("/"))
    return re.fullmatch(regex, node_name.strip("/")) is not None


def _existing(value: str, source: str) -> str:
    path = resolve_weights_path(value)
    if value and not os.path.isfile(path):
        where = "" if os.path.isabs(value) else f" (relative to {os.getcwd()} or the repository)"
        kind = "is a directory, not a checkpoint file" if os.path.isdir(path) else "does not exist"
        raise CheckpointError(f"parameter weights: {value}{where} {kind} ({source}): name an existing "
                              "checkpoint file, or '' for the seeded initial weights; not starting")
    return path


def check_weights(weights: str, given: list[tuple[str, str]], node_name: str = "policy_node") -> str:
    """The file the node's ``weights`` value names, resolved ("" for the seeded weights); raises
    CheckpointError, in one line, when it or a value ``given`` on the command line (see
    ``command_line_weights``) does not exist, or when a command-line value is not the one the node got."""
    for rule, value in given:
        _existing(value, rule)
    resolved = _existing(weights, "its value after every parameter file and rule")
    for rule, value in given:
        if os.path.realpath(resolve_weights_path(value) or ".") != os.path.realpath(resolved or "."):
            raise CheckpointError(f"parameter weights: {rule} was overridden by {weights!r} (a parameter file's "
                                  "node section, or a later rule, outranks a plain -p value): give it as "
                                  f"-p {node_name}:weights:={value or chr(39) * 2} after the parameter files; "
                                  "not starting")
    return resolved
