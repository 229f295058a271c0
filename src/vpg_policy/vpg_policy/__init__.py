"""Push and grasp Q-networks, action selection and Q-learning for VPG (pure library + policy_node)."""
