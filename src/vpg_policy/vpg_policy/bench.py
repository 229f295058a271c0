"""``vpg bench policy``: /vpg/select_action round trip from another process (the default ``fast``
network, then the paper's ``densenet`` in the same run), the training step time, and optionally
the synthetic grasp-learning curve with the object mask off and on.

Each network runs in a real ``policy_node`` child on a private ROS domain; this process publishes
one synthetic heightmap and times ``call_async`` -> answer. Targets (issue 4): fast median
<= 150 ms, densenet >= 100x slower, one training step <= 400 ms.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import signal
import statistics
import subprocess
import sys
import time

import numpy as np

TARGET_FAST_MS = 150.0
TARGET_RATIO = 100.0
TARGET_TRAIN_MS = 400.0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="vpg bench policy", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--calls", type=int, default=30, help="timed select_action calls, fast network")
    parser.add_argument("--paper-calls", type=int, default=2, help="timed calls, densenet (minutes each here)")
    parser.add_argument("--skip-paper", action="store_true", help="leave out the densenet configuration")
    parser.add_argument("--train-steps", type=int, default=20, help="timed training steps (fast network)")
    parser.add_argument("--learning", action="store_true",
                        help="also the synthetic grasp-learning curve, training without and with the object mask (minutes)")
    parser.add_argument("--learning-steps", type=int, default=100)
    parser.add_argument("--call-timeout-s", type=float, default=1200.0)
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    return parser


def summary(values_ms: list[float]) -> dict:
    ordered = sorted(values_ms)
    return {"n": len(ordered), "median_ms": round(statistics.median(ordered), 2),
            "p90_ms": round(ordered[min(len(ordered) - 1, int(0.9 * len(ordered)))], 2),
            "min_ms": round(ordered[0], 2), "max_ms": round(ordered[-1], 2)}


def bench_env() -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(150 + os.getpid() % 80)   # private: never answers a running graph
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    try:
        from vpg_perception.cell_config import find_config_dir
        profile = find_config_dir() / "fastdds_shm.xml"
        if profile.is_file():
            env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(profile))
    except FileNotFoundError:
        pass
    return env


def round_trips(network: str, calls: int, timeout_s: float, progress) -> dict:
    """Start policy_node with ``network``, publish a heightmap, time ``calls`` answered calls."""
    os.environ.update(bench_env())
    import rclpy
    from builtin_interfaces.msg import Time
    from std_msgs.msg import Header
    from vpg_interfaces.msg import Heightmap
    from vpg_interfaces.srv import SelectAction
    from vpg_perception.cell_config import load_cell_config
    from vpg_perception.ros_conversions import heightmap_to_msg

    from .synthetic import block_scene

    cell = load_cell_config()
    exe = pathlib.Path(sys.executable).parent / "policy_node"
    child = subprocess.Popen([str(exe), "--ros-args", "-p", f"network:={network}", "-p", "max_heightmap_age_s:=0.0"],
                             env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("vpg_bench_policy", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        client = node.create_client(SelectAction, "/vpg/select_action")
        publisher = node.create_publisher(Heightmap, "/vpg/heightmap", 2)
        if not client.wait_for_service(timeout_sec=180.0):
            raise RuntimeError(f"policy_node ({network}) offered no /vpg/select_action within 180 s")
        rng = np.random.default_rng(0)
        color, height, _ = block_scene(rng)
        for _ in range(3):
            c2, h2, _ = block_scene(rng)
            color, height = np.maximum(color, c2), np.maximum(height, h2)
        msg = heightmap_to_msg(color, height, cell.heightmap_resolution, cell.workspace,
                               Header(frame_id=cell.robot_frame, stamp=Time(sec=1)))
        deadline = time.monotonic() + 60.0
        while publisher.get_subscription_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        round_ms, inference_ms = [], []
        warmups = 1 if network == "fast" else 0
        while len(round_ms) < calls:
            publisher.publish(msg)
            executor.spin_once(timeout_sec=0.01)
            start = time.perf_counter()
            future = client.call_async(SelectAction.Request(explore=False))
            executor.spin_until_future_complete(future, timeout_sec=timeout_s)
            elapsed = (time.perf_counter() - start) * 1000.0
            response = future.result()
            if response is None:
                raise RuntimeError(f"select_action ({network}) gave no answer within {timeout_s} s")
            if not response.success:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"policy_node ({network}) keeps refusing: {response.message}")
                continue
            if warmups:
                warmups -= 1
                continue
            round_ms.append(elapsed)
            inference_ms.append(response.inference_ms)
            print(f"  {network}: call {len(round_ms)}/{calls}: {elapsed:.1f} ms", file=progress, flush=True)
        result = summary(round_ms)
        result["inference_median_ms"] = round(statistics.median(inference_ms), 2)
        return result
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        child.send_signal(signal.SIGINT)
        try:
            child.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(child.pid, signal.SIGKILL)
            child.wait()


def training_steps(steps: int) -> dict:
    """Median time of Trainer.train_step (executed sample + one replay) on synthetic transitions."""
    from .config import PolicyConfig
    from .records import Transition
    from vpg_perception import task
    from vpg_perception.task import Primitive
    from .synthetic import block_scene, empty_scene
    from .trainer import Trainer

    trainer = Trainer(PolicyConfig())
    rng = np.random.default_rng(0)
    times = []
    for k in range(steps + 4):
        color, height, centre = block_scene(rng)
        success = k % 2 == 0
        primitive = Primitive.PUSH if k % 4 == 3 else Primitive.GRASP
        after = empty_scene() if success else (color, height)
        reward = task.reward(primitive, success, success)
        result = trainer.train_step(Transition(color, height, primitive, centre[0], centre[1], k % 16, reward,
                                               success and primitive == Primitive.GRASP, success, *after))
        if k >= 4:   # after the first few, every step also replays a sample
            times.append(result.step_ms)
    return summary(times)


def learning_curves(steps: int) -> dict:
    from vpg_perception.cell_config import load_cell_config

    from .config import PolicyConfig
    from .synthetic import grasp_learning_run
    from .trainer import Trainer

    cell = load_cell_config()
    out = {}
    # Decoy scenes (a bright flat patch the untrained net goes for); evaluation is always unmasked.
    for mask_probability in (0.0, 0.5):
        trainer = Trainer(PolicyConfig())
        start = time.perf_counter()
        curve = grasp_learning_run(trainer, steps, cell.workspace, cell.heightmap_resolution, decoy=True,
                                   mask_probability=mask_probability, eval_every=max(steps // 5, 1), eval_scenes=10)
        out[f"mask_probability_{mask_probability}"] = {"curve": curve,
                                                       "wall_s": round(time.perf_counter() - start, 1)}
    return out


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    import torch
    torch.set_num_threads(2)
    progress = sys.stderr
    report: dict = {"command": "vpg bench policy " + " ".join(argv or []), "torch_threads": torch.get_num_threads(),
                    "cpu_count": os.cpu_count(), "load_avg_1min_start": round(os.getloadavg()[0], 2)}
    print("select_action round trip, fast network ...", file=progress, flush=True)
    report["fast"] = round_trips("fast", args.calls, args.call_timeout_s, progress)
    print("training steps ...", file=progress, flush=True)
    report["train_step"] = training_steps(args.train_steps)
    if not args.skip_paper:
        print("select_action round trip, densenet (the paper's; minutes per call here) ...", file=progress, flush=True)
        report["densenet"] = round_trips("densenet", args.paper_calls, args.call_timeout_s, progress)
        report["ratio_densenet_over_fast"] = round(report["densenet"]["median_ms"] / report["fast"]["median_ms"], 1)
    if args.learning:
        print("synthetic grasp learning, mask off and on ...", file=progress, flush=True)
        report["learning"] = learning_curves(args.learning_steps)
    report["load_avg_1min_end"] = round(os.getloadavg()[0], 2)
    checks = {"fast_median_le_150ms": report["fast"]["median_ms"] <= TARGET_FAST_MS,
              "train_step_median_le_400ms": report["train_step"]["median_ms"] <= TARGET_TRAIN_MS}
    if "ratio_densenet_over_fast" in report:
        checks["densenet_ge_100x_slower"] = report["ratio_densenet_over_fast"] >= TARGET_RATIO
    report["targets_met"] = checks
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        f = report["fast"]
        print(f"select_action round trip, fast:     median {f['median_ms']:.1f} ms  p90 {f['p90_ms']:.1f} ms "
              f"(n={f['n']}, inference {f['inference_median_ms']:.1f} ms)  target <= {TARGET_FAST_MS:.0f} ms")
        if "densenet" in report:
            d = report["densenet"]
            print(f"select_action round trip, densenet: median {d['median_ms'] / 1000:.1f} s (n={d['n']}); "
                  f"ratio {report['ratio_densenet_over_fast']:.0f}x  target >= {TARGET_RATIO:.0f}x")
        t = report["train_step"]
        print(f"training step (backprop + 1 replay): median {t['median_ms']:.1f} ms  p90 {t['p90_ms']:.1f} ms "
              f"(n={t['n']})  target <= {TARGET_TRAIN_MS:.0f} ms")
        for name, data in report.get("learning", {}).items():
            print(f"grasp learning {name}: " + ", ".join(f"step {s}: {r:.0%}" for s, r in data["curve"]))
        print("targets met: " + ", ".join(f"{k}={v}" for k, v in checks.items()))
    return 0 if all(checks.values()) else 1
