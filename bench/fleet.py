#!/usr/bin/env python3
"""Benchmark entry point: `.venv/bin/python bench/fleet.py [--help]` is `vpg bench fleet`.

The benchmark itself lives in vpg_bringup.fleet_bench; figures are recorded in docs/benchmarks.md.
"""
import sys

from vpg_bringup.fleet_bench import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
