# Simulator ground truth for one object (evaluation and tests only; never a policy input).
string name
# Mesh file name, e.g. 4.obj of the upstream block set.
string mesh
# RGB in 0..1.
float32[3] color
# Pose in base_link, metres.
geometry_msgs/Pose pose
# Inside the workspace bounds (x, y) and above the table.
bool in_workspace
