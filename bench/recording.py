#!/usr/bin/env python3
"""Benchmark entry point: `.venv/bin/python bench/recording.py [--help]` is `vpg bench recording`.

The benchmark itself lives in vpg_executor.recording_bench; figures are recorded in
docs/benchmarks.md.
"""
import sys

from vpg_executor.recording_bench import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
