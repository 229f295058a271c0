"""Ground-truth heightmaps: posed block meshes rasterised onto the heightmap grid (pure NumPy).

Grid as in docs/design.md: row i covers y in [y_min + i res, y_min + (i+1) res), column j covers x likewise;
a cell holds the highest mesh surface above its centre, metres above ``z_min`` (0 where empty).
"""
from __future__ import annotations

import numpy as np

from vpg_perception.cell_config import Workspace
from vpg_sim_bridge.objects import TriangleMesh


def quaternion_to_matrix(q_xyzw) -> np.ndarray:
    x, y, z, w = (float(v) for v in q_xyzw)
    n = np.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def rasterise_mesh(height: np.ndarray, mesh: TriangleMesh, position, quaternion_xyzw,
                   workspace: Workspace, resolution_m: float) -> None:
    """Raise ``height`` (rows x cols, metres above z_min) to the mesh's top surface where it covers a
    cell centre; the mesh is posed by ``position`` (3,) m and ``quaternion_xyzw`` in base_link."""
    world = mesh.vertices @ quaternion_to_matrix(quaternion_xyzw).T + np.asarray(position, dtype=np.float64)
    rows, cols = height.shape
    for tri in world[mesh.faces]:
        (x0, y0, z0), (x1, y1, z1), (x2, y2, z2) = tri
        det = (y1 - y2) * (x0 - x2) + (x2 - x1) * (y0 - y2)
        if abs(det) < 1e-14:
            continue  # seen edge-on from above: its neighbours cover it
        j_lo = max(int(np.floor((min(x0, x1, x2) - workspace.x_min) / resolution_m - 0.5)), 0)
        j_hi = min(int(np.ceil((max(x0, x1, x2) - workspace.x_min) / resolution_m - 0.5)), cols - 1)
        i_lo = max(int(np.floor((min(y0, y1, y2) - workspace.y_min) / resolution_m - 0.5)), 0)
        i_hi = min(int(np.ceil((max(y0, y1, y2) - workspace.y_min) / resolution_m - 0.5)), rows - 1)
        if j_lo > j_hi or i_lo > i_hi:
            continue
        xs = workspace.x_min + (np.arange(j_lo, j_hi + 1) + 0.5) * resolution_m
        ys = workspace.y_min + (np.arange(i_lo, i_hi + 1) + 0.5) * resolution_m
        gx, gy = np.meshgrid(xs, ys)
        a = ((y1 - y2) * (gx - x2) + (x2 - x1) * (gy - y2)) / det
        b = ((y2 - y0) * (gx - x2) + (x0 - x2) * (gy - y2)) / det
        c = 1.0 - a - b
        inside = (a >= -1e-9) & (b >= -1e-9) & (c >= -1e-9)
        if not inside.any():
            continue
        z = a * z0 + b * z1 + c * z2 - workspace.z_min
        block = height[i_lo:i_hi + 1, j_lo:j_hi + 1]
        np.maximum(block, np.where(inside, z, 0.0), out=block)


def true_heightmap(objects, meshes: dict[str, TriangleMesh], workspace: Workspace,
                   resolution_m: float) -> np.ndarray:
    """(rows, cols) float32 heights (m above z_min) of ``objects`` (each with .mesh, .position,
    .quaternion_xyzw), looking straight down; ``meshes`` maps mesh names to re-centred meshes."""
    height = np.zeros(workspace.grid_shape(resolution_m), dtype=np.float64)
    for obj in objects:
        rasterise_mesh(height, meshes[obj.mesh], obj.position, obj.quaternion_xyzw, workspace, resolution_m)
    return np.clip(height, 0.0, None).astype(np.float32)
