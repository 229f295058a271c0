"""Push and grasp Q-networks, action selection and Q-learning for VPG (pure library + policy_node)."""
import os

# torch's OpenMP threads spin-wait between parallel regions by default. On the 2-core target the
# policy shares the CPU with the sim, perception and executor processes, and spinning threads
# starve them and each other: a fast-network forward measured 600 ms spinning vs 105 ms passive
# under the same load (docs/benchmarks.md). Must be set before torch loads libgomp; a value the
# user set wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
