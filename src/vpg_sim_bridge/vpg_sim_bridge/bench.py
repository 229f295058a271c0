"""Camera benchmark (``bench/camera.py``): the simulated RealSense's frame rate as a subscriber sees it.

A real ``sim_node`` child runs on a private ROS domain with the sim cell's parameters (camera due at
``camera_rate_hz`` of simulated time, paced at ``real_time_factor``); this process counts the colour
frames that arrive in two wall-clock windows: the arm at rest (the renderer reuses the last frame,
see ``MirrorRenderer``) and the arm sweeping its shoulder (every frame rendered). The baseline, in the
same run: the renderer alone, in this process, on the same scene and the same arm sweep, which
bounds what any node can deliver. Target (the former sim_node test): >= 5 frames per wall second
with the arm at rest.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import pathlib
import signal
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import yaml

TARGET_RESTING_HZ = 5.0
SWEEP_AMPLITUDE_RAD = 0.4
SWEEP_PERIOD_S = 4.0
COLOR_TOPIC = "/camera/camera/color/image_raw"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vpg bench camera", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=10.0, help="wall-clock length of each window (default 10)")
    parser.add_argument("--objects", type=int, default=10, help="objects dropped in the scene (default 10)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--render-frames", type=int, default=20, help="timed in-process renders (default 20)")
    parser.add_argument("--camera-rate-hz", type=float, default=None,
                        help="sim_node's camera_rate_hz instead of the config's (above the renderer's ceiling, "
                             "the renderer sets the rate and due frames are skipped)")
    parser.add_argument("--start-timeout-s", type=float, default=180.0,
                        help="longest wait for sim_node's first frame (start-up and the scene's drop)")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout instead of text")
    return parser


def sweep_positions(home: np.ndarray, t_s: float) -> np.ndarray:
    """The arm's pose ``t_s`` into the sweep: shoulder pan home +- SWEEP_AMPLITUDE_RAD (rad)."""
    q = np.array(home, dtype=np.float64)
    q[0] += SWEEP_AMPLITUDE_RAD * math.sin(2.0 * math.pi * t_s / SWEEP_PERIOD_S)
    return q


def _ms_summary(values_ms: list[float]) -> dict:
    ordered = sorted(values_ms)
    return {"n": len(ordered), "median_ms": round(statistics.median(ordered), 1), "min_ms": round(ordered[0], 1),
            "p90_ms": round(ordered[min(len(ordered) - 1, int(0.9 * len(ordered)))], 1)}


def render_baseline(objects: int, seed: int, frames: int) -> dict:
    """MirrorRenderer alone, in this thread: one 640x480 frame per arm pose of the sweep (none reused)."""
    from vpg_sim_bridge.cell import default_cell
    from vpg_sim_bridge.renderer import MirrorRenderer

    cell = default_cell()
    renderer = None
    try:
        cell.reset_scene(objects, seed=seed)
        renderer = MirrorRenderer(cell.camera, cell.render_settings)
        renderer.render(cell.visual_snapshot())  # builds the mirror world; untimed
        wall, cpu = [], []
        for k in range(frames):
            cell.set_joint_positions_now(sweep_positions(cell.home_positions, 0.1 * (k + 1)))
            snapshot = cell.visual_snapshot()
            start, start_cpu = time.perf_counter(), time.thread_time()
            renderer.render(snapshot)
            cpu.append((time.thread_time() - start_cpu) * 1e3)
            wall.append((time.perf_counter() - start) * 1e3)
        if renderer.renders != frames + 1:
            raise RuntimeError(f"the baseline reused frames ({renderer.renders} renders for {frames + 1} poses)")
        result = _ms_summary(wall)
        result["cpu_median_ms"] = round(statistics.median(cpu), 1)
        result["ceiling_hz"] = round(1000.0 / result["median_ms"], 2)
        return result
    finally:
        if renderer is not None:
            renderer.close()
        cell.close()


