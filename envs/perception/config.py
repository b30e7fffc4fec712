"""`PerceptionCfg`: how the actor's heightmap is degraded (training noise, evaluation noise, curriculum).

Units: every height is in metres (terrain height minus base height, as the `HeightScanner` returns it).
The single `noise_scale_m` sets the size of all noises at level 1:
- gaussian: std = level * noise_scale_m (training noise = level 0.1 -> std 0.1 * noise_scale_m, the paper's
  "10 % Gaussian"; level 1 -> std = noise_scale_m, so the map is dominated by noise);
- forward / lateral shifting: replaced cells are drawn from N(mean of the robot's clean map, noise_scale_m^2);
- floating: the whole map moves by sign * level * noise_scale_m (sign +-1, see `floating_sign`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

from envs.perception.noises import NOISES

# How each mode treats the map; see `envs.perception.perception.Perception`.
MODES = ("none", "train", "eval", "noisy_curriculum")
FLOATING_SIGNS = ("per_episode", "per_step")


def check_noise(name: str, level: float) -> None:
    """Raise a ValueError naming the valid noises / range when (name, level) is not a valid setting."""
    if name not in NOISES:
        raise ValueError(f"unknown noise type '{name}'; valid noise types: {sorted(NOISES)}")
    if not (0.0 <= float(level) <= 1.0):
        raise ValueError(f"noise level {level} is outside [0, 1]; valid levels are 0.0 .. 1.0 (e.g. 0, 0.3, 0.7, 1.0)")


@dataclass
class PerceptionCfg:
    # none: the clean map; train: training noise (Gaussian + random delay); eval: one named evaluation noise
    # at `eval_level`; noisy_curriculum: training noise plus evaluation noises whose level grows with the
    # robot's terrain level (the Noisy Perceptive baseline).
    mode: str = "train"
    noise_scale_m: float = 1.0  # m, size of every noise at level 1 (see the module docstring), in [0, 2]
    train_gaussian_level: float = 0.1  # training Gaussian noise level (0.1 = the paper's 10 %)
    max_delay_s: float = 0.5  # s, training delay: each robot draws a delay uniformly in [0, max_delay_s] at reset
    eval_noise: str = "gaussian"  # evaluation noise type (one of NOISES), mode "eval"
    eval_level: float = 0.0  # evaluation noise level in [0, 1], mode "eval"
    floating_sign: str = "per_episode"  # floating noise: a random +-1 drawn per robot at reset, or every step
    # noisy_curriculum: each robot draws one of these noises per episode (uniformly); its level is
    # curriculum_max_level * clip((terrain_level - curriculum_start) / (1 - curriculum_start), 0, 1)
    curriculum_noises: list[str] = field(default_factory=lambda: ["gaussian", "forward", "lateral", "floating", "zero"])
    curriculum_start: float = 0.0  # normalised terrain level at which the curriculum noise starts to grow
    curriculum_max_level: float = 1.0  # noise level reached at the top terrain level

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"unknown perception mode '{self.mode}'; valid modes: {list(MODES)}")
        if self.floating_sign not in FLOATING_SIGNS:
            raise ValueError(f"unknown floating_sign '{self.floating_sign}'; valid: {list(FLOATING_SIGNS)}")
        check_noise(self.eval_noise, self.eval_level)
        check_noise("gaussian", self.train_gaussian_level)
        for name in self.curriculum_noises:
            check_noise(name, 0.0)
        if not self.curriculum_noises:
            raise ValueError(f"curriculum_noises must name at least one of {sorted(NOISES)}")
        check_noise("gaussian", self.curriculum_max_level)
        if not (0.0 <= self.curriculum_start < 1.0):
            raise ValueError(f"curriculum_start {self.curriculum_start} must lie in [0, 1)")
        # at noise_scale_m 2 m a level-1 noise already hides every 0.1-0.4 m feature; more is never meaningful
        if not 0.0 <= self.noise_scale_m <= 2.0:
            raise ValueError(f"perception.noise_scale_m must lie in [0, 2] m, got {self.noise_scale_m}")
        if self.max_delay_s < 0.0:
            raise ValueError(f"perception.max_delay_s must be >= 0, got {self.max_delay_s}")
