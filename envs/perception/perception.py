"""`Perception`: the object the environment calls to turn the clean scanned heightmap into the perceived one.

Modes (`PerceptionCfg.mode`):
- none: the clean map;
- train: the map from a random delay ago (uniform in [0, max_delay_s], drawn per robot at reset) plus
  Gaussian noise at `train_gaussian_level` (std 0.1 * noise_scale_m by default);
- eval: one named evaluation noise at one level (`set_noise` switches it between evaluation settings);
- noisy_curriculum: the training noise, then one evaluation noise per robot (drawn at each reset from
  `curriculum_noises`) at level curriculum_max_level * clip((TL - curriculum_start) / (1 - curriculum_start),
  0, 1), TL the robot's normalised terrain level in [0, 1]: the Noisy Perceptive baseline.
"""
from __future__ import annotations

import torch

from envs.perception.config import PerceptionCfg, check_noise
from envs.perception.delay import HeightmapDelay
from envs.perception.noises import NOISES


class Perception:
    def __init__(self, cfg: PerceptionCfg, num_envs: int, map_shape: tuple[int, int], dt: float, device="cpu",
                 seed: int = 0):
        if dt <= 0:
            raise ValueError(f"policy dt must be > 0, got {dt}")
        self.cfg = cfg
        self.num_envs = int(num_envs)
        self.shape = (int(map_shape[0]), int(map_shape[1]))
        self.device = torch.device(device)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(int(seed))
        self.delay = HeightmapDelay(num_envs, self.shape[0] * self.shape[1], round(cfg.max_delay_s / dt),
                                    self.device, self.generator)
        self.noise_name = cfg.eval_noise
        self.noise_level = float(cfg.eval_level)
        self.sign = torch.ones(num_envs, device=self.device)  # floating direction per robot
        self.curriculum_choice = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self._floor: torch.Tensor | None = None  # of the current apply() call
        self.reset()

    def set_noise(self, name: str, level: float) -> None:
        """Choose the evaluation noise (mode eval); raises naming the valid noises / range."""
        check_noise(name, level)
        self.noise_name, self.noise_level = name, float(level)

    def reset(self, env_ids: torch.Tensor | None = None) -> None:
        """New episode for `env_ids` (all when None): fresh delay, floating sign and curriculum noise."""
        ids = torch.arange(self.num_envs, device=self.device) if env_ids is None else \
            torch.as_tensor(env_ids, dtype=torch.long, device=self.device)
        self.delay.reset(ids)
        n = ids.numel()
        self.sign[ids] = (torch.randint(0, 2, (n,), generator=self.generator, device=self.device) * 2 - 1).float()
        self.curriculum_choice[ids] = torch.randint(0, len(self.cfg.curriculum_noises), (n,),
                                                    generator=self.generator, device=self.device)

    def curriculum_level(self, terrain_level: torch.Tensor) -> torch.Tensor:
        """Noise level of each robot in mode noisy_curriculum, from its normalised terrain level."""
        c = self.cfg
        frac = ((terrain_level - c.curriculum_start) / (1.0 - c.curriculum_start)).clamp(0.0, 1.0)
        return c.curriculum_max_level * frac

    def apply(self, clean: torch.Tensor, terrain_level: torch.Tensor | None = None,
              floor: torch.Tensor | None = None) -> torch.Tensor:
        """Perceived maps (N, nx*ny) from the clean ones; `terrain_level` (N,) in [0, 1] (mode noisy_curriculum);
        `floor` (N,) the course's floor level in the map's frame (what the 'zero' noise shows, envs.perception.noises)."""
        expected = (self.num_envs, self.shape[0] * self.shape[1])
        if tuple(clean.shape) != expected:
            raise ValueError(f"heightmap shape {tuple(clean.shape)} does not match {expected} (num_envs, nx*ny)")
        self._floor = floor
        return _MODES[self.cfg.mode](self, clean, terrain_level)

    # --- mode implementations -------------------------------------------------------------------------
    def _noise(self, name, heights, level):
        sign = self.sign if self.cfg.floating_sign == "per_episode" else None
        return NOISES[name](heights, level, self.shape, self.generator, scale=self.cfg.noise_scale_m, sign=sign,
                            floor=self._floor)

    def _train(self, clean, terrain_level=None):
        return self._noise("gaussian", self.delay(clean), self.cfg.train_gaussian_level)

    def _eval(self, clean, terrain_level=None):
        return self._noise(self.noise_name, clean, self.noise_level)

    def _curriculum(self, clean, terrain_level):
        if terrain_level is None:
            raise ValueError("mode noisy_curriculum needs terrain_level (N,) in [0, 1]")
        terrain_level = torch.as_tensor(terrain_level, dtype=clean.dtype, device=self.device).reshape(-1)
        if terrain_level.numel() != self.num_envs or bool(((terrain_level < 0) | (terrain_level > 1)).any()):
            raise ValueError(f"terrain_level must be ({self.num_envs},) normalised to [0, 1]")
        heights = self._train(clean)
        level = self.curriculum_level(terrain_level)
        out = heights
        for k, name in enumerate(self.cfg.curriculum_noises):  # a loop over noise types, not over robots
            chosen = (self.curriculum_choice == k).unsqueeze(1)
            out = torch.where(chosen, self._noise(name, heights, level), out)
        return out


_MODES = {
    "none": lambda p, clean, tl: clean,
    "train": Perception._train,
    "eval": Perception._eval,
    "noisy_curriculum": Perception._curriculum,
}
