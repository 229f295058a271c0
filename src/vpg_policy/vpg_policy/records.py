"""Named records passed between the policy's parts (no tuples, no message types).

Heightmap convention (the project's one grid): arrays are indexed ``[row, col]``; row ``i`` covers
base_link y in ``[y_min + i*res, y_min + (i+1)*res)`` and column ``j`` covers x likewise, so a
(col, row) pair is an (x, y) pair up to scale and offset.
"""
from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from vpg_perception.task import Primitive



@dataclasses.dataclass
class Transition:
    """One executed primitive and its outcome, with the heightmaps before and after.

    ``color_hm``/``next_color_hm``: HxWx3 uint8 RGB; ``height_hm``/``next_height_hm``: HxW float32,
    metres above the workspace floor. ``reward``: 1.0 for a successful grasp, 0.5 for a push that
    changed the scene, else 0.0 (the executor's figure; the trainer recomputes its label from the
    two flags so that the baselines can use the same record).
    """

    color_hm: np.ndarray
    height_hm: np.ndarray
    primitive: int
    row: int
    col: int
    rotation: int
    reward: float
    grasp_success: bool
    change_detected: bool
    next_color_hm: np.ndarray
    next_height_hm: np.ndarray
    # Which cell it came from ("" in a graph of one cell) and the weights version (training
    # iteration) that chose the action, -1 when not known: a fleet's replay says whose sample is whose.
    cell: str = ""
    weights_version: int = -1

    def validate(self, num_rotations: int) -> None:
        """Raise ValueError naming the first field that is out of range or the wrong shape."""
        rows, cols = self.height_hm.shape[:2] if self.height_hm.ndim == 2 else (-1, -1)
        if self.height_hm.ndim != 2 or self.color_hm.shape != (rows, cols, 3):
            raise ValueError(f"heightmaps must be HxWx3 colour and HxW height, got {self.color_hm.shape} "
                             f"and {self.height_hm.shape}")
        if self.next_color_hm.shape != self.color_hm.shape or self.next_height_hm.shape != self.height_hm.shape:
            raise ValueError("next heightmaps must have the same shape as the heightmaps before the action")
        if self.primitive not in tuple(Primitive):
            raise ValueError(f"primitive must be {Primitive.PUSH.value} (push) or {Primitive.GRASP.value} (grasp), "
                             f"got {self.primitive}")
        if not (0 <= self.row < rows and 0 <= self.col < cols):
            raise ValueError(f"pixel ({self.row}, {self.col}) lies outside the {rows}x{cols} heightmap")
        if not 0 <= self.rotation < num_rotations:
            raise ValueError(f"rotation index {self.rotation} outside 0..{num_rotations - 1}")


@dataclasses.dataclass(frozen=True)
class ToolTarget:
    """Tool centre point target in base_link: position in metres, yaw ``angle_rad`` about +z.

    Orientation is the top-down tool ``R = Rz(angle) @ Rx(pi)``: tool x = (cos a, sin a, 0) is the
    jaws' closing direction (grasp) or the push direction (push); tool z points down.
    ``quaternion_xyzw`` is that rotation.
    """

    x_m: float
    y_m: float
    z_m: float
    angle_rad: float
    quaternion_xyzw: tuple[float, float, float, float]


@dataclasses.dataclass(frozen=True)
class ActionChoice:
    """A primitive chosen on one heightmap: its cell, rotation, tool target and Q figures."""

    primitive: int
    row: int
    col: int
    rotation: int
    angle_rad: float
    target: ToolTarget
    q_value: float
    explored: bool
    best_push_q: float
    best_grasp_q: float
    used_mask: bool = False
    # Fingertip depth below the local top for a grasp (m); 0 = the executor's grasp_depth_m.
    grasp_depth_m: float = 0.0


@dataclasses.dataclass(frozen=True)
class TrainStepResult:
    """Figures of one training step (the executed sample plus at most one replayed sample)."""

    iteration: int
    label: float
    predicted_q: float
    loss: float
    replay_index: Optional[int]
    replay_loss: Optional[float]
    step_ms: float

    def metrics(self) -> dict[str, float]:
        """CleanRL-style namespaced scalars for logs."""
        out = {"losses/td_loss": self.loss, "charts/label": self.label, "charts/predicted_q": self.predicted_q,
               "charts/step_ms": self.step_ms}
        if self.replay_loss is not None:
            out["losses/replay_loss"] = self.replay_loss
        return out
