"""`HeightmapDelay`: a ring buffer of past maps so each robot sees the map from `delay` steps ago.

Each robot draws its delay (in policy steps, uniform in [0, max_steps]) at reset; until a reset robot has
pushed enough maps its buffer is filled with its first map after the reset (no stale maps from the
previous episode leak into the new one).
"""
from __future__ import annotations

import torch


class HeightmapDelay:
    def __init__(self, num_envs: int, map_dim: int, max_steps: int, device="cpu", generator=None):
        if max_steps < 0:
            raise ValueError(f"max_steps must be >= 0, got {max_steps}")
        self.max_steps = int(max_steps)
        self.generator = generator
        self.device = torch.device(device)
        self.buffer = torch.zeros(self.max_steps + 1, num_envs, map_dim, device=self.device)
        self.head = 0  # slot of the newest map (all robots push every step)
        self.delay = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self._fresh = torch.ones(num_envs, dtype=torch.bool, device=self.device)
        self._env = torch.arange(num_envs, device=self.device)

    def reset(self, env_ids: torch.Tensor | None = None, delay: torch.Tensor | None = None) -> None:
        """Forget the history of `env_ids` and draw new delays (or use the given ones, in steps)."""
        ids = self._env if env_ids is None else torch.as_tensor(env_ids, device=self.device, dtype=torch.long)
        if delay is None:
            delay = torch.randint(0, self.max_steps + 1, (ids.numel(),), generator=self.generator, device=self.device)
        delay = torch.as_tensor(delay, dtype=torch.long, device=self.device).expand(ids.numel())
        if bool((delay < 0).any()) or bool((delay > self.max_steps).any()):
            raise ValueError(f"delay must lie in [0, {self.max_steps}] steps, got {delay.tolist()}")
        self.delay[ids] = delay
        self._fresh[ids] = True

    def __call__(self, maps: torch.Tensor) -> torch.Tensor:
        """Push this step's maps (N, D) and return each robot's map from `delay` steps ago."""
        self.head = (self.head + 1) % (self.max_steps + 1)
        self.buffer[self.head] = maps
        if bool(self._fresh.any()):
            self.buffer[:, self._fresh] = maps[self._fresh].unsqueeze(0)
            self._fresh[:] = False
        slot = (self.head - self.delay) % (self.max_steps + 1)
        # row (slot, env) of the (steps, N, D) ring, gathered as rows of its (steps * N, D) view
        rows = slot.mul_(self.buffer.shape[1]).add_(self._env)
        return self.buffer.view(-1, self.buffer.shape[2]).index_select(0, rows)
