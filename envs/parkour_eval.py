"""Evaluation hooks of `ParkourEnv`: fixed tiles without curriculum, episode recording, scripted placement.

Used by vbcom/evaluation/, play.py and tests: `set_eval_mode` pins every robot to one terrain level
(and optionally one terrain type), `clear_eval_mode` returns to training, `pop_episode_metrics` hands
out the recorded episodes, `place_robots` puts robots at chosen poses mid-episode, `near_feature` says
which robots have a gap, hurdle or obstacle within reach (where in a course the composite's handovers fall).

A mixin rather than a helper object: these are public methods of the env (legged_gym style) acting
on its tiles, metrics and backend. It reads `terrain`, `metrics`, `commands`, `backend`, `model`,
`robot`, `cfg`, `floor_z`, `obstacles` and sets `eval_tiles`.
"""
from __future__ import annotations

import functools

import numpy as np
import torch

from envs.parkour_resets import ids_tensor
from envs.parkour_state import yaw_quat
from envs.terrain.curriculum import nearest_row


@functools.lru_cache(maxsize=8)
def _square(reach: float, points: int, device: str) -> torch.Tensor:
    """(points^2, 2) x, y offsets of a square grid from -reach to reach: built once, not every step."""
    offsets = torch.linspace(-reach, reach, points, device=device)
    return torch.stack(torch.meshgrid(offsets, offsets, indexing="ij"), dim=-1).reshape(-1, 2)


class EvalHooksMixin:
    """`set_eval_mode`, `clear_eval_mode`, `pop_episode_metrics`, `place_robots` and `near_feature` of
    `ParkourEnv`."""

    def set_eval_mode(self, level: float = 1.0, terrain_type: str | list[str] | None = None,
                      record_episodes: bool = True) -> None:
        """Fix every robot on the row nearest `level` (TL in [0, 1]) and columns of `terrain_type` (all
        columns when None; a list gives each robot its own type, num_envs entries: several evaluation
        settings in one batch), turn the curriculum off, record per-episode metrics, reset all."""
        if not 0.0 <= float(level) <= 1.0:
            raise ValueError(f"level must be a terrain level in [0, 1], got {level}")
        row = nearest_row(self.terrain.levels, level)
        types = self.terrain.col_types
        per_env = [terrain_type] * self.num_envs if terrain_type is None or isinstance(terrain_type, str) \
            else list(terrain_type)
        if len(per_env) != self.num_envs:
            raise ValueError(f"terrain_type: {len(per_env)} types for {self.num_envs} robots; give one type, "
                             "None, or one per robot")
        env_cols_np = np.empty(self.num_envs, dtype=np.int64)
        for name in dict.fromkeys(per_env):  # each type's robots cycle through that type's columns
            cols = np.arange(len(types)) if name is None else np.array([c for c, t in enumerate(types) if t == name])
            if cols.size == 0:
                raise ValueError(f"terrain type {name!r} has no column in this terrain; "
                                 f"available types: {sorted(set(types))}")
            mine = np.array([i for i, t in enumerate(per_env) if t == name])
            env_cols_np[mine] = cols[np.arange(mine.size) % cols.size]
        env_cols = torch.tensor(env_cols_np, dtype=torch.long, device=self.device)
        env_rows = torch.full((self.num_envs,), row, dtype=torch.long, device=self.device)
        self.eval_tiles = (env_rows, env_cols)
        self.metrics.recording = record_episodes
        self.metrics.pop()
        self.reset()

    def clear_eval_mode(self) -> None:
        """Back to training: curriculum as configured, no episode recording."""
        self.eval_tiles = None
        self.metrics.recording = False

    def pop_episode_metrics(self) -> dict[str, np.ndarray]:
        """Metrics of the episodes finished since the last call (see envs.episode_metrics)."""
        return self.metrics.pop()

    def place_robots(self, env_ids, xy, yaw=None) -> None:
        """Put robots `env_ids` at world `xy` (n, 2), heading `yaw` (n,) (default: towards their current
        goal), in the default pose at standing height above their course's floor, at rest; their
        course, goal index and episode counters are kept (scripted scenarios, tests, evaluation)."""
        ids = ids_tensor(env_ids, self.num_envs, self.device)
        xy = torch.as_tensor(xy, dtype=torch.float32, device=self.device).reshape(len(ids), 2)
        if yaw is None:
            d = self.commands.current_goal()[ids] - xy
            yaw = torch.atan2(d[:, 1], d[:, 0])
        yaw = torch.as_tensor(yaw, dtype=torch.float32, device=self.device).reshape(len(ids))
        n, a = len(ids), self.num_actions
        qpos = np.zeros((n, self.model.nq))
        qpos[:, 0:2] = xy.cpu().numpy()
        qpos[:, 2] = self.floor_z[ids].cpu().numpy() + self.robot.init_height + self.cfg.init_state.height_offset
        qpos[:, 3:7] = yaw_quat(yaw.cpu().double().numpy())
        qpos[:, 7:7 + a] = self._default_np
        ids_np = ids.cpu().numpy()
        self.backend.reset(ids_np, qpos, np.zeros((n, self.model.nv)))
        self._t_ctrl[ids.to(self._sim_device)] = self._default_ctrl
        self.obstacles.clear(ids)
        self.last_joint_vel[ids] = 0.0
        self._read_state()

    def near_feature(self, reach: float = 0.5, min_height: float = 0.05, points: int = 11) -> torch.Tensor:
        """(N,) bool: the world surface (static terrain and late obstacles) differs from the robot's course
        floor by more than `min_height` m somewhere within `reach` m of its base in x and y (a square of
        `points` x `points` samples): the robot is at a gap, hurdle or obstacle, approaching, on or leaving it."""
        if reach <= 0 or min_height <= 0 or points < 2:
            raise ValueError(f"near_feature needs reach > 0 m, min_height > 0 m and points >= 2, got reach={reach}, "
                             f"min_height={min_height}, points={points}")
        xy = self.base_pos[:, None, :2].to(torch.float32) + _square(reach, points, str(self.device))[None]
        heights = self._physical_heights(xy)  # (N, points^2)
        return ((heights - self.floor_z[:, None]).abs() > min_height).any(dim=1)
