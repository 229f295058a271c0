"""The calibration procedure, shared by the graph and in-process paths (no rclpy here): move the
tool through a grid with the executor's Arm (its IK, trajectories, limits and safety checks), take
a frame at each point, detect the target, pair its camera point with its robot point (forward
kinematics of the measured joints), and fit the camera pose (vpg_perception.calibration).

Positions are base_link metres; the tool points down at every grid point, turned by ``tool_yaw_rad``.
"""
from __future__ import annotations

import dataclasses
import logging
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from vpg_executor.motion import Arm, IKError, MotionError, SafetyError
from vpg_perception.calibration import CalibrationError, CalibrationResult, OutlierSettings, calibrate
from vpg_perception.calibration_target import CheckerboardTarget, DetectionError, detect_target, target_point_in_base

LOG = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class CalibrationSettings:
    """The ``vpg_calibrate`` section of the cell config (see config/sim_cell.yaml) and the target
    (the "/**" calibration_* parameters)."""

    grid_x_m: tuple[float, float] = (-0.44, -0.30)
    grid_y_m: tuple[float, float] = (-0.12, 0.12)
    grid_z_m: tuple[float, float] = (0.05, 0.2)
    grid_counts: tuple[int, int, int] = (3, 3, 3)
    tool_yaw_rad: float = 1.5708
    target: CheckerboardTarget = CheckerboardTarget()
    min_detections: int = 12
    max_rms_m: float = 0.002
    settle_s: float = 0.3
    fit_depth_scale: bool = True
    outliers: OutlierSettings = OutlierSettings()

    @classmethod
    def from_parameters(cls, params: Mapping[str, Any], **overrides) -> "CalibrationSettings":
        """From the section's parameters; ``overrides`` (None = keep) win over them."""
        base = cls()
        values = {name: params[name] for name in ("grid_x_m", "grid_y_m", "grid_z_m", "grid_counts", "tool_yaw_rad",
                                                  "min_detections", "max_rms_m", "settle_s", "fit_depth_scale")
                  if name in params}
        values.update({k: v for k, v in overrides.items() if v is not None})
        settings = dataclasses.replace(
            base, **{k: (tuple(v) if isinstance(getattr(base, k), tuple) else type(getattr(base, k))(v))
                     for k, v in values.items() if k != "target"},
            target=overrides.get("target") or base.target)
        settings.validate()
        return settings

    def validate(self) -> None:
        for name in ("grid_x_m", "grid_y_m", "grid_z_m"):
            low, high = getattr(self, name)
            if not low <= high:
                raise ValueError(f"{name} must be [min, max] with min <= max, got {[low, high]}")
        if len(self.grid_counts) != 3 or min(self.grid_counts) < 1:
            raise ValueError(f"grid_counts needs 3 counts >= 1 (x y z), got {list(self.grid_counts)}")
        if sum(c > 1 for c in self.grid_counts) < 2:
            raise ValueError("the grid needs more than one point along at least two axes (a line gives no pose)")
        if self.min_detections < 4:
            raise ValueError(f"min_detections must be at least 4, got {self.min_detections}")
        if int(np.prod(self.grid_counts)) < self.min_detections:
            raise ValueError(f"the grid has {int(np.prod(self.grid_counts))} points, fewer than min_detections "
                             f"{self.min_detections}")
        if self.max_rms_m <= 0 or self.settle_s < 0:
            raise ValueError("max_rms_m must be > 0 and settle_s >= 0")

    def grid(self) -> np.ndarray:
        """(N, 3) TCP positions: z layers, in each a serpentine over y then x (short moves)."""
        axes = [np.linspace(lo, hi, n) if n > 1 else np.array([(lo + hi) / 2])
                for (lo, hi), n in zip((self.grid_x_m, self.grid_y_m, self.grid_z_m), self.grid_counts)]
        points = []
        for k, z in enumerate(axes[2]):
            ys = axes[1] if k % 2 == 0 else axes[1][::-1]
            for j, y in enumerate(ys):
                xs = axes[0] if (j + k * len(ys)) % 2 == 0 else axes[0][::-1]
                points.extend((x, y, z) for x in xs)
        return np.array(points)


@dataclasses.dataclass
class PointRecord:
    """One grid point: the commanded TCP, the target's robot point (m, base_link), and what the
    camera saw (camera point m, centre pixel, depth m), or why it saw nothing."""

    index: int
    tcp_target_m: list[float]
    base_point_m: list[float] | None = None
    camera_point_m: list[float] | None = None
    centre_px: list[float] | None = None
    depth_m: float | None = None
    error: str = ""
    residual_m: float | None = None
    inlier: bool = False

    @property
    def detected(self) -> bool:
        return self.camera_point_m is not None


class GridUnreachable(CalibrationError):
    """A grid point breaks a safety rule or has no IK solution; nothing was moved."""


