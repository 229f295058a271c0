"""What ``vpg calibrate`` reports: a JSON summary (pose, depth scale, residuals per point, RMS),
a plot of the per-point errors, and the text it prints."""
from __future__ import annotations

import dataclasses
import json
import math
import pathlib
from typing import Sequence

import numpy as np

from vpg_perception.calibration import CalibrationResult, pose_difference
from vpg_perception.cell_config import pose_to_matrix

from .procedure import PointRecord


def summary(records: Sequence[PointRecord], result: CalibrationResult | None, prior_pose: Sequence[float],
            **extra) -> dict:
    """JSON-ready summary; ``prior_pose`` is the config's camera_pose before the run."""
    out = {"ok": result is not None, **extra, "prior_camera_pose": list(prior_pose),
           "points": [dataclasses.asdict(r) for r in records],
           "detected": sum(r.detected for r in records), "grid_points": len(records)}
    if result is not None:
        moved_m, turned_rad = pose_difference(result.camera_pose, pose_to_matrix(prior_pose))
        out.update({"camera_pose": result.pose_xyz_quat, "camera_pose_matrix": result.camera_pose.tolist(),
                    "depth_scale": result.depth_scale, "rms_mm": result.rms_m * 1000,
                    "max_residual_mm": result.max_residual_m * 1000, "inliers": int(result.inliers.sum()),
                    "change_from_prior_mm": moved_m * 1000, "change_from_prior_deg": math.degrees(turned_rad)})
    return out


def write_outputs(out_dir: pathlib.Path, data: dict) -> dict:
    """calibration.json and calibration.png (per-point errors) under ``out_dir``; their paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"json": str(out_dir / "calibration.json")}
    if any(p["residual_m"] is not None for p in data["points"]):
        paths["plot"] = str(out_dir / "calibration.png")
        plot_residuals(data["points"], out_dir / "calibration.png", data.get("rms_mm"))
    data["outputs"] = paths
    (out_dir / "calibration.json").write_text(json.dumps(data, indent=2) + "\n")
    return paths


def plot_residuals(points: Sequence[dict], path: pathlib.Path, rms_mm: float | None) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fitted = [p for p in points if p["residual_m"] is not None]
    index = [p["index"] for p in fitted]
    errors = np.array([p["residual_m"] * 1000 for p in fitted])
    colours = ["tab:blue" if p["inlier"] else "tab:red" for p in fitted]
    figure, (bars, plan) = plt.subplots(1, 2, figsize=(11, 4))
    bars.bar(index, errors, color=colours)
    if rms_mm is not None:
        bars.axhline(rms_mm, color="k", linestyle="--", label=f"RMS {rms_mm:.2f} mm (inliers)")
        bars.legend()
    missed = [p["index"] for p in points if p["residual_m"] is None]
    bars.set(xlabel="grid point" + (f" (not seen: {missed})" if missed else ""), ylabel="residual (mm)",
             title="per-point error of the fitted camera pose (red: rejected)")
    xy = np.array([p["base_point_m"][:2] for p in fitted])
    shown = plan.scatter(xy[:, 0], xy[:, 1], c=errors, cmap="viridis", s=60 + 0 * errors,
                         edgecolors=["r" if not p["inlier"] else "none" for p in fitted])
    figure.colorbar(shown, ax=plan, label="residual (mm)")
    plan.set(xlabel="target x in base_link (m)", ylabel="target y (m)", title="where the errors are (all heights)")
    plan.set_aspect("equal", adjustable="datalim")
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def format_text(data: dict) -> str:
    lines = []
    if data["ok"]:
        pose = ", ".join(f"{v:.6f}" for v in data["camera_pose"])
        lines += [f"camera_pose (x y z qx qy qz qw): [{pose}]",
                  f"depth_scale: {data['depth_scale']:.5f}",
                  f"residuals: RMS {data['rms_mm']:.2f} mm, max {data['max_residual_mm']:.2f} mm over "
                  f"{data['inliers']} of {data['detected']} detections ({data['grid_points']} grid points)",
                  f"change from the config's pose: {data['change_from_prior_mm']:.1f} mm, "
                  f"{data['change_from_prior_deg']:.2f} deg"]
        if data.get("written"):
            lines.append(f"written to {data['config']} (backup {data['backup']})")
        else:
            lines.append(f"not written ({'--dry-run' if data.get('dry_run') else 'see above'}): {data['config']}")
    else:
        lines.append(f"calibration failed: {data['error']}")
        lines.append(f"nothing written to {data['config']}")
    for key, path in data.get("outputs", {}).items():
        lines.append(f"{key}: {path}")
    return "\n".join(lines)