def bench_env(domain_id: int) -> dict:
    """The environment of sim_node (and, where unset, of this process's DDS): ``domain_id``, this
    machine only, the repository's shared-memory transport profile."""
    env = {"ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    try:
        from vpg_perception.cell_config import find_config_dir
        profile = find_config_dir() / "fastdds_shm.xml"
        if profile.is_file():
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    except FileNotFoundError:
        pass
    return env


class _Frames:
    """Colour frames as they arrive: (wall arrival s, stamp s), and sim_node's diagnostics."""

    def __init__(self):
        self.arrivals: list[tuple[float, float]] = []
        self.diagnostics: dict[str, str] = {}
        self.pan_rad: float | None = None

    def color_callback(self, msg) -> None:
        self.arrivals.append((time.perf_counter(), msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9))

    def diagnostics_callback(self, msg) -> None:
        for status in msg.status:
            if status.name == "sim_node":
                self.diagnostics = {kv.key: kv.value for kv in status.values}

    def joint_callback(self, msg) -> None:
        if msg.position:
            self.pan_rad = float(msg.position[0])


def _window(executor, frames: _Frames, seconds: float) -> dict:
    """Spin for ``seconds`` of wall time; what arrived in that window."""
    skipped_before = int(frames.diagnostics.get("frames_skipped", 0))
    first = len(frames.arrivals)
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        executor.spin_once(timeout_sec=0.05)
    wall_s = time.perf_counter() - start
    got = frames.arrivals[first:]
    stamps = [s for _, s in got]
    sim_s = stamps[-1] - stamps[0] if len(stamps) > 1 else 0.0
    gaps = [b - a for (a, _), (b, _) in zip(got, got[1:])]
    return {"frames": len(got), "wall_s": round(wall_s, 2), "rate_hz": round(len(got) / wall_s, 2),
            "sim_time_factor": round(sim_s / (got[-1][0] - got[0][0]), 2) if len(got) > 1 else None,
            "gap_median_ms": round(statistics.median(gaps) * 1e3, 1) if gaps else None,
            "gap_max_ms": round(max(gaps) * 1e3, 1) if gaps else None,
            "stamps_increasing": all(a < b for a, b in zip(stamps, stamps[1:])),
            "skipped": int(frames.diagnostics.get("frames_skipped", 0)) - skipped_before}


def _stop(child: subprocess.Popen) -> None:
    if child.poll() is None:
        child.send_signal(signal.SIGINT)
    try:
        child.wait(timeout=20)
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)
        child.wait()


