"""Random-drop scene descriptions (pure NumPy): what the original VPG simulation drops, seeded.

Like upstream ``add_objects``: a random mesh per object, colour ``i % 10`` of the palette, x and y
uniform inside the workspace shrunk by ``margin_m`` on every side, z ``drop_height_m``, three random
Euler angles. The cell drops them one after another at ``interval_s`` of simulated time instead of
upstream's 2 s per object, then settles until every object is still.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from vpg_perception.cell_config import Workspace
from vpg_sim_bridge.objects import MESH_NAMES, UPSTREAM_COLORS
from vpg_sim_bridge.test_cases import PlacedObject, rot_x, rot_y, rot_z


@dataclasses.dataclass(frozen=True)
class DropSettings:
    """How a random scene is dropped and when it counts as settled (metres, seconds, m/s, rad/s)."""

    margin_m: float = 0.1
    drop_height_m: float = 0.15
    interval_s: float = 0.05
    still_speed_m_s: float = 0.005
    still_angular_rad_s: float = 0.05
    max_settle_s: float = 3.0
    meshes: tuple[str, ...] = MESH_NAMES


def random_drop(num_objects: int, workspace: Workspace, seed: int,
                settings: DropSettings = DropSettings()) -> list[PlacedObject]:
    """``num_objects`` drop poses (base_link) drawn from ``seed``; the same seed gives the same list."""
    if num_objects < 0:
        raise ValueError(f"num_objects must be >= 0, got {num_objects}")
    rng = np.random.default_rng(seed)
    x_lo, x_hi = workspace.x_min + settings.margin_m, workspace.x_max - settings.margin_m
    y_lo, y_hi = workspace.y_min + settings.margin_m, workspace.y_max - settings.margin_m
    objects = []
    for i in range(num_objects):
        mesh = settings.meshes[int(rng.integers(len(settings.meshes)))]
        x, y = rng.uniform(x_lo, x_hi), rng.uniform(y_lo, y_hi)
        a, b, c = rng.uniform(0.0, 2 * np.pi, size=3)
        objects.append(PlacedObject(f"object_{i}", mesh, UPSTREAM_COLORS[i % len(UPSTREAM_COLORS)],
                                    (float(x), float(y), settings.drop_height_m + workspace.z_min),
                                    rot_x(a) @ rot_y(b) @ rot_z(c)))
    return objects
