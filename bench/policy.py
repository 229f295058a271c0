#!/usr/bin/env python3
"""Benchmark entry point: `.venv/bin/python bench/policy.py [--help]` is `vpg bench policy`.

The benchmark itself lives in vpg_policy.bench, so the installed `vpg` command and a robot PC's
colcon install run the same code; figures are recorded in docs/benchmarks.md.
"""
import sys

from vpg_policy.bench import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