def node_windows(objects: int, seed: int, seconds: float, start_timeout_s: float,
                 camera_rate_hz: float | None = None) -> dict:
    """Start sim_node, then count colour frames with the arm at rest and while it sweeps."""
    domain_id = 200 + os.getpid() % 30   # private, and outside the tests' 100-199
    env = bench_env(domain_id)
    for name in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE"):
        if name in env:
            os.environ.setdefault(name, env[name])   # the domain goes to rclpy.init, not the environment
    import rclpy
    from builtin_interfaces.msg import Duration
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Image, JointState
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from vpg_perception.cell_config import find_config_dir, read_node_parameters
    from vpg_sim_bridge.node_params import NODE_DEFAULTS, shared_defaults

    exe = pathlib.Path(sys.executable).parent / "sim_node"
    if not exe.exists():
        raise FileNotFoundError(f"{exe} missing: run `make setup`")
    config = find_config_dir() / "sim_cell.yaml"
    node_params = {**NODE_DEFAULTS, **read_node_parameters(config, "sim_node")}
    shared = {**shared_defaults(), **read_node_parameters(config)}
    scratch, child = None, None
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=domain_id)
    node = rclpy.create_node("vpg_bench_camera", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    frames = _Frames()
    try:
        if camera_rate_hz is not None:
            # A -p value is a "/**" value, which the file's sim_node section beats: change the file.
            document = yaml.safe_load(config.read_text())
            node_params["camera_rate_hz"] = float(camera_rate_hz)
            document["sim_node"]["ros__parameters"]["camera_rate_hz"] = float(camera_rate_hz)
            scratch = tempfile.NamedTemporaryFile("w", prefix="vpg_bench_camera_", suffix=".yaml", delete=False)
            with scratch:
                yaml.safe_dump(document, scratch)
            config = pathlib.Path(scratch.name)
        child = subprocess.Popen([str(exe), "--ros-args", "--params-file", str(config),
                                  "-p", f"default_num_objects:={objects}", "-p", f"seed:={seed}"],
                                 env={**os.environ, **env}, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                 start_new_session=True)
        node.create_subscription(Image, COLOR_TOPIC, frames.color_callback,
                                 QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE))
        node.create_subscription(DiagnosticArray, "/diagnostics", frames.diagnostics_callback, 10)
        node.create_subscription(JointState, "/joint_states", frames.joint_callback, 10)
        trajectories = node.create_publisher(JointTrajectory, "/scaled_joint_trajectory_controller/joint_trajectory", 10)
        deadline = time.monotonic() + start_timeout_s
        while (len(frames.arrivals) < 2 or not frames.diagnostics or trajectories.get_subscription_count() == 0) \
                and time.monotonic() < deadline:
            if child.poll() is not None:
                raise RuntimeError(f"sim_node exited with code {child.returncode} before its first frames")
            executor.spin_once(timeout_sec=0.05)
        if len(frames.arrivals) < 2:
            raise RuntimeError(f"no frames on {COLOR_TOPIC} within {start_timeout_s:.0f} s of starting sim_node")
        resting = _window(executor, frames, seconds)

        home = np.asarray(shared["home_joint_positions"], dtype=np.float64)
        names = list(shared["joint_names"])
        msg = JointTrajectory(joint_names=names)
        for k in range(1, int((seconds + 10.0) / 0.1) + 1):  # outlasts the window, also at a slow sim
            t_s = 0.1 * k
            msg.points.append(JointTrajectoryPoint(
                positions=[float(v) for v in sweep_positions(home, t_s)],
                time_from_start=Duration(sec=int(t_s), nanosec=int(round((t_s % 1.0) * 1e9)))))
        trajectories.publish(msg)
        deadline = time.monotonic() + 30.0
        while (frames.pan_rad is None or abs(frames.pan_rad - home[0]) < 0.02) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if frames.pan_rad is None or abs(frames.pan_rad - home[0]) < 0.02:
            raise RuntimeError("the arm did not start its sweep within 30 s (trajectory rejected? see sim_node's log)")
        sweeping = _window(executor, frames, seconds)
        if child.poll() is not None:
            raise RuntimeError(f"sim_node exited with code {child.returncode} during the benchmark")
        nominal = float(node_params["camera_rate_hz"]) * float(node_params["real_time_factor"])
        return {"camera_rate_hz": float(node_params["camera_rate_hz"]),
                "real_time_factor": float(node_params["real_time_factor"]), "nominal_hz": nominal,
                "resting": resting, "sweeping": sweeping}
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        if child is not None:
            _stop(child)
        if scratch is not None:
            os.unlink(scratch.name)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.render_frames < 1 or (args.camera_rate_hz is not None and args.camera_rate_hz <= 0):
        parser.error("--seconds and --camera-rate-hz must be > 0, --render-frames >= 1")
    progress = sys.stderr
    report: dict = {"command": "bench/camera.py " + " ".join(argv),
                    "cpu_count": os.cpu_count(), "load_avg_1min_start": round(os.getloadavg()[0], 2),
                    "objects": args.objects, "seed": args.seed}
    print("in-process render baseline ...", file=progress, flush=True)
    report["render"] = render_baseline(args.objects, args.seed, args.render_frames)
    print(f"sim_node: {args.seconds:.0f} s arm at rest, then {args.seconds:.0f} s sweeping ...", file=progress, flush=True)
    report.update(node_windows(args.objects, args.seed, args.seconds, args.start_timeout_s, args.camera_rate_hz))
    report["load_avg_1min_end"] = round(os.getloadavg()[0], 2)
    # Nothing can deliver more than the frames that fall due, nor more than the renderer makes.
    report["bound_hz"] = round(min(report["nominal_hz"], report["render"]["ceiling_hz"]), 2)
    report["ratio_resting_over_nominal"] = round(report["resting"]["rate_hz"] / report["nominal_hz"], 2)
    report["ratio_sweeping_over_bound"] = round(report["sweeping"]["rate_hz"] / report["bound_hz"], 2)
    checks = {"resting_ge_5hz": report["resting"]["rate_hz"] >= TARGET_RESTING_HZ,
              "stamps_increasing": report["resting"]["stamps_increasing"] and report["sweeping"]["stamps_increasing"]}
    report["targets_met"] = checks
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        r = report["render"]
        print(f"renderer alone (baseline):  median {r['median_ms']:.1f} ms/frame (min {r['min_ms']:.1f}, "
              f"CPU {r['cpu_median_ms']:.1f}) -> at most {r['ceiling_hz']:.1f} frames/s")
        for name in ("resting", "sweeping"):
            w = report[name]
            print(f"sim_node, arm {name:<8}:  {w['rate_hz']:.2f} frames/s ({w['frames']} in {w['wall_s']:.1f} s, "
                  f"gap median {w['gap_median_ms']} ms, max {w['gap_max_ms']} ms, {w['skipped']} skipped, "
                  f"sim/wall {w['sim_time_factor']})")
        print(f"nominal {report['nominal_hz']:.1f} frames/s (camera_rate_hz x real_time_factor); "
              f"at rest {report['ratio_resting_over_nominal']:.2f}x nominal; sweeping "
              f"{report['ratio_sweeping_over_bound']:.2f}x min(nominal, renderer) = {report['bound_hz']:.1f} frames/s")
        print("targets met: " + ", ".join(f"{k}={v}" for k, v in checks.items())
              + f"  (target at rest >= {TARGET_RESTING_HZ:.0f} frames/s)")
    return 0 if all(checks.values()) else 1
