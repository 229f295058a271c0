# Ground truth of the simulated cell (sim_node only; a real cell has no such topic): every
# contact between the robot (arm links, gripper body, fingers) and another body at one physics
# step, for checking after the fact that guarded motions touched nothing they should not.
# One entry per (robot link, body) pair, normal forces summed over its contact points.
std_msgs/Header header
# The other body: an object's name (object_<i>, as /sim/scene_state), "table" or "floor".
string[] body_names
# The robot link that touches it (e.g. finger_left, finger_right, gripper_body, wrist_3_link).
string[] robot_links
# Summed normal force, newtons.
float64[] normal_force
