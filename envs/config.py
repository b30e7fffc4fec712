"""`EnvCfg`: the whole parkour environment's configuration (values in cfg/env/base.yaml).

Composes the configurations of the components (physics, domain randomisation, terrain, heightmaps,
perception, reward parameters, commands, observations, terminations) plus the env's own settings:
episode length, reset noise, the late obstacle and whether the actor heightmap is computed at all.
Loaded strictly with robots.configclass (`load_env_cfg`): an unknown key is an error naming it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from envs.commands import CommandsCfg
from envs.observations import ObservationsCfg
from envs.perception.config import PerceptionCfg
from envs.rewards.params import RewardParamsCfg
from envs.sensors.config import HeightmapCfg
from envs.sim_config import DomainRandCfg, SimCfg
from envs.terminations import TerminationCfg
from envs.terrain.config import TerrainCfg
from robots.configclass import from_dict, load_yaml

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_ENV_CFG = REPO_ROOT / "cfg" / "env" / "base.yaml"


@dataclass
class InitStateCfg:
    """Reset pose: the spawn point of the robot's tile plus SMALL noise (no large joint offsets)."""

    pos_noise_xy: float = 0.1  # m, uniform +- on the spawn point's x and y
    yaw_noise: float = 0.2  # rad, uniform +- around the heading to the course's first goal
    joint_pos_noise: float = 0.03  # rad, uniform +- around the default pose (a humanoid, not a quadruped)
    joint_vel_noise: float = 0.0  # rad/s, uniform +- on the joint velocities
    base_vel_noise: float = 0.0  # m/s and rad/s, uniform +- on the base's linear and angular velocity
    height_offset: float = 0.02  # m above the standing height (RobotCfg.init_height): drop gently onto the floor

    def __post_init__(self) -> None:
        for name in ("pos_noise_xy", "yaw_noise", "joint_pos_noise", "joint_vel_noise", "base_vel_noise"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"init_state.{name} must be >= 0, got {getattr(self, name)}")


@dataclass
class LateObstacleCfg:
    """Obstacles that appear after the map was built (the paper's dynamic-obstacle evaluation)."""

    # s between an obstacle's appearance in the physics and in the perceived heightmap; the paper's
    # elevation map needs a window to integrate new points. A large value (e.g. 1e6) = never seen.
    perception_lag_s: float = 1.0
    default_distance_ahead: float = 1.0  # m in front of the base along its heading, when not given

    def __post_init__(self) -> None:
        if self.perception_lag_s < 0.0:
            raise ValueError(f"late_obstacle.perception_lag_s must be >= 0, got {self.perception_lag_s}")


@dataclass
class EnvCfg:
    """Everything the ParkourEnv needs besides the robot (RobotCfg) and the batch size."""

    episode_length_s: float = 20.0  # s per episode (Extreme Parkour); ~16 m course at <= 1 m/s
    heightmap_enabled: bool = True  # compute the actor's perceived heightmap (the blind policy skips it)
    sim: SimCfg = field(default_factory=SimCfg)
    domain_rand: DomainRandCfg = field(default_factory=DomainRandCfg)
    terrain: TerrainCfg = field(default_factory=TerrainCfg)
    heightmap: HeightmapCfg = field(default_factory=HeightmapCfg)  # actor and critic scan patterns
    perception: PerceptionCfg = field(default_factory=PerceptionCfg)
    rewards: RewardParamsCfg = field(default_factory=RewardParamsCfg)
    commands: CommandsCfg = field(default_factory=CommandsCfg)
    observations: ObservationsCfg = field(default_factory=ObservationsCfg)
    termination: TerminationCfg = field(default_factory=TerminationCfg)
    init_state: InitStateCfg = field(default_factory=InitStateCfg)
    late_obstacle: LateObstacleCfg = field(default_factory=LateObstacleCfg)
    curriculum: bool = True  # move robots between terrain rows by their progress (off in evaluation)
    # (N,) joint-speed limits (rad/s) for the dof_vel_limits reward: MuJoCo models carry none;
    # 20 rad/s is below every G1/H1 joint's rated top speed (Unitree: 20-37 rad/s)
    joint_vel_limit: float = 20.0
    # policy actions are clipped to [-clip_actions, clip_actions] before the PD targets; with
    # action_scale 0.25 that is +-2.5 rad around the default pose, wider than any joint's range
    clip_actions: float = 10.0
    # torch intra-op threads, set when the env is built (0: leave torch's setting). The per-step tensors
    # are small (N x ~1000); with more torch threads than 1 they compete with MuJoCo's physics threads
    # for the same cores and the env step got 2-4x slower in bench/env_throughput.py. A trainer can raise
    # it around the PPO update (torch.set_num_threads costs ~10 ms per change).
    torch_threads: int = 1

    def __post_init__(self) -> None:
        if not (self.episode_length_s > 0 and math.isfinite(self.episode_length_s)):
            raise ValueError(f"episode_length_s must be a positive number, got {self.episode_length_s}")
        if not (self.joint_vel_limit > 0 and math.isfinite(self.joint_vel_limit)):
            raise ValueError(f"joint_vel_limit must be positive, got {self.joint_vel_limit}")
        if self.observations.actor_groups and "heightmap" in self.observations.actor_groups and not self.heightmap_enabled:
            raise ValueError("observations.actor_groups contains 'heightmap' but heightmap_enabled is false; "
                             "remove it from actor_groups (blind policy) or enable the heightmap")
        if self.torch_threads < 0:
            raise ValueError(f"torch_threads must be >= 0 (0 = leave torch's setting), got {self.torch_threads}")
        if not self.clip_actions > 0:
            raise ValueError(f"clip_actions must be positive, got {self.clip_actions}")

    @property
    def policy_dt(self) -> float:
        return self.sim.dt * self.sim.decimation


def load_env_cfg(path: str | Path = DEFAULT_ENV_CFG, overrides: dict | None = None) -> EnvCfg:
    """EnvCfg from a YAML file (default cfg/env/base.yaml), optionally deep-merged with `overrides`."""
    from robots.configclass import deep_merge

    data = load_yaml(path)
    if overrides:
        data = deep_merge(data, overrides)
    return from_dict(EnvCfg, data, str(path))
