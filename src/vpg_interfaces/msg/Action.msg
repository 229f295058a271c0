# One motion primitive chosen on the heightmap, with its tool target in base_link.
uint8 PUSH=0
uint8 GRASP=1

# PUSH or GRASP.
uint8 primitive
# Heightmap cell of the action (row indexes y, column indexes x; see Heightmap.msg).
int32 pixel_row
int32 pixel_col
# Index of the rotated Q map, 0..num_rotations-1 (16 by default, 22.5 degree steps).
int32 rotation_index
# Radians, about base_link +z: the gripper yaw for a grasp (jaw closing direction),
# the push direction for a push (0 = +x).
float64 angle
# Tool target in base_link, metres: the grasp centre, or the push start point,
# with orientation = top-down tool rotated by angle about z.
geometry_msgs/PoseStamped pose
# Grasps only: how far below the local top (metres) the fingertips go; 0 = the executor's
# grasp_depth_m. The policy sets a shallower depth to clear another object below the grasped one;
# the executor never goes deeper than its own grasp_depth_m.
float64 grasp_depth
# Predicted Q value at the chosen cell and rotation.
float64 q_value
# True when the action came from exploration rather than the greedy argmax.
bool explored
# Stamp of the heightmap the action was chosen on.
builtin_interfaces/Time heightmap_stamp
