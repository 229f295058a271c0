"""UR5 kinematics, ruckig trajectories, push/grasp primitives, rewards and MCAP recording for VPG."""
