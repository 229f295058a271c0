"""``vpg calibrate``: find the camera pose in the robot frame with a checkerboard on the tool.

The tool visits a grid of positions (the executor's IK, trajectories, limits and safety checks);
at each one the board is found in the colour image, its centre's depth read from the aligned depth,
and (camera point, robot point) pairs are fitted by least squares (SVD) with a depth-scale factor,
outliers removed. The pose and depth scale are written to the config's "/**" camera_pose and
depth_scale lines (nothing else changes; the old file is kept as <config>.bak), and
calibration.json + calibration.png (per-point errors) are saved under --out.

It talks to the real topics (UR driver, OnRobot driver, realsense-ros) or to sim_node started with
calibration_target:=true; --inprocess runs the same code on an in-process PyBullet cell instead.
Fails (exit 1, nothing written) when a grid point is unreachable, the board is seen too rarely or
the residuals are too large. Defaults come from the config's vpg_calibrate section (grid, limits)
and its "/**" calibration_* parameters (the board). The table must be clear and executor_node off.

examples:
  vpg calibrate --config config/real_cell.yaml --dry-run      # real cell: look first, write nothing
  vpg calibrate --config config/real_cell.yaml                # then write camera_pose and depth_scale
  vpg launch sim --nodes sim_node -p sim_node:calibration_target=true ...   # sim: docs/calibration.md
  vpg calibrate --inprocess --config /tmp/perturbed.yaml --true-camera-pose -0.5 0 0.7 1 0 0 0
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vpg calibrate", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", type=pathlib.Path,
                        help="cell parameter file to read and write (default: config/sim_cell.yaml)")
    parser.add_argument("--dry-run", action="store_true", help="run and report, but do not write the config")
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("runs/calibrate"),
                        help="folder for calibration.json and calibration.png (default runs/calibrate)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout (progress on stderr)")
    grid = parser.add_argument_group("grid (TCP positions in base_link, metres; defaults from vpg_calibrate)")
    grid.add_argument("--x", nargs=2, type=float, metavar=("MIN", "MAX"), dest="grid_x_m")
    grid.add_argument("--y", nargs=2, type=float, metavar=("MIN", "MAX"), dest="grid_y_m")
    grid.add_argument("--z", nargs=2, type=float, metavar=("MIN", "MAX"), dest="grid_z_m")
    grid.add_argument("--counts", nargs=3, type=int, metavar=("NX", "NY", "NZ"), dest="grid_counts")
    grid.add_argument("--yaw", type=float, metavar="RAD", dest="tool_yaw_rad", help="tool yaw at every point")
    grid.add_argument("--settle-s", type=float, help="wait after each move before the frame (robot clock)")
    target = parser.add_argument_group("target (a checkerboard on the tool)")
    target.add_argument("--squares", nargs=2, type=int, metavar=("NX", "NY"), help="squares along tool0 x and y")
    target.add_argument("--square-m", type=float, help="square size, metres")
    target.add_argument("--target-offset", nargs=3, type=float, metavar=("X", "Y", "Z"),
                        help="board centre (camera-facing surface) in tool0, metres")
    fit = parser.add_argument_group("fit")
    fit.add_argument("--no-depth-scale", action="store_true", help="fit the pose only (depth scale 1)")
    fit.add_argument("--min-detections", type=int, help="fewest grid points where the board must be seen")
    fit.add_argument("--max-rms-mm", type=float, help="largest acceptable RMS residual, mm")
    run = parser.add_argument_group("where it runs")
    run.add_argument("--inprocess", action="store_true",
                     help="an in-process PyBullet cell (no ROS) instead of the topics")
    run.add_argument("--true-camera-pose", nargs=7, type=float, metavar="V",
                     help="--inprocess: where the simulated camera really is (default: the config's camera_pose)")
    run.add_argument("--wait-s", type=float, default=60.0, help="how long to wait for the robot and camera topics")
    return parser


def load_inputs(args):
    from vpg_executor.config import ExecutorConfig
    from vpg_perception.calibration_target import CheckerboardTarget, target_from_parameters
    from vpg_perception.cell_config import CellConfig, find_config_dir, read_node_parameters

    from .procedure import CalibrationSettings

    path = args.config or find_config_dir() / "sim_cell.yaml"
    shared = read_node_parameters(path)
    cell = CellConfig.from_parameters(shared, source=str(path))
    executor = ExecutorConfig.from_parameters(read_node_parameters(path, "executor_node"))
    section = read_node_parameters(path, "vpg_calibrate")
    configured = target_from_parameters(shared)
    target = CheckerboardTarget(*(args.squares or (configured.squares_x, configured.squares_y)),
                                args.square_m or configured.square_m,
                                tuple(args.target_offset or configured.offset_tool0_m))
    settings = CalibrationSettings.from_parameters(
        section, grid_x_m=args.grid_x_m, grid_y_m=args.grid_y_m, grid_z_m=args.grid_z_m, grid_counts=args.grid_counts,
        tool_yaw_rad=args.tool_yaw_rad, settle_s=args.settle_s, min_detections=args.min_detections,
        max_rms_m=None if args.max_rms_mm is None else args.max_rms_mm / 1000.0,
        fit_depth_scale=False if args.no_depth_scale else None, target=target)
    return path, shared, cell, executor, settings


def run_inprocess(args, shared, cell, executor, settings, progress):
    import numpy as np

    from vpg_executor.motion import Arm
    from vpg_executor.sim_motion import SimCellBackend
    from vpg_sim_bridge.camera import depth_to_millimetres
    from vpg_sim_bridge.cell import SimCell

    from .procedure import collect_points

    sim = SimCell(cell, shared_params=shared, calibration_target=settings.target,
                  true_camera_pose=args.true_camera_pose)
    try:
        arm = Arm(SimCellBackend(sim, executor), cell, executor)

        def grab(settle_s):
            sim.step(int(round(settle_s / sim.time_step_s)))
            rgb, depth = sim.render_camera()
            # The millimetre depth that sim_node publishes, so both paths see the same data.
            return rgb, depth_to_millimetres(depth).astype(np.float32) / 1000.0, cell.camera.intrinsics
        return collect_points(arm, grab, settings, progress)
    finally:
        sim.close()


def run_graph(args, shared, cell, executor, settings, progress):
    from vpg_executor.motion import Arm

    from .procedure import collect_points
    from .ros import SpinningNode

    with SpinningNode(executor, bool(shared.get("use_sim_time", False)), cell.camera.intrinsics) as node:
        node.wait_ready(args.wait_s)
        arm = Arm(node.backend, cell, executor)
        return collect_points(arm, node.grab_frame, settings, progress)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.true_camera_pose and not args.inprocess:
        parser.error("--true-camera-pose is for --inprocess; sim_node takes true_camera_pose as a parameter")
    log = sys.stderr if args.json else sys.stdout
    try:
        path, shared, cell, executor, settings = load_inputs(args)
    except (OSError, KeyError, ValueError) as error:
        print(f"vpg calibrate: {error}", file=sys.stderr)
        return 2

    from vpg_executor.motion import MotionError, SafetyError
    from vpg_perception.calibration import CalibrationError
    from vpg_perception.config_writer import write_calibration

    from . import report
    from .procedure import grid_summary, solve

    points = settings.grid()
    print(f"calibrating {path} ({'in-process cell' if args.inprocess else 'over the robot and camera topics'}): "
          f"{len(points)} grid points ({grid_summary(points)}), yaw {settings.tool_yaw_rad:.3f} rad", file=log, flush=True)

    def progress(record, total):
        seen = (f"board at pixel ({record.centre_px[0]:.1f}, {record.centre_px[1]:.1f}), depth {record.depth_m:.3f} m"
                if record.detected else f"not seen: {record.error}")
        print(f"  [{record.index + 1}/{total}] tcp {[round(v, 3) for v in record.tcp_target_m]}: {seen}",
              file=log, flush=True)

    started = time.monotonic()
    records, result, error = [], None, ""
    extra = {"config": str(path), "dry_run": args.dry_run, "inprocess": args.inprocess, "written": False}
    try:
        records = (run_inprocess if args.inprocess else run_graph)(args, shared, cell, executor, settings, progress)
        result = solve(records, settings)
    except (CalibrationError, MotionError, SafetyError, RuntimeError) as failure:
        error = str(failure)
    extra["wall_s"] = round(time.monotonic() - started, 1)
    if result is not None and not args.dry_run:
        try:
            extra["backup"] = str(write_calibration(path, result.pose_xyz_quat, result.depth_scale
                                                    if settings.fit_depth_scale else None))
            extra["written"] = True
        except (OSError, ValueError) as failure:
            result, error = None, f"could not write {path}: {failure}"
    data = report.summary(records, result, cell.camera.pose_xyz_quat, error=error, **extra)
    report.write_outputs(args.out, data)
    print(report.format_text(data), file=log, flush=True)
    if args.json:
        print(json.dumps(data))
    return 0 if data["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
