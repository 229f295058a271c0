"""Headless PyBullet UR5 + RG2 + RealSense cell speaking the real drivers' ROS interfaces."""
