"""The simulated cell and the policy in one process, without ROS: the same libraries the nodes
call (``cell``, ``policy``), plus bag recording and the graph-parity check."""
