"""Push and grasp Q-networks over the 4-channel heightmap (RGB + height).

Both configurations share one pipeline (as the original VPG): pad the heightmap to its diagonal,
rotate it to all requested rotations in one batched ``grid_sample``, run the per-primitive FCNs on
the whole batch, rotate the Q maps back, upsample bilinearly to full resolution and crop, so map
``[r, i, j]`` is the Q value of acting at heightmap cell (i, j) with rotation r.

- ``fast`` (default): two independent small FCNs (push, grasp) run as one grouped convolution
  stack (``groups = number of primitives``: no weights are shared, yet one batch runs both).
  The padded 320x320 input is resampled to 160x160 while rotating, two stride-2 convolutions
  bring it to 40x40 (8 mm cells), two 3x3 blocks (one dilated) give a 12 cm receptive field.
- ``densenet`` (the paper's): per primitive a DenseNet-121 colour trunk and depth trunk at the
  original 2x-zoomed, 640x640 padded input, concatenated (2048 channels), BN-ReLU-1x1(64)-BN-
  ReLU-1x1(1), output stride 32, upsampled x16 to 320 and cropped.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from torch import nn
import torch.nn.functional as F

from .config import PolicyConfig
from .densenet import FEATURE_CHANNELS, densenet121_features
from .rotation import padded_size, rotate_input, rotation_angles, unrotate_maps

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
# The original's depth normalisation: (height_m - 0.01) / 0.03.
HEIGHT_MEAN_M = 0.01
HEIGHT_STD_M = 0.03


def heightmap_tensor(color_hm: np.ndarray, height_hm: np.ndarray, device: torch.device) -> torch.Tensor:
    """HxWx3 uint8 RGB + HxW float metres -> ``[1, 4, H, W]`` float32 (raw: colour 0..1, height m)."""
    if color_hm.ndim != 3 or color_hm.shape[2] != 3 or height_hm.shape != color_hm.shape[:2]:
        raise ValueError(f"need an HxWx3 colour and an HxW height heightmap, got {color_hm.shape} and "
                         f"{height_hm.shape}")
    color = torch.from_numpy(np.ascontiguousarray(color_hm)).to(device).permute(2, 0, 1).float() / 255.0
    height = torch.from_numpy(np.nan_to_num(np.asarray(height_hm, dtype=np.float32))).to(device)[None]
    return torch.cat([color, height], 0)[None]


def _normalise(x: torch.Tensor) -> torch.Tensor:
    mean = x.new_tensor([*IMAGENET_MEAN, HEIGHT_MEAN_M]).view(1, 4, 1, 1)
    std = x.new_tensor([*IMAGENET_STD, HEIGHT_STD_M]).view(1, 4, 1, 1)
    return (x - mean) / std


class FastTrunks(nn.Module):
    """``groups`` independent FCNs: ``[R, 4, 160, 160]`` -> ``[R, groups, 40, 40]`` Q maps."""

    def __init__(self, groups: int, width: int = 16):
        super().__init__()
        g = groups
        self.body = nn.Sequential(
            nn.Conv2d(4, g * width, 3, stride=2, padding=1), nn.ReLU(inplace=True),
            nn.Conv2d(g * width, g * 2 * width, 3, stride=2, padding=1, groups=g), nn.ReLU(inplace=True),
            nn.Conv2d(g * 2 * width, g * 2 * width, 3, padding=1, groups=g), nn.ReLU(inplace=True),
            nn.Conv2d(g * 2 * width, g * 2 * width, 3, padding=2, dilation=2, groups=g), nn.ReLU(inplace=True),
            nn.Conv2d(g * 2 * width, g, 1, groups=g),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.body(x)


class DenseNetHead(nn.Module):
    """One primitive of the paper's net: colour + depth DenseNet-121 trunks and the 1x1 head."""

    def __init__(self):
        super().__init__()
        self.color_trunk = densenet121_features()
        self.depth_trunk = densenet121_features()
        self.head = nn.Sequential(
            nn.BatchNorm2d(2 * FEATURE_CHANNELS), nn.ReLU(inplace=True),
            nn.Conv2d(2 * FEATURE_CHANNELS, 64, 1, bias=False), nn.BatchNorm2d(64), nn.ReLU(inplace=True),
            nn.Conv2d(64, 1, 1, bias=False))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        depth = x[:, 3:4].expand(-1, 3, -1, -1)
        feat = torch.cat([self.color_trunk(x[:, :3]), self.depth_trunk(depth)], 1)
        return self.head(feat)


class QNetwork(nn.Module):
    """Both primitives' rotated Q maps for one heightmap (see the module docstring)."""

    def __init__(self, config: PolicyConfig, heightmap_size_px: int = 224):
        super().__init__()
        self.network = config.network
        self.primitives = config.primitives
        self.num_rotations = config.num_rotations
        self.size = heightmap_size_px
        self.angles = rotation_angles(config.num_rotations)
        if config.network == "fast":
            self.zoom = 1
            # channels_last lets oneDNN pick faster conv kernels: trunks 66 -> 43 ms at load 4.
            self.trunks = FastTrunks(len(self.primitives)).to(memory_format=torch.channels_last)
            self.rotated_size = padded_size(self.size) // 2
        else:
            # The original doubles the 224 heightmap to 448 and pads it to 640.
            self.zoom = 2
            self.heads = nn.ModuleDict({str(p): DenseNetHead() for p in self.primitives})
            self.rotated_size = padded_size(self.size * 2)
        self.padded = padded_size(self.size * self.zoom)

    def forward(self, x: torch.Tensor, rotations: Sequence[int] | None = None) -> dict[int, torch.Tensor]:
        """``[1, 4, H, W]`` raw heightmap (colour 0..1, height m) -> {primitive: ``[R, H, W]``} Q maps
        for ``rotations`` (default all, in index order)."""
        if x.shape[-2:] != (self.size, self.size):
            raise ValueError(f"network built for {self.size}x{self.size} heightmaps, got {tuple(x.shape[-2:])}")
        rotations = list(range(self.num_rotations)) if rotations is None else list(rotations)
        angles = [self.angles[r] for r in rotations]
        if self.zoom != 1:
            x = F.interpolate(x, scale_factor=self.zoom, mode="nearest")
        pad = (self.padded - x.shape[-1]) // 2
        x = _normalise(F.pad(x, (pad, pad, pad, pad)))
        rotated = rotate_input(x, angles, out_size=self.rotated_size)
        if self.network == "fast":
            maps = self.trunks(rotated.contiguous(memory_format=torch.channels_last))
        else:
            maps = torch.cat([self.heads[str(p)](rotated) for p in self.primitives], 1)
        maps = unrotate_maps(maps, angles)
        out_padded = self.padded // self.zoom
        maps = F.interpolate(maps, size=(out_padded, out_padded), mode="bilinear", align_corners=False)
        crop = (out_padded - self.size) // 2
        maps = maps[:, :, crop:crop + self.size, crop:crop + self.size]
        return {p: maps[:, k] for k, p in enumerate(self.primitives)}


def build_network(config: PolicyConfig, heightmap_size_px: int = 224) -> QNetwork:
    torch.manual_seed(config.seed)
    return QNetwork(config, heightmap_size_px)


__all__ = ["QNetwork", "build_network", "heightmap_tensor"]
