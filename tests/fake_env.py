"""A small, fast VecEnv with the observation groups and extras of envs.parkour_env.ParkourEnv.

It lets the learning side (vbcom/) be tested without MuJoCo: a point mass whose base velocity v follows
the first three actions (v' = 0.8 v + 0.2 a[:3]); the reward pays for forward speed near 1 m/s and a
"terrain" feature seen only in the heightmap; episodes end on a time-out or when |v| grows too large.
Observation groups (all float32):
  proprio (N, P): [v seen through a fixed noisy linear map (3), previous action (A), bias features (3)]
  proprio_history (N, H*P): the last H proprio frames, oldest first
  heightmap (N, M): the terrain feature broadcast over M cells plus noise
  critic (N, P + 3 + M): noise-free proprio, true v, noise-free heightmap
extras: next_base_lin_vel (v after the step, before any reset), time_outs, log (Parkour/terrain_level, ...).
"""
from __future__ import annotations

import torch
from tensordict import TensorDict

from rsl_rl.env import VecEnv


class FakeParkourEnv(VecEnv):
    def __init__(self, num_envs: int = 16, num_actions: int = 5, history: int = 3, heightmap_cells: int = 12,
                 max_episode_length: int = 20, device: str = "cpu", seed: int = 0) -> None:
        self.num_envs = num_envs
        self.num_actions = num_actions
        self.history = history
        self.cells = heightmap_cells
        self.max_episode_length = max_episode_length
        self.device = device
        self.cfg = {"name": "fake", "num_envs": num_envs}
        self.gen = torch.Generator(device=device).manual_seed(seed)
        self.proprio_dim = 3 + num_actions + 3
        mix = torch.Generator().manual_seed(1234)  # the same "sensor" in every instance
        self.sensor = (torch.eye(3) + 0.3 * torch.randn(3, 3, generator=mix)).to(device)
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long, device=device)
        self.velocity = torch.zeros(num_envs, 3, device=device)
        self.last_action = torch.zeros(num_envs, num_actions, device=device)
        self.feature = torch.zeros(num_envs, device=device)
        self.frames = torch.zeros(num_envs, history, self.proprio_dim, device=device)
        self._reset(torch.arange(num_envs, device=device))

    def _rand(self, *shape) -> torch.Tensor:
        return torch.rand(*shape, generator=self.gen, device=self.device)

    def _randn(self, *shape) -> torch.Tensor:
        return torch.randn(*shape, generator=self.gen, device=self.device)

    def _reset(self, ids: torch.Tensor) -> None:
        self.velocity[ids] = 0.1 * self._randn(len(ids), 3)
        self.last_action[ids] = 0.0
        self.feature[ids] = (self._rand(len(ids)) < 0.5).float()
        self.episode_length_buf[ids] = 0
        frame = self._proprio(clean=False)[ids]
        self.frames[ids] = frame.unsqueeze(1).expand(-1, self.history, -1)

    def _proprio(self, clean: bool) -> torch.Tensor:
        seen = self.velocity @ self.sensor.T
        if not clean:
            seen = seen + 0.01 * self._randn(self.num_envs, 3)
        bias = torch.ones(self.num_envs, 3, device=self.device)
        return torch.cat([seen, self.last_action, bias], dim=-1)

    def _heightmap(self, clean: bool) -> torch.Tensor:
        hm = self.feature.unsqueeze(1).expand(-1, self.cells).clone()
        return hm if clean else hm + 0.05 * self._randn(self.num_envs, self.cells)

    def get_observations(self) -> TensorDict:
        proprio = self.frames[:, -1]
        critic = torch.cat([self._proprio(clean=True), self.velocity, self._heightmap(clean=True)], dim=-1)
        return TensorDict(
            {
                "proprio": proprio,
                "proprio_history": self.frames.reshape(self.num_envs, -1).clone(),
                "heightmap": self._heightmap(clean=False),
                "critic": critic,
            },
            batch_size=[self.num_envs],
            device=self.device,
        )

    def step(self, actions: torch.Tensor):
        actions = actions.clamp(-3.0, 3.0)
        self.velocity = 0.8 * self.velocity + 0.2 * actions[:, :3]
        self.last_action = actions.clone()
        self.episode_length_buf += 1
        # forward speed near 1 m/s, and the terrain feature asks for the lateral speed to follow it
        reward = (torch.exp(-4 * (self.velocity[:, 0] - 1.0) ** 2)
                  + 0.5 * torch.exp(-4 * (self.velocity[:, 1] - self.feature) ** 2)
                  - 0.01 * actions.pow(2).sum(-1))
        next_velocity = self.velocity.clone()
        fell = self.velocity.norm(dim=-1) > 2.5
        time_out = self.episode_length_buf >= self.max_episode_length
        dones = fell | time_out
        frame = self._proprio(clean=False)
        self.frames = torch.cat([self.frames[:, 1:], frame.unsqueeze(1)], dim=1)
        ids = dones.nonzero(as_tuple=False).squeeze(-1)
        if len(ids) > 0:
            self._reset(ids)
        extras = {
            "next_base_lin_vel": next_velocity,
            "time_outs": time_out.float(),
            "log": {"Parkour/terrain_level": self.feature.mean(), "Parkour/goals_reached": (next_velocity[:, 0] > 0.8).float().mean(),
                    "Parkour/collision_ratio": fell.float().mean()},
        }
        return self.get_observations(), reward, dones.float(), extras
