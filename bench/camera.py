#!/usr/bin/env python3
"""Benchmark entry point: `.venv/bin/python bench/camera.py [--help]`, the simulated camera's frame rate.

The benchmark itself lives in vpg_sim_bridge.bench, so the installed package and a robot PC's
colcon install run the same code; figures are recorded in docs/benchmarks.md.
"""
import sys

from vpg_sim_bridge.bench import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
