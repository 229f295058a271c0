"""``vpg calibrate``: camera pose and depth scale from a checkerboard on the tool (graph or in-process)."""
