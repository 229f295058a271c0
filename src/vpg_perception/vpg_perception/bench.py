"""``vpg bench perception``: heightmap speed of ``compute_heightmap`` against the straightforward
port of the original VPG ``get_heightmap`` (``heightmap_reference``), on synthetic 640x480
tabletop frames of the sim cell, in one process pinned to one CPU core. The library's NumPy
version (its fallback where the compiled kernel is not built) is timed in the same run."""
from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import platform
import sys
import time

import numpy as np

from .cell_config import load_cell_config
from .heightmap import HeightmapProjector, compute_heightmap, kernel_available
from .heightmap_reference import get_heightmap
from .synthetic_scene import random_boxes, render

_log = logging.getLogger(__name__)
TARGET_MS = 2.0
TARGET_SPEEDUP = 10.0


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _time_ms(function, repeats: int) -> tuple[list[float], list[float]]:
    """Wall-clock and CPU (this thread's) milliseconds per call; on a shared machine the CPU time
    leaves out the time the process waited for a core."""
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.thread_time()
        function()
        cpu.append((time.thread_time() - start_cpu) * 1e3)
        wall.append((time.perf_counter() - start) * 1e3)
    return wall, cpu


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="vpg bench perception", description=__doc__)
    parser.add_argument("--frames", type=int, default=4, help="distinct synthetic frames (default 4)")
    parser.add_argument("--repeats", type=int, default=100, help="timed library runs per frame (default 100)")
    parser.add_argument("--reference-repeats", type=int, default=5, help="timed reference runs per frame (default 5)")
    parser.add_argument("--boxes", type=int, default=15, help="boxes on the table per frame (default 15)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--all-cores", action="store_true", help="do not pin the process to one core")
    parser.add_argument("--config", default=None, help="cell parameter file (default config/sim_cell.yaml)")
    parser.add_argument("--camera-pose", type=float, nargs=7, metavar=("X", "Y", "Z", "QX", "QY", "QZ", "QW"),
                        help="camera pose in base instead of the config's, e.g. the original's oblique view: "
                             "$(python -c 'from vpg_sim_bridge.camera import oblique_camera_pose as p; print(*p())')")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout instead of text")
    args = parser.parse_args(argv)
    if args.frames < 1 or args.repeats < 1 or args.reference_repeats < 1:
        parser.error("--frames, --repeats and --reference-repeats must be >= 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(list(sys.argv[1:] if argv is None else argv))
    logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stderr)
    pinned = None
    if not args.all_cores and hasattr(os, "sched_setaffinity"):
        pinned = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {pinned})
    cell = load_cell_config(args.config)
    camera = cell.camera if args.camera_pose is None else dataclasses.replace(cell.camera,
                                                                             pose_xyz_quat=tuple(args.camera_pose))
    k, pose = camera.intrinsics, camera.pose_matrix
    limits, resolution = cell.workspace.as_limits(), cell.heightmap_resolution
    rng = np.random.default_rng(args.seed)
    numpy_version = HeightmapProjector(k, pose, limits, resolution, (cell.camera.height, cell.camera.width),
                                       use_kernel=False)
    library, library_cpu, numpy_times, reference, mismatches = [], [], [], [], 0
    for index in range(args.frames):
        frame = render(camera, random_boxes(cell.workspace, args.boxes, rng), rng)
        ours = compute_heightmap(frame.color, frame.depth_m, k, pose, limits, resolution)
        fallback = numpy_version.project(frame.color, frame.depth_m)
        theirs = get_heightmap(frame.color, frame.depth_m, k, pose, limits, resolution)
        if not (np.array_equal(ours[0], theirs[0]) and np.allclose(ours[1], theirs[1], rtol=0, atol=1e-9)
                and np.array_equal(ours[0], fallback[0]) and np.array_equal(ours[1], fallback[1])):
            mismatches += 1
        wall, cpu = _time_ms(lambda: compute_heightmap(frame.color, frame.depth_m, k, pose, limits, resolution),
                             args.repeats)
        library += wall
        library_cpu += cpu
        numpy_times += _time_ms(lambda: numpy_version.project(frame.color, frame.depth_m), args.repeats)[0]
        reference += _time_ms(lambda: get_heightmap(frame.color, frame.depth_m, k, pose, limits, resolution),
                              args.reference_repeats)[0]
        _log.info("frame %d/%d: library median %.2f ms, its NumPy version %.2f ms, reference median %.1f ms",
                  index + 1, args.frames, np.median(library[-args.repeats:]), np.median(numpy_times[-args.repeats:]),
                  np.median(reference[-args.reference_repeats:]))
    lib_ms, ref_ms, numpy_ms = float(np.median(library)), float(np.median(reference)), float(np.median(numpy_times))
    summary = {
        "benchmark": "perception.heightmap",
        "image": f"{cell.camera.width}x{cell.camera.height}",
        "grid": "x".join(str(v) for v in cell.grid_shape),
        "camera_pose": list(camera.pose_xyz_quat),
        "frames": args.frames,
        "library_runs": len(library),
        "reference_runs": len(reference),
        "library_median_ms": round(lib_ms, 3),
        "library_min_ms": round(float(np.min(library)), 3),
        "library_cpu_median_ms": round(float(np.median(library_cpu)), 3),
        "library_p10_ms": round(float(np.percentile(library, 10)), 3),
        "library_p90_ms": round(float(np.percentile(library, 90)), 3),
        "library_path": "compiled kernel" if kernel_available() else "numpy",
        "numpy_version_median_ms": round(numpy_ms, 3),
        "reference_median_ms": round(ref_ms, 2),
        "speedup": round(ref_ms / lib_ms, 1),
        "identical_results": mismatches == 0,
        "meets_2ms": lib_ms <= TARGET_MS,
        "meets_10x": ref_ms / lib_ms >= TARGET_SPEEDUP,
        "pinned_core": pinned,
        "cpu": _cpu_model(),
        "load_average_1min": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
        "numpy": np.__version__,
        "python": platform.python_version(),
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"heightmap {summary['image']} -> {summary['grid']}, {args.frames} frames, "
              f"core {pinned}, {summary['cpu']}")
        print(f"  compute_heightmap   median {lib_ms:8.3f} ms  (min {summary['library_min_ms']:.3f}, "
              f"p10 {summary['library_p10_ms']:.3f}, "
              f"p90 {summary['library_p90_ms']:.3f}; {len(library)} runs)")
        print(f"  compute_heightmap   median {summary['library_cpu_median_ms']:8.3f} ms of CPU time "
              f"({summary['library_path']})")
        print(f"  its NumPy version   median {numpy_ms:8.3f} ms  (the fallback without the kernel)")
        print(f"  reference port      median {ref_ms:8.2f} ms  ({len(reference)} runs)")
        print(f"  speed-up            {summary['speedup']:.1f}x   identical results: {summary['identical_results']}")
        print(f"  targets: <= {TARGET_MS} ms {'met' if summary['meets_2ms'] else 'NOT met'}, "
              f">= {TARGET_SPEEDUP:.0f}x {'met' if summary['meets_10x'] else 'NOT met'} "
              f"(load average {summary['load_average_1min']})")
    return 0 if mismatches == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
