# Orthographic top-down RGB-D heightmap of the workspace (VPG state).
# header.frame_id is base_link; header.stamp is the stamp of the source camera images.
# Grid: row i covers y in [y_min + i*resolution, y_min + (i+1)*resolution),
#       column j covers x in [x_min + j*resolution, x_min + (j+1)*resolution).
std_msgs/Header header

# rgb8, rows x cols (224 x 224 for the default 0.448 m workspace at 2 mm).
sensor_msgs/Image color
# 32FC1, metres above the workspace floor (z_min); 0 where no point was seen.
sensor_msgs/Image height

# Cell size, metres per pixel (0.002 by default).
float64 resolution
# Workspace bounds in base_link, metres: x_min x_max y_min y_max z_min z_max.
float64[6] workspace
