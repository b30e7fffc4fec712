"""Robot-centric, yaw-aligned heightmap sampled from a HeightGrid.

Sample points form a grid in the robot's yaw frame (heading = +forward, left = +lateral); the frame
follows the base's yaw only, so the map stays level when the base pitches or rolls. Flattened order is
x (forward) major: point index = ix * ny + iy, with ix counting forward_range from its low end and iy
counting lateral_range from its low (right) end. Values are terrain height minus base height, so the
floor under a standing robot reads about -base_height and a hurdle reads higher (less negative).
"""
from __future__ import annotations


import torch

from envs.sensors.config import ScanPatternCfg
from envs.terrain.height_grid import HeightGrid


def _axis(lo: float, hi: float, spacing: float, name: str) -> torch.Tensor:
    steps = (hi - lo) / spacing
    if hi < lo or abs(steps - round(steps)) > 1e-6:
        raise ValueError(f"{name} {(lo, hi)} must be increasing and a whole number of spacings ({spacing} m)")
    return lo + spacing * torch.arange(int(round(steps)) + 1, dtype=torch.float32)


class HeightScanner:
    """Maps base poses (N) to heights at the pattern's points, (N, nx * ny)."""

    def __init__(self, forward_range: tuple[float, float], lateral_range: tuple[float, float], spacing: float,
                 device: torch.device | str = "cpu"):
        if not spacing > 0.0:
            raise ValueError(f"spacing must be > 0, got {spacing}")
        xs = _axis(*forward_range, spacing, "forward_range")
        ys = _axis(*lateral_range, spacing, "lateral_range")
        self.nx, self.ny = len(xs), len(ys)
        gx, gy = torch.meshgrid(xs, ys, indexing="ij")  # ij: x major, so flatten gives ix * ny + iy
        self.local_points = torch.stack([gx.reshape(-1), gy.reshape(-1)], dim=-1).to(device)  # (K, 2)

    @classmethod
    def from_cfg(cls, cfg: ScanPatternCfg, device: torch.device | str = "cpu") -> "HeightScanner":
        return cls(tuple(cfg.forward_range), tuple(cfg.lateral_range), cfg.spacing, device)

    @property
    def num_points(self) -> int:
        return self.nx * self.ny

    def world_points(self, base_pos: torch.Tensor, base_yaw: torch.Tensor) -> torch.Tensor:
        """World xy of every sample point, (N, K, 2): rotate by yaw, translate to the base xy."""
        cos, sin = torch.cos(base_yaw)[:, None], torch.sin(base_yaw)[:, None]
        px, py = self.local_points[:, 0].to(base_pos.device), self.local_points[:, 1].to(base_pos.device)
        wx = base_pos[:, 0:1] + cos * px - sin * py
        wy = base_pos[:, 1:2] + sin * px + cos * py
        return torch.stack([wx, wy], dim=-1)

    def scan(self, grid: HeightGrid, base_pos: torch.Tensor, base_yaw: torch.Tensor,
             return_points: bool = False):
        """Terrain height minus base z at every point, (N, nx * ny); with `return_points`, also (N, K, 2)."""
        if base_pos.ndim != 2 or base_pos.shape[1] != 3 or base_yaw.shape != base_pos.shape[:1]:
            raise ValueError(
                f"base_pos must be (N, 3) and base_yaw (N,), got {tuple(base_pos.shape)} and {tuple(base_yaw.shape)}"
            )
        points = self.world_points(base_pos, base_yaw)
        heights = grid.sample(points) - base_pos[:, 2:3]
        return (heights, points) if return_points else heights


def yaw_from_quat(quat: torch.Tensor) -> torch.Tensor:
    """Heading angle (N,) of MuJoCo (w, x, y, z) quaternions (N, 4), in [-pi, pi]."""
    w, x, y, z = quat.unbind(-1)
    return torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


