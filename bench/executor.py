#!/usr/bin/env python3
"""Benchmark entry point: `.venv/bin/python bench/executor.py [--help]` is `vpg bench executor`.

The benchmark itself lives in vpg_executor.bench, so the installed `vpg` command and a robot PC's
colcon install run the same code; figures are recorded in docs/benchmarks.md.
"""
import sys

from vpg_executor.bench import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
