"""Names of the graph's topics, services and actions as a node asks for them.

The constants in the code and in docs/design.md are the drivers' documented absolute names
(``/joint_states``, ``/vpg/heightmap``); bags record them so. A node creates them relative
(``in_cell``), so that one started in a cell's namespace (``vpg launch sim --cells 2`` gives
``-r __ns:=/cell_1``) uses ``/cell_1/joint_states`` and one at the root the documented name:
several cells then share one ROS domain, each with the drivers' names inside its namespace.
"""
from __future__ import annotations

import re

CELL_NAMESPACE = re.compile(r"^cell_[1-9][0-9]*$")


def in_cell(name: str) -> str:
    """``/vpg/heightmap`` -> ``vpg/heightmap``: resolved against the node's namespace."""
    return name.lstrip("/")


def cell_namespace(cell: str) -> str:
    """``cell_2`` -> ``/cell_2``; refuses a name that is not ``cell_<k>`` (k >= 1)."""
    bare = cell.strip("/")
    if not CELL_NAMESPACE.match(bare):
        raise ValueError(f"cell name {cell!r} must be cell_<k> with k >= 1 (cell_1, cell_2, ...)")
    return f"/{bare}"


def cell_name(cell: str, name: str) -> str:
    """A graph name inside a cell: (``cell_1``, ``/vpg/heightmap``) -> ``/cell_1/vpg/heightmap``; with
    ``cell`` "" the name itself (the one-cell graph)."""
    if not cell:
        return name
    return f"{cell_namespace(cell)}/{in_cell(name)}"

