# The executor entered a phase of a primitive (published at each phase start, and "done" or
# "failed" at the end), so a bag shows when each grasp descended or each push stroked.
std_msgs/Header header
# Action.PUSH or Action.GRASP.
uint8 primitive
# approach, open, descend, close, lift, drop, push, retreat, recover, observe (waiting for the
# heightmap after the motion), done, failed.
string phase
