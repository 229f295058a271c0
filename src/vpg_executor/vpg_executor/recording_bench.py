"""`vpg bench recording`: how complete executor_node's bag of the sim graph is, against what a
separate subscriber received over the same stretch (the baseline, in the same run).

It starts sim_node, heightmap_node and a recording executor_node on a private ROS domain, with
``--load`` busy processes beside them (a loaded robot PC or CI machine), records for
``--seconds``, stops the executor with SIGINT (a clean close) and reads the bag. For the fast
topics it prints the messages the subscriber saw inside the bag's time span, how many of those the
bag holds, and the longest gap between consecutive messages in the bag (sim time).
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time

# A new subscription can miss samples while DDS matches it with the publisher: losses within the
# bag's first second are counted apart from those after it.
SETTLE_S = 1.0
TOPICS = ("/joint_states", "/onrobot/joint_states", "/force_torque_sensor_broadcaster/wrench")


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _bag_stamps(path: pathlib.Path) -> dict[str, list[float]]:
    from rosbags.highlevel import AnyReader

    stamps: dict[str, list[float]] = {t: [] for t in TOPICS}
    with AnyReader([path]) as reader:
        connections = [c for c in reader.connections if c.topic in stamps]
        for connection, _, raw in reader.messages(connections=connections):
            stamps[connection.topic].append(_stamp(reader.deserialize(raw, connection.msgtype)))
    return stamps


def _figures(seen: list[float], recorded: list[float]) -> dict:
    if not recorded:
        return {"seen": len(seen), "in_bag_span": 0, "recorded": 0, "missing": len(seen),
                "missing_after_first_s": len(seen), "completeness": 0.0,
                "largest_gap_s": None}
    lo, hi = min(recorded), max(recorded)
    expected = [s for s in seen if lo <= s <= hi]
    present = set(recorded)
    missing = sum(s not in present for s in expected)
    missing_after_settle = sum(s not in present for s in expected if s >= lo + SETTLE_S)
    ordered = sorted(recorded)
    gaps = [(b - a, a - lo) for a, b in zip(ordered, ordered[1:])]
    largest, at = max(gaps, default=(0.0, 0.0))
    return {"seen": len(seen), "in_bag_span": len(expected), "recorded": len(recorded), "missing": missing,
            "missing_after_first_s": missing_after_settle, "completeness": 1.0 - missing / max(len(expected), 1), "largest_gap_s": largest,
            "largest_gap_after_s": at}


def run(seconds: float, load: int, config: pathlib.Path, workdir: pathlib.Path) -> dict:
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    bindir = pathlib.Path(sys.executable).parent
    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + os.getpid() % 50), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    params = ["--ros-args", "--params-file", str(config / "sim_cell.yaml")]
    loads = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(load)]
    procs = [subprocess.Popen([str(bindir / "sim_node"), *params, "-p", "default_num_objects:=4"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True),
             subprocess.Popen([str(bindir / "heightmap_node"), *params], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)]
    log = open(workdir / "executor.log", "w")
    executor = subprocess.Popen([str(bindir / "executor_node"), *params, "-p", "record:=true", "-p", "record_name:=bench",
                                 "-p", f"record_dir:={workdir}"], env=env, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
    rclpy.init()
    node = rclpy.create_node("recording_bench")
    seen: dict[str, list[float]] = {t: [] for t in TOPICS}
    for topic, kind in zip(TOPICS, (JointState, JointState, WrenchStamped)):
        node.create_subscription(kind, topic, lambda m, t=topic: seen[t].append(_stamp(m)), 200)
    bag = workdir / "bench.mcap"
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and not (bag.exists() and bag.stat().st_size > 1_000_000):
            rclpy.spin_once(node, timeout_sec=0.1)
        started = time.monotonic()
        last_report = started
        while time.monotonic() - started < seconds:
            rclpy.spin_once(node, timeout_sec=0.05)
            if time.monotonic() - last_report >= 5.0:
                last_report = time.monotonic()
                print(f"  recording: {last_report - started:.0f} / {seconds:.0f} s", file=sys.stderr)
        os.killpg(executor.pid, signal.SIGINT)
        executor.wait(timeout=30.0)
        for _ in range(20):  # what was in flight to the subscriber when the executor stopped
            rclpy.spin_once(node, timeout_sec=0.01)
    finally:
        for proc in [executor, *procs]:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
        for proc in [executor, *procs]:
            try:
                proc.wait(timeout=15.0)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
        for proc in loads:
            proc.kill()
        node.destroy_node()
        rclpy.try_shutdown()
    log.close()
    closing = [line.strip() for line in (workdir / "executor.log").read_text().splitlines() if "bag closed" in line]
    recorded = _bag_stamps(bag)
    return {"seconds": seconds, "load_processes": load, "load_avg_1min": os.getloadavg()[0],
            "recorder": closing[-1].split("bag closed: ", 1)[-1] if closing else "no closing line",
            "topics": {t: _figures(seen[t], recorded[t]) for t in TOPICS}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="vpg bench recording", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=20.0, help="how long to record, wall clock (default 20)")
    parser.add_argument("--load", type=int, default=2, help="busy processes run beside the graph (default 2)")
    parser.add_argument("--config", type=pathlib.Path, default=None,
                        help="folder holding sim_cell.yaml (default: the repository's config/)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.load < 0:
        parser.error("--seconds must be > 0 and --load >= 0")
    from vpg_perception.cell_config import find_config_dir

    config = args.config or find_config_dir()
    if not (config / "sim_cell.yaml").is_file():
        parser.error(f"{config / 'sim_cell.yaml'} does not exist")
    with tempfile.TemporaryDirectory(prefix="vpg_bench_recording_") as tmp:
        result = run(args.seconds, args.load, config, pathlib.Path(tmp))
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"recorded the sim graph for {result['seconds']:.0f} s beside {result['load_processes']} busy processes "
          f"(load avg {result['load_avg_1min']:.1f})")
    print(f"recorder: {result['recorder']}")
    print(f"{'topic':44s} {'seen':>6s} {'in bag':>7s} {'missing':>8s} {'after 1 s':>9s} {'complete':>9s} {'largest gap':>20s}")
    for topic, f in result["topics"].items():
        gap = "-" if f["largest_gap_s"] is None else \
            f"{f['largest_gap_s'] * 1000:.0f} ms at {f['largest_gap_after_s']:.1f} s"
        print(f"{topic:44s} {f['in_bag_span']:6d} {f['recorded']:7d} {f['missing']:8d} "
              f"{f['missing_after_first_s']:9d} {100 * f['completeness']:8.2f}% {gap:>20s}")
    return 0
