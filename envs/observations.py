"""Observation groups of the parkour env: the proprioceptive frame, its history, heightmaps, critic.

The frame o_p = [c_t (3), q - q0 (A), qd (A), omega (3), g (3), a_{t-1} (A)] is scaled and clipped
HERE and nowhere else (`FrameLayout.scale_and_clip`), so training, play and export see identical
numbers. Training noise is uniform, per component, legged_gym style: U(-1, 1) * noise_scale * noise_level
in raw units, added before scaling and clipping (legged_gym's noise_scale * obs_scale on the scaled value). The history keeps the last H noisy frames,
oldest first, newest last; a reset robot's history is filled with its fresh frame.

Groups (all (N, D) float32):
- `proprio`: the current noisy frame (N, P)
- `proprio_history`: the last H noisy frames, oldest first, flattened (N, H * P)
- `heightmap`: the actor's perceived heightmap (N, nx * ny), only when `heightmap_enabled`
- `critic`: the noise-free frame (P) + true base-frame linear velocity (3) + critic heightmap (N, P + 3 + M)
"""
from __future__ import annotations

from dataclasses import dataclass, field

import torch
from tensordict import TensorDict

GROUPS = ("proprio", "proprio_history", "heightmap", "critic")


@dataclass
class ObsScalesCfg:
    """Multipliers applied to raw quantities (legged_gym defaults)."""

    command: float = 1.0  # heading errors (rad) and v_c (m/s) are already O(1)
    dof_pos: float = 1.0  # q - q0, rad
    dof_vel: float = 0.05  # qd, rad/s (humanoid joints reach ~20 rad/s)
    ang_vel: float = 0.25  # base angular velocity, rad/s, base frame
    gravity: float = 1.0  # unit gravity direction, base frame
    last_action: float = 1.0  # a_{t-1}, already in action units
    lin_vel: float = 2.0  # critic only: true base linear velocity, m/s, base frame
    heights: float = 1.0  # heightmaps, m (terrain height minus base height)


@dataclass
class ProprioNoiseCfg:
    """Uniform training noise on the actor's proprioception, in raw units (legged_gym defaults)."""

    enabled: bool = True  # off for evaluation; the critic never sees noise
    noise_level: float = 1.0  # global multiplier of every scale below
    dof_pos: float = 0.01  # rad
    dof_vel: float = 1.5  # rad/s
    ang_vel: float = 0.2  # rad/s
    gravity: float = 0.05  # unit vector components
    # commands and the last action are the robot's own values: no noise

    # upper bounds of the settings above: beyond them the actor trains on noise, not on its state
    # (noise_level: 5x legged_gym's scales; each scale: well above any sensor's error, raw units)
    MAX = {"noise_level": 5.0, "dof_pos": 0.5, "dof_vel": 10.0, "ang_vel": 2.0, "gravity": 0.5}

    def __post_init__(self) -> None:
        for name, high in self.MAX.items():
            if not 0.0 <= getattr(self, name) <= high:
                raise ValueError(f"observations.noise.{name} must lie in [0, {high}], got {getattr(self, name)}")


@dataclass
class ObservationsCfg:
    """Observation layout, scaling, clipping and noise (one place for training, play and export)."""

    history_length: int = 10  # H frames in proprio_history (SPEC default), newest last
    clip: float = 100.0  # every proprioceptive value is clipped to [-clip, clip] after scaling (legged_gym)
    # heightmaps are clipped to [-clip_heights, clip_heights] m after scaling: deep enough to see a gap
    # floor (1.5-1.8 m below the floor is ~2.3-2.5 m below the base: a clipped -2.0 still reads "hole"),
    # tall enough for walls (1.8 m high is ~1.1 m above the base)
    clip_heights: float = 2.0
    scales: ObsScalesCfg = field(default_factory=ObsScalesCfg)
    noise: ProprioNoiseCfg = field(default_factory=ProprioNoiseCfg)
    # observation groups concatenated (in this order) for the actor and the critic; num_obs and
    # num_privileged_obs are their sizes; valid names: GROUPS
    actor_groups: list[str] = field(default_factory=lambda: ["proprio", "heightmap"])
    critic_groups: list[str] = field(default_factory=lambda: ["critic"])

    def __post_init__(self) -> None:
        if self.history_length < 1:
            raise ValueError(f"observations.history_length must be >= 1, got {self.history_length}")
        if self.clip <= 0.0 or self.clip_heights <= 0.0:
            raise ValueError(f"observations.clip and clip_heights must be positive, got {self.clip}, {self.clip_heights}")
        for which in ("actor_groups", "critic_groups"):
            groups = getattr(self, which)
            if not groups:
                raise ValueError(f"observations.{which} must name at least one group of {list(GROUPS)}")
            check_groups(groups, where=f"observations.{which}")


def check_groups(groups, where: str = "observation groups", available=GROUPS) -> None:
    """Raise ValueError naming unknown groups and the valid ones."""
    unknown = [g for g in groups if g not in available]
    if unknown:
        raise ValueError(f"{where}: unknown observation group(s) {unknown}; valid groups: {list(available)}")


