# Ground-truth scene of the simulated cell (frame base_link).
std_msgs/Header header
# Objects still inside the workspace; objects dropped in the bin or pushed off do not count.
uint32 objects_in_workspace
ObjectState[] objects
