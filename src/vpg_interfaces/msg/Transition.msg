# Outcome of one executed primitive, for online and offline Q-learning.
std_msgs/Header header

# The executed action.
Action action
# 1.0 for a successful grasp, 0.5 for a push that changed the scene, else 0.0.
float64 reward
# Gripper not fully closed after lifting.
bool grasp_success
# More than the change threshold of heightmap cells moved (1 cm < |dz| < 30 cm), or a grasp succeeded.
bool change_detected
# Finger opening after the grasp lift, metres (0 for pushes).
float64 gripper_width
# Stamps of the heightmaps before and after the action.
builtin_interfaces/Time heightmap_before_stamp
builtin_interfaces/Time heightmap_after_stamp
# Largest filtered contact force at the flange (|F| of /force_torque_sensor_broadcaster/wrench)
# during the primitive, newtons; 0 where no wrench came.
float64 max_force
# A guarded motion stopped on contact (grasp descent: a finger landed on something; push: the
# force limit was reached); what the executor did then is in docs/design.md.
bool contact_stop
