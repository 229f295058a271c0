"""RGB-D to heightmap perception for VPG (pure library + heightmap_node)."""
