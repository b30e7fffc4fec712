"""`ParkourGymEnv`: one robot of the parkour env behind the standard `gymnasium.Env` API (gymnasium 1.x).

For tools that expect Gymnasium (checkers, single-robot baselines, notebooks). It wraps a
`ParkourEnv` with num_envs = 1. The observation is a float32 Box: the actor groups of
`cfg.observations.actor_groups` concatenated in that order (what rsl-rl's actor sees); the critic's
group is in `info["critic"]`. Actions are a Box of `[-clip_actions, clip_actions]^A`.

`terminated` = failure or completed course (info["success"] tells which); `truncated` = time-out.
Unlike the batched env (which resets a finished robot inside `step`, legged_gym style), this wrapper
follows gymnasium 1.x: the observation returned with terminated/truncated is the episode's LAST one
(so a learner can bootstrap the value at a time-out), and the caller calls `reset()` before stepping
again; stepping a finished episode raises.

Registered ids (after `import envs`): `gymnasium.make("VBCom/G1Parkour-v0")` and "VBCom/H1Parkour-v0",
with the keyword arguments of `ParkourGymEnv` (cfg, device, seed, render_mode, ...).
`render_mode="rgb_array"`: `render()` returns an (H, W, 3) uint8 frame from envs.render.RobotRenderer
(needs EGL or OSMesa; without them `render()` raises RenderUnavailable, saying why).
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

import robots
from envs.config import EnvCfg
from envs.parkour_env import ParkourEnv
from robots.robot_cfg import RobotCfg


class _CallerResetsEnv(ParkourEnv):
    """ParkourEnv whose `step` leaves finished robots as they ended: no reset, history not restarted."""

    _in_step = False

    def step(self, actions):
        self._in_step = True
        try:
            return super().step(actions)
        finally:
            self._in_step = False

    def reset_idx(self, env_ids) -> None:
        if not self._in_step:
            super().reset_idx(env_ids)

    def _observations(self, reset_ids, commands_current: bool = False):
        if self._in_step:  # the terminal observation continues its episode's history
            reset_ids = reset_ids[:0]
        return super()._observations(reset_ids, commands_current)


class ParkourGymEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, cfg: EnvCfg | None = None, robot: str | RobotCfg = "g1", device: str = "cpu", seed: int = 0,
                 render_mode: str | None = None, render_width: int = 480, render_height: int = 360):
        super().__init__()
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"unknown render_mode {render_mode!r}; valid: None, {self.metadata['render_modes']}")
        self.render_mode = render_mode
        self.robot_cfg = robots.load(robot) if isinstance(robot, str) else robot
        self.env = _CallerResetsEnv(cfg if cfg is not None else EnvCfg(), self.robot_cfg, num_envs=1, device=device,
                                    seed=seed)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.env.cfg.policy_dt)}
        self.groups = list(self.env.cfg.observations.actor_groups)
        o = self.env.cfg.observations
        # every group is clipped by the env: heightmaps to +-clip_heights, everything else to +-clip
        high = np.concatenate([np.full(self.env.group_dim([g]), o.clip_heights if g == "heightmap" else o.clip,
                                       dtype=np.float32) for g in self.groups])
        self.observation_space = gym.spaces.Box(-high, high, dtype=np.float32)
        clip = float(self.env.cfg.clip_actions)
        self.action_space = gym.spaces.Box(-clip, clip, shape=(self.env.num_actions,), dtype=np.float32)
        self._render_size = (int(render_width), int(render_height))
        self._renderer = None
        self._episode_over = True

    def _actor_obs(self, obs) -> np.ndarray:
        return torch.cat([obs[g] for g in self.groups], dim=1)[0].detach().cpu().numpy().astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.env.seed_everything(seed)
        obs = self.env.reset()
        self._episode_over = False
        return self._actor_obs(obs), {"critic": obs["critic"][0].cpu().numpy()}

    def step(self, action):
        if self._episode_over:
            raise RuntimeError("the episode is over (or never started): call reset() before step()")
        action = np.asarray(action, dtype=np.float32).reshape(1, -1)
        if action.shape[1] != self.env.num_actions:
            raise ValueError(f"action must have {self.env.num_actions} values, got {action.shape[1]}")
        obs, rew, dones, extras = self.env.step(torch.from_numpy(action))
        # extras["time_outs"] also holds completed courses (bootstrapped like a time-out in training);
        # gymnasium's contract keeps them apart: a completed course is terminal, a time-out truncated
        success = bool(extras["success"][0])
        truncated = bool(extras["time_outs"][0]) and not success
        terminated = bool(dones[0]) and not truncated
        self._episode_over = terminated or truncated
        info = {"critic": obs["critic"][0].cpu().numpy(), "success": bool(extras["success"][0])}
        if "episode_metrics" in extras:
            info["episode"] = {k: v[0].item() for k, v in extras["episode_metrics"].items()}
        return self._actor_obs(obs), float(rew[0]), terminated, truncated, info

    def render(self):
        """An (H, W, 3) uint8 frame of the robot (render_mode "rgb_array"); None without a render mode."""
        if self.render_mode is None:
            return None
        if self._renderer is None:
            from envs.render import RobotRenderer

            width, height = self._render_size
            self._renderer = RobotRenderer(self.env.backend, sim=0, track_body=self.robot_cfg.base_body,
                                           width=width, height=height)
        return self._renderer.frame()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.env.close()