def check_grid(arm: Arm, points: np.ndarray, yaw_rad: float) -> None:
    """Every grid point inside the executor's safety rules and reachable top-down (IK from the
    previous point's solution, as the run will move), before the arm moves at all."""
    q = arm.backend.joint_positions()
    for i, p in enumerate(points):
        try:
            arm.check_tcp_target(p)
            q = arm.kinematics.solve_top_down(p, yaw_rad, q)
        except (SafetyError, IKError) as error:
            raise GridUnreachable(f"grid point {i} at {np.round(p, 3).tolist()} m is not reachable: {error}; "
                                  "shrink the grid (--x/--y/--z) or change --yaw") from error


FrameSource = Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]


def collect_points(arm: Arm, grab_frame: FrameSource, settings: CalibrationSettings,
                   progress: Callable[[PointRecord, int], None] = lambda record, total: None) -> list[PointRecord]:
    """Visit the grid and pair detections with robot points; the arm ends at home.

    ``grab_frame(settle_s)`` returns (rgb HxWx3 uint8, depth HxW float m, K 3x3) taken at least
    ``settle_s`` after the arm stopped. A point where the target is not found is recorded with the
    reason and skipped; motion errors propagate (the caller stops).
    """
    points = settings.grid()
    check_grid(arm, points, settings.tool_yaw_rad)
    records = []
    for i, p in enumerate(points):
        arm.move_to(p, settings.tool_yaw_rad, label=f"calibration point {i}")
        q, (rgb, depth_m, k) = _still_frame(arm, grab_frame, settings.settle_s)
        tool0 = arm.kinematics.forward_tool0(q)
        record = PointRecord(i, p.tolist(), base_point_m=target_point_in_base(tool0, settings.target).tolist())
        try:
            found = detect_target(rgb, depth_m, k, settings.target)
            record.camera_point_m = found.camera_point_m.tolist()
            record.centre_px, record.depth_m = list(found.centre_px), found.depth_m
        except DetectionError as error:
            record.error = str(error)
        records.append(record)
        progress(record, len(points))
    arm.move_home()
    return records


def _still_frame(arm: Arm, grab_frame: FrameSource, settle_s: float, tolerance_rad: float = 2e-4, tries: int = 5):
    """A frame and the joints (rad) measured after it, with the arm still across the wait: a move
    counts as done within the executor's goal tolerance (0.02 rad, a centimetre at the board), while
    the pairing needs the joints of the very pose that the frame shows."""
    before = arm.backend.joint_positions()
    for _ in range(tries):
        frame = grab_frame(settle_s)
        after = arm.backend.joint_positions()
        if np.abs(after - before).max() <= tolerance_rad:
            return after, frame
        before = after
    raise MotionError(f"the arm did not come to rest within {tries} waits of {settle_s:.2f} s "
                      f"(still moving by {np.abs(after - before).max():.4f} rad)")


def solve(records: Sequence[PointRecord], settings: CalibrationSettings) -> CalibrationResult:
    """Fit the pose from the detected points; CalibrationError (with what to do) when fewer than
    ``min_detections`` were seen or the RMS residual is above ``max_rms_m``. Fills each record's
    residual and inlier flag."""
    seen = [r for r in records if r.detected]
    if len(seen) < settings.min_detections:
        reasons = sorted({r.error for r in records if not r.detected})
        raise CalibrationError(
            f"the target was seen at {len(seen)} of {len(records)} grid points, fewer than min_detections "
            f"{settings.min_detections} ({'; '.join(reasons)}): check that the board faces the camera inside its "
            "view (grid ranges, --yaw, the target offset) and the lighting")
    outliers = dataclasses.replace(settings.outliers, min_points=min(settings.min_detections, len(seen)))
    result = calibrate(np.array([r.camera_point_m for r in seen]), np.array([r.base_point_m for r in seen]),
                       settings.fit_depth_scale, outliers)
    for record, residual, inlier in zip(seen, result.residuals_m, result.inliers):
        record.residual_m, record.inlier = float(residual), bool(inlier)
    if result.rms_m > settings.max_rms_m:
        raise CalibrationError(
            f"RMS residual {result.rms_m * 1000:.2f} mm is above max_rms_m {settings.max_rms_m * 1000:.2f} mm: the "
            "pairs disagree (a wrong target offset or board size, a loose board, depth noise); nothing written")
    return result


def grid_summary(points: np.ndarray) -> str:
    lows, highs = points.min(axis=0), points.max(axis=0)
    return ", ".join(f"{axis} {lo:.3f}..{hi:.3f}" for axis, lo, hi in zip("xyz", lows, highs))


__all__ = ["CalibrationSettings", "PointRecord", "GridUnreachable", "check_grid", "collect_points", "solve",
           "grid_summary"]
