"""Batched rotation of the heightmap and of the Q maps (all rotations in one grid_sample).

Convention (the one used everywhere in this package): rotation ``i`` has angle
``theta_i = i * 2 pi / n`` rad about base_link +z. The rotated image shown to the network at
rotation i is the heightmap turned by ``-theta_i``, so that base_link direction
``(cos theta_i, sin theta_i)`` lies along the rotated image's +column axis: the network always
sees the jaws' closing direction (grasp) or the push direction (push) as image +column.

The heightmap's (col, row) are base (x, y) up to scale and offset (row <-> y, col <-> x), and
``affine_grid``'s normalised (x, y) are (col, row), so a rotation matrix written in (x, y) acts
on the grid with no sign flip; the image merely *displays* mirrored (rows grow downwards).
"""
from __future__ import annotations

import math
from typing import Sequence

import torch
import torch.nn.functional as F


def rotation_angles(num_rotations: int) -> list[float]:
    """``theta_i = i * 2 pi / num_rotations`` rad, i = 0..num_rotations-1."""
    return [i * 2.0 * math.pi / num_rotations for i in range(num_rotations)]


def padded_size(size_px: int, multiple: int = 32) -> int:
    """Side of the square that holds a ``size_px`` square at any rotation (its diagonal), rounded
    up to ``multiple`` (as the original: 224 -> 320, 448 -> 640)."""
    return int(math.ceil(size_px * math.sqrt(2.0) / multiple) * multiple)


def _rotation_matrices(angles_rad: Sequence[float], device, dtype) -> torch.Tensor:
    theta = torch.tensor(list(angles_rad), dtype=dtype, device=device)
    c, s = torch.cos(theta), torch.sin(theta)
    zero = torch.zeros_like(c)
    # [[c, -s, 0], [s, c, 0]]: output grid point p samples the input at Rot(theta) p.
    return torch.stack([torch.stack([c, -s, zero], -1), torch.stack([s, c, zero], -1)], -2)


def rotate_input(image: torch.Tensor, angles_rad: Sequence[float], out_size: int | None = None,
                 mode: str = "bilinear") -> torch.Tensor:
    """One padded square image ``[1, C, S, S]`` -> ``[R, C, out, out]``, rotation r turned by
    ``-angles_rad[r]`` (base direction at ``+angle`` becomes image +column). ``out_size`` below
    S resamples at the same time (cheap early downsampling)."""
    if image.dim() != 4 or image.shape[0] != 1 or image.shape[2] != image.shape[3]:
        raise ValueError(f"rotate_input wants one square image [1, C, S, S], got {tuple(image.shape)}")
    size = out_size or image.shape[-1]
    mats = _rotation_matrices(angles_rad, image.device, image.dtype)
    grid = F.affine_grid(mats, [len(angles_rad), image.shape[1], size, size], align_corners=False)
    return F.grid_sample(image.expand(len(angles_rad), -1, -1, -1), grid, mode=mode,
                         padding_mode="zeros", align_corners=False)


def unrotate_maps(maps: torch.Tensor, angles_rad: Sequence[float]) -> torch.Tensor:
    """Inverse of :func:`rotate_input` for ``[R, C, s, s]`` maps predicted in the rotated frames:
    rotation r is turned back by ``+angles_rad[r]`` so every map is aligned with the heightmap."""
    if maps.dim() != 4 or maps.shape[0] != len(angles_rad):
        raise ValueError(f"unrotate_maps wants [R, C, s, s] with R = {len(angles_rad)}, got {tuple(maps.shape)}")
    mats = _rotation_matrices([-a for a in angles_rad], maps.device, maps.dtype)
    grid = F.affine_grid(mats, list(maps.shape), align_corners=False)
    return F.grid_sample(maps, grid, mode="bilinear", padding_mode="border", align_corners=False)