class FrameLayout:
    """Where each component sits in the P-dim frame, with the per-component scale and noise vectors."""

    def __init__(self, num_actions: int, cfg: ObservationsCfg, device):
        a = num_actions
        self.num_actions = a
        sizes = [("command", 3), ("dof_pos", a), ("dof_vel", a), ("ang_vel", 3), ("gravity", 3), ("last_action", a)]
        self.slices: dict[str, slice] = {}
        start = 0
        for name, n in sizes:
            self.slices[name] = slice(start, start + n)
            start += n
        self.dim = start
        self.clip = cfg.clip
        self.scale = torch.zeros(self.dim, device=device)
        self.noise = torch.zeros(self.dim, device=device)  # uniform half-width per component, raw units
        for name, sl in self.slices.items():
            self.scale[sl] = getattr(cfg.scales, name)
            if name in ("dof_pos", "dof_vel", "ang_vel", "gravity"):
                self.noise[sl] = getattr(cfg.noise, name) * cfg.noise.noise_level  # raw units

    def assemble(self, out: torch.Tensor, command, dof_pos_rel, dof_vel, ang_vel, gravity, last_action) -> torch.Tensor:
        """Write the RAW components into the preallocated (N, P) `out`."""
        s = self.slices
        out[:, s["command"]] = command
        out[:, s["dof_pos"]] = dof_pos_rel
        out[:, s["dof_vel"]] = dof_vel
        out[:, s["ang_vel"]] = ang_vel
        out[:, s["gravity"]] = gravity
        out[:, s["last_action"]] = last_action
        return out

    def scale_and_clip(self, raw: torch.Tensor) -> torch.Tensor:
        """Raw frame(s) (..., P) -> scaled and clipped; the one definition used everywhere."""
        return torch.clamp(raw * self.scale, -self.clip, self.clip)


class ObservationBuilder:
    """Turns the env's per-step state into the TensorDict of observation groups."""

    def __init__(self, cfg: ObservationsCfg, num_envs: int, num_actions: int, actor_heightmap_dim: int,
                 critic_heightmap_dim: int, heightmap_enabled: bool, device, generator: torch.Generator):
        self.cfg = cfg
        self.num_envs = num_envs
        self.device = torch.device(device)
        self.generator = generator
        self.layout = FrameLayout(num_actions, cfg, self.device)
        self.heightmap_enabled = heightmap_enabled
        self.noise_enabled = cfg.noise.enabled
        p, h = self.layout.dim, cfg.history_length
        self.dims = {
            "proprio": p,
            "proprio_history": h * p,
            "critic": p + 3 + critic_heightmap_dim,
        }
        if heightmap_enabled:
            self.dims["heightmap"] = actor_heightmap_dim
        for which in ("actor_groups", "critic_groups"):
            missing = [g for g in getattr(cfg, which) if g not in self.dims]
            if missing:
                raise ValueError(
                    f"observations.{which} asks for {missing}, which this env does not produce "
                    f"(heightmap_enabled={heightmap_enabled}); available groups: {list(self.dims)}")
        self._raw = torch.zeros(num_envs, p, device=self.device)
        self._noise_buf = torch.zeros(num_envs, p, device=self.device)
        self.history = torch.zeros(num_envs, h, p, device=self.device)

    @property
    def frame_dim(self) -> int:
        return self.layout.dim

    def group_dim(self, groups) -> int:
        """Total width of the concatenated `groups`; unknown names raise naming the valid ones."""
        check_groups(groups, available=tuple(self.dims))
        return sum(self.dims[g] for g in groups)

    def build(self, *, command, dof_pos_rel, dof_vel, ang_vel, gravity, last_action, base_lin_vel,
              actor_heights: torch.Tensor | None, critic_heights: torch.Tensor,
              reset_ids: torch.Tensor | None) -> TensorDict:
        """All groups for this step; `reset_ids` robots start a fresh history from this frame."""
        raw = self.layout.assemble(self._raw, command, dof_pos_rel, dof_vel, ang_vel, gravity, last_action)
        clean = self.layout.scale_and_clip(raw)
        if self.noise_enabled:
            self._noise_buf.uniform_(-1.0, 1.0, generator=self.generator)
            noisy = self.layout.scale_and_clip(raw + self._noise_buf * self.layout.noise)
        else:
            noisy = clean
        # shift the ring one frame left (oldest drops out) and append the newest frame at the end
        self.history = torch.cat([self.history[:, 1:], noisy.unsqueeze(1)], dim=1)
        if reset_ids is not None and len(reset_ids) > 0:
            self.history[reset_ids] = noisy[reset_ids].unsqueeze(1).expand(-1, self.cfg.history_length, -1)
        s = self.cfg.scales
        clip_h = self.cfg.clip_heights
        # critic = [clean frame, clipped lin vel, clipped heights], each part written into its columns
        p = self.layout.dim
        critic = torch.empty(self.num_envs, self.dims["critic"], device=self.device)
        critic[:, :p] = clean
        torch.clamp(base_lin_vel * s.lin_vel, -self.cfg.clip, self.cfg.clip, out=critic[:, p:p + 3])
        torch.clamp(_scaled(critic_heights, s.heights), -clip_h, clip_h, out=critic[:, p + 3:])
        groups = {
            "proprio": noisy,
            "proprio_history": self.history.reshape(self.num_envs, -1),
            "critic": critic,
        }
        if self.heightmap_enabled:
            groups["heightmap"] = torch.clamp(_scaled(actor_heights, s.heights), -clip_h, clip_h)
        return TensorDict(groups, batch_size=[self.num_envs], device=self.device)


def _scaled(values: torch.Tensor, scale: float) -> torch.Tensor:
    """values * scale, without the full-size multiplication when the scale is 1 (x * 1.0 == x exactly)."""
    return values if scale == 1.0 else values * scale
