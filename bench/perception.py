#!/usr/bin/env python3
"""Benchmark entry point: `.venv/bin/python bench/perception.py [--help]` is `vpg bench perception`.

The benchmark itself lives in vpg_perception.bench, so the installed `vpg` command and a robot PC's
colcon install run the same code; figures are recorded in docs/benchmarks.md.
"""
import sys

from vpg_perception.bench import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
