"""The heights `ParkourEnv` senses: the physical and the perceived surface, and the two heightmaps.

Two height maps: the physical one (static terrain + each robot's late obstacle at once), used for the
critic heightmap, base height and terminations; and the perceived one, a separate copy of the grid on
which a late obstacle appears only `late_obstacle.perception_lag_s` after it was dropped.

A mixin rather than a helper object: the maps are sampled at the env's live `base_pos`/`base_yaw`
every step and tests and tools read `physical_grid`, `perceived_grid` and the scanners on the env.
It reads `cfg`, `terrain`, `device`, `obstacles`, `obstacle_lag_steps`, `base_pos`, `base_yaw`, `feet_sole_pos`;
`_init_heightmaps` sets `physical_grid`, `perceived_grid`, `actor_scanner`, `critic_scanner`,
`_actor_in_critic`, `_actor_block` and `_perceived_is_physical`; `_init_edge_band` sets `edge_band` (the
static terrain's edge cells for the `feet_edge` reward, or None when that term is not weighted).
"""
from __future__ import annotations

import torch

from envs.sensors.heightmap import HeightScanner
from envs.terrain.edges import edge_grid


class HeightmapsMixin:
    """Physical/perceived surface heights and the actor's and critic's base-relative heightmaps."""

    def _init_heightmaps(self) -> None:
        dev, cfg = self.device, self.cfg
        self.physical_grid = self.terrain.height_grid.to(dev)
        self.perceived_grid = self.physical_grid.copy()  # kept separate: perception may lag or differ
        self.actor_scanner = HeightScanner.from_cfg(cfg.heightmap.actor, dev)
        self.critic_scanner = HeightScanner.from_cfg(cfg.heightmap.critic, dev)
        self._actor_in_critic = self._subset_index()
        self._actor_block = self._subset_block(self._actor_in_critic)
        self._perceived_is_physical = True  # until set_perceived_grid replaces the perceived copy

    def _init_edge_band(self, needed: bool) -> None:
        rewards = self.cfg.rewards
        self.edge_band = edge_grid(self.physical_grid, rewards.edge_min_step, rewards.edge_width) if needed else None

    def _feet_sole_on_edge(self) -> torch.Tensor | None:
        """(N, 2, K) bool: sole point k of foot f lies over an edge cell; None without an edge band."""
        if self.edge_band is None:
            return None
        return self.edge_band.sample(self.feet_sole_pos[..., :2]) > 0.5

    def _physical_heights(self, points: torch.Tensor) -> torch.Tensor:
        """World surface heights at (N, K, 2): the static terrain plus each robot's late obstacle at once."""
        return self.obstacles.apply(self.physical_grid.sample(points), points, self.obstacles.active)

    def _perceived_heights(self, points: torch.Tensor) -> torch.Tensor:
        """What the robot's map believes: the perceived grid plus obstacles older than the lag."""
        return self.obstacles.apply(self.perceived_grid.sample(points), points,
                                    self.obstacles.visible(self.obstacle_lag_steps))

    def _heightmaps(self) -> tuple[torch.Tensor | None, torch.Tensor]:
        """(actor's perceived map before perception noise or None, critic's physical map), base-relative.

        The actor's pattern is a subset of the critic's (same spacing, inside its range), so while the
        perceived grid still equals the physical one the static terrain is sampled once, at the critic's
        points, and the actor's cells are picked from it; the obstacle overlays stay separate. The
        (N, K, 2) world points are built only while some robot's late obstacle needs them.
        """
        pos, yaw = self.base_pos, self.base_yaw
        z = pos[:, 2:3]
        static = self.critic_scanner.surface(self.physical_grid, pos, yaw)  # a new tensor: edited in place below
        active = self.obstacles.active
        critic_pts = self.critic_scanner.world_points(pos, yaw) if bool(active.any()) else None
        critic = static if critic_pts is None else self.obstacles.apply(static, critic_pts, active)
        actor = None
        if self.cfg.heightmap_enabled:
            visible = self.obstacles.visible(self.obstacle_lag_steps)
            shown = bool(visible.any())
            if self._actor_in_critic is not None and self._perceived_is_physical:
                idx = self._actor_in_critic
                actor = self._pick_actor_cells(static)
                if shown:
                    pts = critic_pts if critic_pts is not None else self.critic_scanner.world_points(pos, yaw)
                    actor = self.obstacles.apply(actor, pts.index_select(1, idx), visible)
            else:
                actor = self.actor_scanner.surface(self.perceived_grid, pos, yaw)
                if shown:
                    actor = self.obstacles.apply(actor, self.actor_scanner.world_points(pos, yaw), visible)
            actor = actor.sub_(z)
        return actor, critic.sub_(z)

    def set_perceived_grid(self, grid) -> None:
        """Replace the perceived map (e.g. a stale or edited copy): the actor then reads `grid`, the
        critic, base height and terminations keep reading the physical terrain."""
        if tuple(grid.shape) != tuple(self.physical_grid.shape):
            raise ValueError(f"perceived grid shape {grid.shape} differs from the terrain's {self.physical_grid.shape}")
        self.perceived_grid = grid.to(self.device)
        self._perceived_is_physical = False

    def _subset_index(self) -> torch.Tensor | None:
        """Index of each actor sample point among the critic's (None when the actor's is not a subset)."""
        a = self.actor_scanner.local_points
        c = self.critic_scanner.local_points
        d = torch.cdist(a.double(), c.double())
        best = d.min(dim=1)
        return best.indices if bool((best.values < 1e-6).all()) else None

    def _subset_block(self, idx: torch.Tensor | None) -> tuple[slice, slice] | None:
        """(rows, cols) of the critic's (nx, ny) grid that hold the actor's cells in order, when they form
        one rectangular block (as for the default patterns); None otherwise."""
        if idx is None:
            return None
        a, c = self.actor_scanner, self.critic_scanner
        x0, y0 = divmod(int(idx[0]), c.ny)
        block = (torch.arange(x0, x0 + a.nx)[:, None] * c.ny + torch.arange(y0, y0 + a.ny)).reshape(-1)
        if x0 + a.nx > c.nx or y0 + a.ny > c.ny or not torch.equal(block.to(idx.device), idx):
            return None
        return slice(x0, x0 + a.nx), slice(y0, y0 + a.ny)

    def _pick_actor_cells(self, critic_values: torch.Tensor) -> torch.Tensor:
        """The actor's cells (N, Ka) out of values at the critic's points (N, Kc): a block copy when the
        actor's pattern is a rectangle of the critic's, a gather otherwise."""
        if self._actor_block is None:
            return critic_values.index_select(1, self._actor_in_critic)
        rows, cols = self._actor_block
        c = self.critic_scanner
        return critic_values.view(-1, c.nx, c.ny)[:, rows, cols].reshape(critic_values.shape[0], -1)
