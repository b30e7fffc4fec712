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
        self._local_device: torch.device | None = None  # device of the cached local x/y columns
        self._work_key: tuple | None = None  # (N, dtypes, device) of the reused buffers of `surface`
        self._work: tuple = ()

    @classmethod
    def from_cfg(cls, cfg: ScanPatternCfg, device: torch.device | str = "cpu") -> "HeightScanner":
        return cls(tuple(cfg.forward_range), tuple(cfg.lateral_range), cfg.spacing, device)

    @property
    def num_points(self) -> int:
        return self.nx * self.ny

    def world_points(self, base_pos: torch.Tensor, base_yaw: torch.Tensor) -> torch.Tensor:
        """World xy of every sample point, (N, K, 2): rotate by yaw, translate to the base xy."""
        cos, sin = torch.cos(base_yaw)[:, None], torch.sin(base_yaw)[:, None]
        px, py = self._local_xy(base_pos.device)
        wx = base_pos[:, 0:1] + cos * px - sin * py
        wy = base_pos[:, 1:2] + sin * px + cos * py
        return torch.stack([wx, wy], dim=-1)

    def surface(self, grid: HeightGrid, base_pos: torch.Tensor, base_yaw: torch.Tensor) -> torch.Tensor:
        """World surface heights of `grid` at every sample point, (N, nx * ny), a new tensor.

        Equal, bit for bit, to `grid.sample(self.world_points(base_pos, base_yaw))`: the same float
        operations in the same order, but fused in place in reused buffers, without the (N, K, 2) point
        tensor and with a flat gather instead of 2-D indexing (the per-step heightmap cost)."""
        self._check_pose(base_pos, base_yaw)
        cos, sin = torch.cos(base_yaw)[:, None], torch.sin(base_yaw)[:, None]
        px, py = self._local_xy(base_pos.device)
        fx, fy, index = self._workspace(base_pos, cos, px, grid.index_dtype)
        n = base_pos.shape[0]
        # world x = (base x + cos * px) - sin * py and world y = (base y + sin * px) + cos * py; on the
        # pattern's grid px depends on the row only and py on the column only, so the products are
        # formed per row (N, nx) and per column (N, ny) and combined in one broadcast pass per axis
        xs, ys = self._axes
        rows_x = torch.mul(cos, xs).add_(base_pos[:, 0:1])[:, :, None]
        rows_y = torch.mul(sin, xs).add_(base_pos[:, 1:2])[:, :, None]
        torch.sub(rows_x, torch.mul(sin, ys)[:, None, :], out=fx.view(n, self.nx, self.ny))
        torch.add(rows_y, torch.mul(cos, ys)[:, None, :], out=fy.view(n, self.nx, self.ny))
        grid.cell_coord_(fx, 0)
        grid.cell_coord_(fy, 1)
        # finite poses give finite points: the per-point NaN guard is then not needed
        finite = bool(torch.isfinite(base_pos[:, :2]).all()) and bool(torch.isfinite(base_yaw).all())
        return grid.take(grid.flat_index_(fx, fy, out=index, finite=finite))

    def scan(self, grid: HeightGrid, base_pos: torch.Tensor, base_yaw: torch.Tensor,
             return_points: bool = False):
        """Terrain height minus base z at every point, (N, nx * ny); with `return_points`, also (N, K, 2)."""
        heights = self.surface(grid, base_pos, base_yaw) - base_pos[:, 2:3]
        return (heights, self.world_points(base_pos, base_yaw)) if return_points else heights

    @staticmethod
    def _check_pose(base_pos: torch.Tensor, base_yaw: torch.Tensor) -> None:
        if base_pos.ndim != 2 or base_pos.shape[1] != 3 or base_yaw.shape != base_pos.shape[:1]:
            raise ValueError(
                f"base_pos must be (N, 3) and base_yaw (N,), got {tuple(base_pos.shape)} and {tuple(base_yaw.shape)}"
            )

    def _local_xy(self, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        """The pattern's local x and y (K,) on `device`, moved there once, with its axes (nx,), (ny,)."""
        if self._local_device != device:
            self._px = self.local_points[:, 0].to(device).contiguous()
            self._py = self.local_points[:, 1].to(device).contiguous()
            grid_x, grid_y = self._px.view(self.nx, self.ny), self._py.view(self.nx, self.ny)
            self._axes = (grid_x[:, 0].contiguous(), grid_y[0].contiguous())
            if not (torch.equal(grid_x, self._axes[0][:, None].expand_as(grid_x))
                    and torch.equal(grid_y, self._axes[1].expand_as(grid_y))):
                raise ValueError("local_points must be the x-major grid of the pattern's forward and lateral axes")
            self._local_device = device
        return self._px, self._py

    def _workspace(self, base_pos: torch.Tensor, cos: torch.Tensor, px: torch.Tensor, index_dtype: torch.dtype):
        """Reused (N, K) buffers (x, y, cell index), reallocated only when N, dtypes or device change."""
        dtype = torch.promote_types(torch.result_type(cos, px), base_pos.dtype)
        key = (base_pos.shape[0], dtype, index_dtype, base_pos.device)
        if self._work_key != key:
            shape = (base_pos.shape[0], self.num_points)
            floats = [torch.empty(shape, dtype=dtype, device=base_pos.device) for _ in range(2)]
            self._work = (*floats, torch.empty(shape, dtype=index_dtype, device=base_pos.device))
            self._work_key = key
        return self._work


def yaw_from_quat(quat: torch.Tensor) -> torch.Tensor:
    """Heading angle (N,) of MuJoCo (w, x, y, z) quaternions (N, 4), in [-pi, pi]."""
    w, x, y, z = quat.unbind(-1)
    return torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


