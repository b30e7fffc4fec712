"""Late obstacles: each robot's `dynamic_obstacle` mocap box, dropped in front of it mid-episode.

`ObstacleOverlay` is the per-robot bookkeeping (where each box is, how long ago it was placed) and
overlays the boxes onto sampled terrain heights; `LateObstacleMixin` gives `ParkourEnv` its
`drop_obstacle` (moves the mocap box, resizes it per simulation, records it in the overlay).

A mixin rather than a helper object: the box lives in the env's backend arrays and its pose comes
from the env's state (`base_pos`, `base_yaw`), so the method reads them from `self` as before.
It reads `cfg`, `scene`, `backend`, `physical_grid`, `base_pos`, `base_yaw`, `num_envs`, `device`,
`_t_mocap_pos`, `_t_mocap_quat`, `_sim_device`; `_init_late_obstacles` sets `obstacles`,
`obstacle_lag_steps` and `_obstacle_half`.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from envs.parkour_resets import ids_tensor
from envs.parkour_state import yaw_quat


class ObstacleOverlay:
    """One late obstacle per robot (a yawed box), overlaid onto sampled terrain heights.

    The shared HeightGrid is never edited: each robot's box is tested against that robot's sample
    points (a footprint test in the box frame) and raises the heights it covers to the box top. The
    physical sensing sees a box as soon as it is placed; the perceived map only `lag_steps` later.
    """

    def __init__(self, num_envs: int, device):
        self.device = torch.device(device)
        self.active = torch.zeros(num_envs, dtype=torch.bool, device=self.device)
        self.center = torch.zeros(num_envs, 3, device=self.device)
        self.half = torch.zeros(num_envs, 3, device=self.device)
        self.yaw = torch.zeros(num_envs, device=self.device)
        self.age = torch.zeros(num_envs, dtype=torch.long, device=self.device)  # policy steps since placed

    def place(self, ids: torch.Tensor, center: torch.Tensor, half: torch.Tensor, yaw: torch.Tensor) -> None:
        self.active[ids] = True
        self.center[ids] = center
        self.half[ids] = half
        self.yaw[ids] = yaw
        self.age[ids] = 0

    def clear(self, ids: torch.Tensor) -> None:
        self.active[ids] = False
        self.age[ids] = 0

    def tick(self) -> None:
        self.age += self.active.long()

    def visible(self, lag_steps: int) -> torch.Tensor:
        """(N,) bool: placed at least `lag_steps` policy steps ago."""
        return self.active & (self.age >= lag_steps)

    def apply(self, heights: torch.Tensor, points: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """World surface heights (N, K) at `points` (N, K, 2), raised where a `mask`ed robot's box covers them."""
        if not bool(mask.any()):
            return heights
        d = points - self.center[:, None, :2]
        c, s = torch.cos(self.yaw)[:, None], torch.sin(self.yaw)[:, None]
        lx = c * d[..., 0] + s * d[..., 1]
        ly = -s * d[..., 0] + c * d[..., 1]
        inside = (lx.abs() <= self.half[:, None, 0]) & (ly.abs() <= self.half[:, None, 1]) & mask[:, None]
        top = (self.center[:, 2] + self.half[:, 2])[:, None]
        return torch.where(inside, torch.maximum(heights, top), heights)


class LateObstacleMixin:
    """`drop_obstacle` and the per-simulation box size of `ParkourEnv`."""

    def _init_late_obstacles(self) -> None:
        """The overlay, each simulation's current box half sizes, and the perception lag in policy steps."""
        self.obstacles = ObstacleOverlay(self.num_envs, self.device)
        self._obstacle_half = np.tile(self.scene.obstacle_half_size, (self.num_envs, 1))  # per-sim box half sizes
        self.obstacle_lag_steps = int(math.ceil(self.cfg.late_obstacle.perception_lag_s / self.dt - 1e-9))

    def drop_obstacle(self, env_ids, distance_ahead: float | None = None, size=None) -> None:
        """Place each robot's `dynamic_obstacle` box `distance_ahead` m in front of it, facing it.

        The physics and the physical heights have it at once; the perceived map only after
        `late_obstacle.perception_lag_s`. `size` (3,) full extents in m overrides the scene's box size.
        """
        ids = ids_tensor(env_ids, self.num_envs, self.device)
        if ids.numel() == 0:
            return
        dist = self.cfg.late_obstacle.default_distance_ahead if distance_ahead is None else float(distance_ahead)
        if size is None:
            half = np.asarray(self.scene.obstacle_half_size, dtype=np.float64)
        else:
            size = np.asarray(size, dtype=np.float64).reshape(-1)
            if size.shape != (3,) or (size <= 0).any():
                raise ValueError(f"obstacle size must be 3 positive full extents (m), got {size.tolist()}")
            half = size / 2
        ids_np = ids.cpu().numpy()
        resize = ids_np[~np.isclose(self._obstacle_half[ids_np], half).all(axis=1)]
        if resize.size:  # a sim whose box has another size (from an earlier drop) gets this one
            self._set_obstacle_size(resize, half)
            self._obstacle_half[resize] = half
        yaw = self.base_yaw[ids]
        n = len(ids)
        center_xy = self.base_pos[ids, :2] + dist * torch.stack([torch.cos(yaw), torch.sin(yaw)], dim=1)
        ground = self.physical_grid.sample(center_xy)
        half_t = torch.tensor(half, dtype=torch.float32, device=self.device).expand(n, 3)
        center = torch.cat([center_xy, (ground + half_t[:, 2])[:, None]], dim=1)
        mocap = self.scene.obstacle_mocap_id
        sim_ids = ids.to(self._sim_device)
        self._t_mocap_pos[sim_ids, mocap] = center.to(self._sim_device, self._t_mocap_pos.dtype)
        quat = torch.from_numpy(yaw_quat(yaw.cpu().double().numpy()))
        self._t_mocap_quat[sim_ids, mocap] = quat.to(self._sim_device, self._t_mocap_quat.dtype)
        self.obstacles.place(ids, center, half_t, yaw)

    def _set_obstacle_size(self, ids: np.ndarray, half: np.ndarray) -> None:
        """Give simulations `ids` a box of half sizes `half`: size, bounding radius, AABB (collision reads all 3)."""
        g = self.scene.obstacle_geom_id
        size = np.array(self.backend.model_field("geom_size")[ids])
        size[:, g] = half
        self.backend.set_model_field("geom_size", size, ids)
        rbound = np.array(self.backend.model_field("geom_rbound")[ids])
        rbound[:, g] = np.linalg.norm(half)
        self.backend.set_model_field("geom_rbound", rbound, ids)
        aabb = np.array(self.backend.model_field("geom_aabb")[ids])
        aabb[:, g, 3:] = half
        self.backend.set_model_field("geom_aabb", aabb, ids)
