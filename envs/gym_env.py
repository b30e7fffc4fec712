"""`ParkourGymEnv`: one robot of the parkour env behind the standard `gymnasium.Env` API.

For tools that expect Gymnasium (checkers, single-robot baselines, notebooks). It wraps a
`ParkourEnv` with num_envs = 1. The observation is a float32 Box: the actor groups of
`cfg.observations.actor_groups` concatenated in that order (what rsl-rl's actor sees); the critic's
group is in `info["critic"]`. Actions are a Box of `[-clip_actions, clip_actions]^A`.

`terminated` = failure or completed course (info["success"] tells which); `truncated` = time-out.
The batched env resets a finished robot inside `step`, so the observation returned with
terminated/truncated is already the first one of the next episode, as in legged_gym; calling
`reset()` afterwards (as Gymnasium users do) starts yet another fresh episode and is harmless.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

import robots
from envs.config import EnvCfg
from envs.parkour_env import ParkourEnv
from robots.robot_cfg import RobotCfg


class ParkourGymEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, cfg: EnvCfg | None = None, robot: str | RobotCfg = "g1", device: str = "cpu", seed: int = 0):
        super().__init__()
        self.robot_cfg = robots.load(robot) if isinstance(robot, str) else robot
        self.env = ParkourEnv(cfg if cfg is not None else EnvCfg(), self.robot_cfg, num_envs=1, device=device, seed=seed)
        self.groups = list(self.env.cfg.observations.actor_groups)
        o = self.env.cfg.observations
        # every group is clipped by the env: heightmaps to +-clip_heights, everything else to +-clip
        high = np.concatenate([np.full(self.env.group_dim([g]), o.clip_heights if g == "heightmap" else o.clip,
                                       dtype=np.float32) for g in self.groups])
        self.observation_space = gym.spaces.Box(-high, high, dtype=np.float32)
        clip = float(self.env.cfg.clip_actions)
        self.action_space = gym.spaces.Box(-clip, clip, shape=(self.env.num_actions,), dtype=np.float32)

    def _actor_obs(self, obs) -> np.ndarray:
        return torch.cat([obs[g] for g in self.groups], dim=1)[0].detach().cpu().numpy().astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.env.seed_everything(seed)
        obs = self.env.reset()
        return self._actor_obs(obs), {"critic": obs["critic"][0].cpu().numpy()}

    def step(self, action):
        action = np.asarray(action, dtype=np.float32).reshape(1, -1)
        if action.shape[1] != self.env.num_actions:
            raise ValueError(f"action must have {self.env.num_actions} values, got {action.shape[1]}")
        obs, rew, dones, extras = self.env.step(torch.from_numpy(action))
        truncated = bool(extras["time_outs"][0])
        terminated = bool(dones[0]) and not truncated
        info = {"critic": obs["critic"][0].cpu().numpy(), "success": bool(extras["success"][0])}
        if "episode_metrics" in extras:
            info["episode"] = {k: v[0].item() for k, v in extras["episode_metrics"].items()}
        return self._actor_obs(obs), float(rew[0]), terminated, truncated, info

    def close(self):
        self.env.close()
