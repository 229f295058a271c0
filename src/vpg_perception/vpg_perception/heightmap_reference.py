"""A straightforward port of the original VPG ``utils.get_pointcloud`` / ``utils.get_heightmap``
(Zeng et al. 2018, github.com/andyzeng/visual-pushing-grasping): sort all points by height and
write them into the grid in ascending order with fancy indexing, so the highest point of each cell
is written last. It is the yardstick for ``heightmap.compute_heightmap`` (tests and ``vpg bench
perception``), not for production use.

Three deliberate deviations, so that results are well defined:
- pixels with no depth return (0, NaN, inf, negative) are dropped; the original projects them
  to the camera centre and relies on the camera sitting above ``z_max``;
- the height sort is stable (the original's quicksort leaves equal-height points in arbitrary
  order, so the colour of a flat cell was unspecified): ties go to the later pixel;
- unseen cells are tracked explicitly; the original marks cells whose height equals ``-z_min``
  as unseen, which also blanks real points lying exactly at z = 0.
"""
from __future__ import annotations

import numpy as np


def get_pointcloud(color_img: np.ndarray, depth_img: np.ndarray, camera_intrinsics: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame points (N x 3, metres) and their colours (N x 3) for an HxW depth image."""
    im_h, im_w = depth_img.shape
    pix_x, pix_y = np.meshgrid(np.linspace(0, im_w - 1, im_w), np.linspace(0, im_h - 1, im_h))
    cam_pts_x = np.multiply(pix_x - camera_intrinsics[0][2], depth_img / camera_intrinsics[0][0])
    cam_pts_y = np.multiply(pix_y - camera_intrinsics[1][2], depth_img / camera_intrinsics[1][1])
    cam_pts_z = depth_img.copy()
    cam_pts_x.shape = (im_h * im_w, 1)
    cam_pts_y.shape = (im_h * im_w, 1)
    cam_pts_z.shape = (im_h * im_w, 1)
    rgb_pts_r = color_img[:, :, 0]
    rgb_pts_g = color_img[:, :, 1]
    rgb_pts_b = color_img[:, :, 2]
    rgb_pts_r.shape = (im_h * im_w, 1)
    rgb_pts_g.shape = (im_h * im_w, 1)
    rgb_pts_b.shape = (im_h * im_w, 1)
    cam_pts = np.concatenate((cam_pts_x, cam_pts_y, cam_pts_z), axis=1)
    rgb_pts = np.concatenate((rgb_pts_r, rgb_pts_g, rgb_pts_b), axis=1)
    return cam_pts, rgb_pts


def get_heightmap(color_img: np.ndarray, depth_img: np.ndarray, cam_intrinsics: np.ndarray,
                  cam_pose: np.ndarray, workspace_limits: np.ndarray, heightmap_resolution: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(color_heightmap rows x cols x 3 uint8, depth_heightmap rows x cols float32 metres above z_min)."""
    color_img = np.array(color_img, copy=True)
    depth_img = np.asarray(depth_img, dtype=np.float64)
    cam_intrinsics = np.asarray(cam_intrinsics, dtype=np.float64)
    cam_pose = np.asarray(cam_pose, dtype=np.float64)
    workspace_limits = np.asarray(workspace_limits, dtype=np.float64)
    heightmap_size = np.round(((workspace_limits[1][1] - workspace_limits[1][0]) / heightmap_resolution,
                               (workspace_limits[0][1] - workspace_limits[0][0]) / heightmap_resolution)).astype(int)

    surface_pts, color_pts = get_pointcloud(color_img, depth_img, cam_intrinsics)
    has_return = (depth_img.reshape(-1) > 0) & np.isfinite(depth_img.reshape(-1))
    surface_pts, color_pts = surface_pts[has_return], color_pts[has_return]
    surface_pts = np.transpose(np.dot(cam_pose[0:3, 0:3], np.transpose(surface_pts))
                               + np.tile(cam_pose[0:3, 3:], (1, surface_pts.shape[0])))

    sort_z_ind = np.argsort(surface_pts[:, 2], kind="stable")
    surface_pts = surface_pts[sort_z_ind]
    color_pts = color_pts[sort_z_ind]

    heightmap_valid_ind = np.logical_and(np.logical_and(np.logical_and(np.logical_and(
        surface_pts[:, 0] >= workspace_limits[0][0], surface_pts[:, 0] < workspace_limits[0][1]),
        surface_pts[:, 1] >= workspace_limits[1][0]), surface_pts[:, 1] < workspace_limits[1][1]),
        surface_pts[:, 2] < workspace_limits[2][1])
    surface_pts = surface_pts[heightmap_valid_ind]
    color_pts = color_pts[heightmap_valid_ind]

    color_heightmap_r = np.zeros((heightmap_size[0], heightmap_size[1], 1), dtype=np.uint8)
    color_heightmap_g = np.zeros((heightmap_size[0], heightmap_size[1], 1), dtype=np.uint8)
    color_heightmap_b = np.zeros((heightmap_size[0], heightmap_size[1], 1), dtype=np.uint8)
    depth_heightmap = np.zeros(heightmap_size)
    seen = np.zeros(heightmap_size, dtype=bool)
    heightmap_pix_x = np.floor((surface_pts[:, 0] - workspace_limits[0][0]) / heightmap_resolution).astype(int)
    heightmap_pix_y = np.floor((surface_pts[:, 1] - workspace_limits[1][0]) / heightmap_resolution).astype(int)
    on_grid = (heightmap_pix_x < heightmap_size[1]) & (heightmap_pix_y < heightmap_size[0])
    heightmap_pix_x, heightmap_pix_y = heightmap_pix_x[on_grid], heightmap_pix_y[on_grid]
    surface_pts, color_pts = surface_pts[on_grid], color_pts[on_grid]
    color_heightmap_r[heightmap_pix_y, heightmap_pix_x] = color_pts[:, [0]]
    color_heightmap_g[heightmap_pix_y, heightmap_pix_x] = color_pts[:, [1]]
    color_heightmap_b[heightmap_pix_y, heightmap_pix_x] = color_pts[:, [2]]
    color_heightmap = np.concatenate((color_heightmap_r, color_heightmap_g, color_heightmap_b), axis=2)
    depth_heightmap[heightmap_pix_y, heightmap_pix_x] = surface_pts[:, 2]
    seen[heightmap_pix_y, heightmap_pix_x] = True
    z_bottom = workspace_limits[2][0]
    depth_heightmap = depth_heightmap - z_bottom
    depth_heightmap[depth_heightmap < 0] = 0
    depth_heightmap[~seen] = 0
    return color_heightmap, depth_heightmap.astype(np.float32)
