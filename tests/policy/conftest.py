"""Passive OpenMP waits for the policy tests, as vpg_policy sets for its users: some test modules
import torch before vpg_policy, and spinning OpenMP threads make the shared 2-core machine several
times slower (docs/benchmarks.md). Must run before torch loads, hence here."""
import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
