#!/usr/bin/env python3
"""Benchmark entry point: `.venv/bin/python bench/decision.py [--help]` is `vpg bench decision`.

The benchmark itself lives in vpg_bringup.decision_bench; figures are recorded in
docs/benchmarks.md.
"""
import sys

from vpg_bringup.decision_bench import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
