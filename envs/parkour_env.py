"""`ParkourEnv`: the batched humanoid parkour environment (rsl-rl-lib 5.x `VecEnv`, legged_gym attributes).

One MjModel holds the robot, the terrain's collision boxes (by default a pool each simulation places on
its own course at reset, envs/terrain/course_boxes.py) and one `dynamic_obstacle` mocap box; the backend
keeps one MjData per robot. Per policy step: clip actions, PD targets = default + action_scale * action into
ctrl, `decimation` physics substeps, read the state as torch tensors, update the goal commands,
compute rewards and terminations, log, reset the robots that are done, build the observations.

Done = failure (fall, roll/pitch, gap, unstable simulation) | time-out | course complete (success).
`extras["time_outs"]` holds time-outs AND successes (both bootstrapped by rsl-rl's PPO, as Extreme
Parkour does: finishing must not forfeit gamma * V(s) as a fall does); `extras["success"]` tells them
apart. Each robot's time limit is scaled to its command (`episode_limit`, envs/commands.py).
`extras["next_base_lin_vel"]` is every robot's base-frame linear velocity after this step's physics,
taken before any reset: the velocity-estimator target.

Two height maps: the physical one (static terrain + each robot's late obstacle at once), used for the
critic heightmap, base height and terminations; and the perceived one, a separate copy of the grid on
which a late obstacle appears only `late_obstacle.perception_lag_s` after it was dropped. The actor's
heightmap is read from the perceived map and then passed through `Perception` (training noise/delay,
evaluation noises).

Randomness: a numpy Generator (spawn noise) and torch Generators (commands, observation noise,
curriculum, perception, domain randomisation), all from `seed`, no global RNG; the same seed gives
the same rollout. The terrain itself comes from `cfg.terrain.seed` (one world, many robot seeds).
"""
from __future__ import annotations

import math
import warnings

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

import mujoco

from envs.backend import make_backend
from envs.commands import GoalCommands
from envs.config import EnvCfg
from envs.domain_rand import DomainRandomizer
from envs.episode_metrics import EpisodeMetrics
from envs.observations import ObservationBuilder, ObstacleOverlay
from envs.perception.perception import Perception
from envs.rewards import FeetAirTime, RewardComputer, RewardInputs, feet_in_contact, soft_joint_pos_limits, soft_limits
from envs.scene import build_scene
from envs.sensors.heightmap import HeightScanner, yaw_from_quat
from envs.terminations import TerminationInputs, compute_failures, roll_pitch_from_quat, time_out
from envs.terrain import Terrain, initial_tiles, update_rows
from envs.terrain.course_boxes import terrain_physics
from robots.robot_cfg import RobotCfg


def quat_rotate_inverse(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate world vectors v (N, 3) into the frame of unit quaternions q (N, 4), (w, x, y, z)."""
    w, xyz = q[:, 0:1], q[:, 1:4]
    t = 2.0 * torch.cross(xyz, v, dim=1)
    return v - w * t + torch.cross(xyz, t, dim=1)


def yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """(n,) yaw -> (n, 4) (w, x, y, z) rotations about +z."""
    return np.stack([np.cos(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2)], axis=1)


def _ids_tensor(env_ids, num_envs: int, device) -> torch.Tensor:
    ids = torch.as_tensor(env_ids, device=device)
    if ids.dtype == torch.bool:
        ids = ids.nonzero(as_tuple=False).flatten()
    ids = ids.long().flatten()
    if ids.numel() and (int(ids.min()) < 0 or int(ids.max()) >= num_envs):
        raise ValueError(f"env ids must lie in [0, {num_envs}), got {ids.tolist()}")
    return ids


class ParkourEnv(VecEnv):
    """Goal-reaching humanoid parkour on gap / hurdle / obstacle / flat courses."""

    def __init__(self, cfg: EnvCfg, robot: RobotCfg, num_envs: int, device: str | torch.device = "cpu", seed: int = 0):
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs <= 0:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if not isinstance(cfg, EnvCfg):
            raise TypeError(f"cfg must be an EnvCfg, got {type(cfg).__name__}")
        if not isinstance(robot, RobotCfg):
            raise TypeError(f"robot must be a RobotCfg (robots.load(name)), got {type(robot).__name__}")
        if cfg.torch_threads > 0 and torch.get_num_threads() != cfg.torch_threads:
            # torch's intra-op threads would compete with the physics threads for the same cores
            torch.set_num_threads(cfg.torch_threads)
        self.cfg = cfg
        self.robot = robot
        self.num_envs = int(num_envs)
        self.device = torch.device(device)
        self.seed = int(seed)
        self.dt = cfg.policy_dt
        self.decimation = cfg.sim.decimation
        self.max_episode_length = int(math.ceil(cfg.episode_length_s / self.dt))
        self.num_actions = robot.num_actions
        self.np_rng = np.random.default_rng(self.seed)
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(self.seed)

        # --- world: terrain, scene, backend
        self.terrain = Terrain(cfg.terrain)
        self.terrain_physics = terrain_physics(self.terrain, cfg.terrain.collision, cfg.terrain.course_margin)
        self.scene = build_scene(robot, self.terrain_physics, cfg.sim)
        self.model = self.scene.model
        self.backend = make_backend(cfg.sim.backend, self.model, self.num_envs, cfg.sim.num_threads, device=self.device)
        self.terrain_physics.bind(self.backend)
        self._resolve_model_ids()
        self._bind_state_views()
        self.domain_rand = DomainRandomizer(cfg.domain_rand, self.backend, robot.base_body, self.dt, seed=self.seed + 2)
        self.domain_rand.apply_startup()
        self.common_step_counter = 0  # policy steps since construction (push schedule)

        dev = self.device
        self.physical_grid = self.terrain.height_grid.to(dev)
        self.perceived_grid = self.physical_grid.copy()  # kept separate: perception may lag or differ
        self.obstacles = ObstacleOverlay(self.num_envs, dev)
        self._obstacle_half = np.tile(self.scene.obstacle_half_size, (self.num_envs, 1))  # per-sim box half sizes
        self.obstacle_lag_steps = int(math.ceil(cfg.late_obstacle.perception_lag_s / self.dt - 1e-9))
        self.actor_scanner = HeightScanner.from_cfg(cfg.heightmap.actor, dev)
        self.critic_scanner = HeightScanner.from_cfg(cfg.heightmap.critic, dev)
        self._actor_in_critic = self._subset_index()
        self._actor_block = self._subset_block(self._actor_in_critic)
        self._perceived_is_physical = True  # until set_perceived_grid replaces the perceived copy
        self.perception = Perception(cfg.perception, self.num_envs, (self.actor_scanner.nx, self.actor_scanner.ny),
                                     self.dt, dev, seed=self.seed + 1)

        # --- robot constants (action order)
        self.default_joint_pos = torch.tensor(robot.default_pos_array(), dtype=torch.float32, device=dev)
        self.kp = torch.tensor(robot.kp_array(), dtype=torch.float32, device=dev)
        self.action_scale = float(robot.action_scale)
        self._default_np = robot.default_pos_array()
        hard_limits = torch.tensor(self.model.jnt_range[self._joint_ids], dtype=torch.float32, device=dev)
        self.joint_pos_limits = soft_joint_pos_limits(hard_limits, cfg.rewards.soft_joint_pos_limit_factor)
        self.joint_vel_limits = soft_limits(torch.full((self.num_actions,), cfg.joint_vel_limit, device=dev),
                                            cfg.rewards.soft_joint_vel_limit_factor)
        torque_hard = torch.tensor(np.abs(self.model.actuator_forcerange[self._actuator_ids]).max(axis=1),
                                   dtype=torch.float32, device=dev)
        self.torque_limits = soft_limits(torque_hard, cfg.rewards.soft_torque_limit_factor)
        names = robot.joint_names
        self._group_ids = {k: torch.tensor([names.index(j) for j in getattr(robot, k)], dtype=torch.long, device=dev)
                           for k in ("arm_joints", "hip_joints", "waist_joints")}
        self.foot_body_mask = torch.tensor([b in robot.foot_bodies for b in robot.collision_bodies], device=dev)
        self._feet_in_collision = [robot.collision_bodies.index(b) for b in robot.foot_bodies]

        # --- components
        self.commands = GoalCommands(cfg.commands, self.num_envs, cfg.terrain.num_goals, self.dt, dev, self.generator)
        self.reward_computer = RewardComputer(robot.reward_weights, self.dt, cfg.rewards)
        self.air_time = FeetAirTime(self.num_envs, self.dt, dev)
        self.obs_builder = ObservationBuilder(cfg.observations, self.num_envs, self.num_actions,
                                              self.actor_scanner.num_points, self.critic_scanner.num_points,
                                              cfg.heightmap_enabled, dev, self.generator)
        self.metrics = EpisodeMetrics(self.num_envs, dev)
        self.num_obs = self.obs_builder.group_dim(cfg.observations.actor_groups)
        self.num_privileged_obs = self.obs_builder.group_dim(cfg.observations.critic_groups)

        # --- buffers
        n, a = self.num_envs, self.num_actions
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=dev)
        self.actions = torch.zeros(n, a, device=dev)
        self.last_actions = torch.zeros(n, a, device=dev)
        self.last_joint_vel = torch.zeros(n, a, device=dev)
        self.rew_buf = torch.zeros(n, device=dev)
        # per-term episode sums: one (terms, N) matrix, updated with one op per step; the dict holds its rows
        self._episode_sum_rows = torch.zeros(len(self.reward_computer.names), n, device=dev)
        self.episode_sums = dict(zip(self.reward_computer.names, self._episode_sum_rows.unbind(0)))
        self._episode_reward_keys = [f"Episode_Reward/{name}" for name in self.reward_computer.names]
        self.terrain_rows, self.terrain_cols = initial_tiles(n, cfg.terrain, self.generator, dev)
        self.terrain_levels_table = torch.tensor(self.terrain.levels, dtype=torch.float32, device=dev)
        self.goals_table = torch.tensor(self.terrain.goals, dtype=torch.float32, device=dev)
        self.spawn_table = torch.tensor(self.terrain.spawn_points, dtype=torch.float32, device=dev)
        self.floor_z = torch.zeros(n, device=dev)
        # per-robot time limit in policy steps, scaled to each episode's command (envs/commands.py);
        # max_episode_length is the longest any course and command can get
        self._min_episode_steps = self.max_episode_length
        self.episode_limit = torch.full((n,), self.max_episode_length, dtype=torch.long, device=dev)
        self._steps_run = torch.zeros(n, dtype=torch.long, device=dev)
        self.max_episode_length = self._longest_episode()
        self.curriculum_enabled = cfg.curriculum
        self.eval_tiles: tuple[torch.Tensor, torch.Tensor] | None = None
        self.sim_failures = 0  # unstable simulations reset so far
        self.successes = 0  # completed courses so far
        self._default_ctrl = torch.from_numpy(self._default_np).to(self._sim_device, self._t_ctrl.dtype)  # exact defaults
        self._gravity_dir = torch.tensor([0.0, 0.0, -1.0], device=dev).expand(n, 3)
        self.extras: dict = {}
        self._first_reset = True
        self.reset()

    def _longest_episode(self) -> int:
        """Policy steps of the longest episode: the longest course at the slowest command."""
        c = self.cfg.commands
        if c.episode_time_slack == 0.0:
            return self._min_episode_steps
        start = self.spawn_table[..., :2].reshape(-1, 1, 2)
        goals = self.goals_table.reshape(-1, self.goals_table.shape[-2], 2)
        length = torch.linalg.vector_norm(torch.diff(torch.cat([start, goals], dim=1), dim=1), dim=-1).sum(1).max()
        walk_steps = math.ceil(c.episode_time_slack * float(length) / c.lin_vel_range[0] / self.dt - 1e-6)
        return max(self._min_episode_steps, walk_steps + self.commands.hold_steps * self.commands.num_goals)

    # ------------------------------------------------------------------ model bookkeeping
    def _resolve_model_ids(self) -> None:
        m, robot = self.model, self.robot
        name2id = lambda kind, name: mujoco.mj_name2id(m, kind, name)  # noqa: E731

        def must(kind, name, what):
            i = name2id(kind, name)
            if i < 0:
                raise ValueError(f"robot model {robot.mjcf} has no {what} named {name!r}")
            return i

        base_jnt = 0
        if m.njnt == 0 or m.jnt_type[base_jnt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError("the robot's first joint must be its free base joint (docs/ARCHITECTURE.md)")
        self._joint_ids = np.array([must(mujoco.mjtObj.mjOBJ_JOINT, j, "joint") for j in robot.joint_names])
        qadr = m.jnt_qposadr[self._joint_ids]
        if not np.array_equal(qadr, 7 + np.arange(len(qadr))):
            raise ValueError("action joints must follow the free joint in joint_names order (qpos[7:7+A])")
        self._actuator_ids = np.array([must(mujoco.mjtObj.mjOBJ_ACTUATOR, j, "actuator") for j in robot.joint_names])
        if not np.array_equal(self._actuator_ids, np.arange(len(self._actuator_ids))) or m.nu != len(self._actuator_ids):
            raise ValueError("actuators must be exactly the action joints, in joint_names order")
        must(mujoco.mjtObj.mjOBJ_BODY, robot.base_body, "body")
        self._foot_bodies = np.array([must(mujoco.mjtObj.mjOBJ_BODY, b, "body") for b in robot.foot_bodies])
        self._knee_bodies = np.array([must(mujoco.mjtObj.mjOBJ_BODY, b, "body") for b in robot.knee_bodies])
        self._feet_knee_bodies = torch.from_numpy(np.concatenate([self._foot_bodies, self._knee_bodies])).long()
        self._sole_sites = np.array([[must(mujoco.mjtObj.mjOBJ_SITE, s, "site") for s in foot]
                                     for foot in robot.foot_sole_sites])
        self._sole_site_index = torch.from_numpy(self._sole_sites).long()  # (2, K), indexes site_xpos rows
        force_cols = []
        for body in robot.collision_bodies:
            sid = must(mujoco.mjtObj.mjOBJ_SENSOR, f"contact_{body}", "contact sensor")
            if m.sensor_dim[sid] != 4:
                raise ValueError(f"sensor contact_{body} must have 4 values (found, force xyz), has {m.sensor_dim[sid]}")
            adr = int(m.sensor_adr[sid])
            force_cols.append([adr + 1, adr + 2, adr + 3])
        self._force_cols = torch.tensor(force_cols, dtype=torch.long)  # (B, 3) columns of sensordata

    # ------------------------------------------------------------------ state
    def _bind_state_views(self) -> None:
        """Zero-copy torch views of the backend's live arrays (refreshed in place by every step/reset).

        The backend's outputs are read-only; torch cannot mark a tensor read-only, so the views are
        created once here (the env only reads them) instead of converting every step. They live on the
        backend's device (the host for mujoco_batch, the env's device for mjwarp).
        """
        b = self.backend
        self._t_qpos, self._t_qvel = b.tensor("qpos"), b.tensor("qvel")
        self._t_force = b.tensor("actuator_force")
        self._t_sensordata = b.tensor("sensordata")
        self._t_xpos, self._t_site_xpos = b.tensor("xpos"), b.tensor("site_xpos")
        self._t_ctrl = b.tensor("ctrl")  # writable: the PD targets go here
        self._t_mocap_pos, self._t_mocap_quat = b.tensor("mocap_pos"), b.tensor("mocap_quat")  # writable
        self._sim_device = self._t_qpos.device

    def _read_state(self) -> None:
        """All per-robot state of the current physics step as float32 torch tensors on `device`.

        Each backend array is copied once (to float32 on `device`; a copy even where it already is, as
        the backend overwrites its arrays in place); the named fields are views into the copy."""
        dev, f32, a = self.device, torch.float32, self.num_actions
        qpos = self._t_qpos[:, :7 + a].to(dev, f32, copy=True)
        qvel = self._t_qvel[:, :6 + a].to(dev, f32, copy=True)
        self.base_pos = qpos[:, 0:3]
        self.base_quat = qpos[:, 3:7]
        self.joint_pos = qpos[:, 7:7 + a]
        self.base_lin_vel_world = qvel[:, 0:3]
        self.base_ang_vel = qvel[:, 3:6]  # free joint: already in the body frame
        self.joint_vel = qvel[:, 6:6 + a]
        self.base_lin_vel = quat_rotate_inverse(self.base_quat, self.base_lin_vel_world)
        self.projected_gravity = quat_rotate_inverse(self.base_quat, self._gravity_dir)
        self.base_yaw = yaw_from_quat(self.base_quat)
        self.torques = self._t_force.to(dev, f32, copy=True)
        # MuJoCo's contact sensor (body1 = the link, netforce) reports, in the world frame, the force the
        # link exerts on what it touches; the force ON the link is its negative (support force: +z)
        self.contact_forces = self._t_sensordata[:, self._force_cols].to(dev, f32).neg_()  # (N, B, 3)
        feet_and_knees = self._t_xpos[:, self._feet_knee_bodies].to(dev, f32)  # (N, 4, 3): feet, then knees
        self.feet_pos = feet_and_knees[:, 0:2]
        self.knee_pos = feet_and_knees[:, 2:4]
        self.feet_sole_z = self._t_site_xpos[:, self._sole_site_index, 2].to(dev, f32)
        terrain_under = self._physical_heights(self.base_pos[:, None, :2])[:, 0]
        self.base_height = self.base_pos[:, 2] - terrain_under
        # the base_height REWARD's surface: a pit reads as the floor level the robot is crossing at
        # (above a gap the terrain under the pelvis is the pit floor 1.5-1.8 m down, and (h - h_target)^2
        # would punish every step of a gap crossing by ~2.8 x the weight); fall/gap terminations keep
        # `base_height` and `floor_z` as they are
        self.base_height_over_floor = self.base_pos[:, 2] - torch.maximum(terrain_under, self.floor_z)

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

    @property
    def terrain_levels(self) -> torch.Tensor:
        """(N,) normalised terrain level TL in [0, 1] of each robot's tile."""
        return self.terrain_levels_table[self.terrain_rows]

    def seed_everything(self, seed: int) -> None:
        """Reseed every generator the env draws from and start the next `reset()` afresh (initial
        tiles, no curriculum step): afterwards `reset()` and the steps that follow are a function of
        `seed` and the actions only. Startup domain randomisation (friction, mass, CoM) is kept."""
        self.seed = int(seed)
        self.np_rng = np.random.default_rng(self.seed)
        self.generator.manual_seed(self.seed)
        self.perception.generator.manual_seed(self.seed + 1)
        self.domain_rand.rng = np.random.default_rng(self.seed + 2)
        self.common_step_counter = 0
        if self.eval_tiles is None:
            self.terrain_rows, self.terrain_cols = initial_tiles(self.num_envs, self.cfg.terrain, self.generator,
                                                                 self.device)
        self._first_reset = True

    # ------------------------------------------------------------------ VecEnv API
    def get_observations(self) -> TensorDict:
        return self.obs_buf

    def reset(self) -> TensorDict:
        """Reset every robot; returns the observations."""
        self.reset_idx(torch.arange(self.num_envs, device=self.device))
        self._read_state()
        self.obs_buf = self._observations(torch.arange(self.num_envs, device=self.device))
        return self.obs_buf

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        if actions.shape != (self.num_envs, self.num_actions):
            raise ValueError(f"actions must be ({self.num_envs}, {self.num_actions}), got {tuple(actions.shape)}")
        actions = actions.to(self.device, torch.float32)
        finite = torch.isfinite(actions).all(dim=1)
        if not bool(finite.all()):
            bad = (~finite).nonzero(as_tuple=False).flatten().tolist()
            raise ValueError(f"actions of env(s) {bad} are NaN or infinite; the policy produced invalid actions")
        clip = self.cfg.clip_actions
        actions = torch.clamp(actions, -clip, clip)
        self.actions = actions
        targets = self.default_joint_pos + self.action_scale * actions
        self._t_ctrl.copy_(targets.detach())  # float32 -> the backend's float64 ctrl, in place
        self.common_step_counter += 1
        self.domain_rand.maybe_push(self.common_step_counter)
        self.backend.step(self.decimation)
        failed_np = self.backend.failed()
        failed = torch.from_numpy(failed_np).to(self.device)
        if failed_np.any():
            self._report_failures(failed_np)

        self._read_state()
        if failed_np.any():
            self._sanitise(failed)
        self.episode_length_buf += 1
        self._steps_run += 1  # steps this episode really ran (episode_length_buf may start part-way)
        self.obstacles.tick()
        reached = self.commands.update(self.base_pos[:, :2], self.base_yaw)

        # rewards
        joint_acc = (self.joint_vel - self.last_joint_vel) / self.dt
        feet_forces = self.contact_forces[:, self._feet_in_collision]
        contact = feet_in_contact(feet_forces, self.cfg.rewards.feet_contact_force_threshold)
        air_time, first_contact = self.air_time.update(contact)
        inputs = RewardInputs(
            base_lin_vel=self.base_lin_vel, base_lin_vel_world=self.base_lin_vel_world,
            base_ang_vel=self.base_ang_vel, projected_gravity=self.projected_gravity,
            base_height=self.base_height_over_floor, base_yaw=self.base_yaw,
            joint_pos=self.joint_pos, joint_vel=self.joint_vel, joint_acc=joint_acc, torques=self.torques,
            actions=self.actions, last_actions=self.last_actions, default_joint_pos=self.default_joint_pos,
            kp=self.kp, joint_pos_limits=self.joint_pos_limits, joint_vel_limits=self.joint_vel_limits,
            torque_limits=self.torque_limits, goal_dir=self.commands.target_dir,
            delta_yaw=self.commands.command[:, 0], command_vel=self.commands.lin_vel,
            contact_forces=self.contact_forces, foot_body_mask=self.foot_body_mask,
            feet_contact_forces=feet_forces, feet_air_time=air_time, first_contact=first_contact,
            feet_pos=self.feet_pos, knee_pos=self.knee_pos, feet_sole_z=self.feet_sole_z,
            arm_joint_ids=self._group_ids["arm_joints"], hip_joint_ids=self._group_ids["hip_joints"],
            waist_joint_ids=self._group_ids["waist_joints"], base_height_target=float(self.robot.base_height_target),
            min_feet_distance=float(self.robot.min_feet_distance), params=self.reward_computer.params,
        )
        rewards, per_term = self.reward_computer.compute(inputs)
        # the env fills RewardInputs the same way every step: its shapes are checked on the first step only
        self.reward_computer.validate_inputs = False
        rewards = torch.where(failed, torch.zeros_like(rewards), rewards)
        if per_term:
            terms = torch.stack(list(per_term.values()))  # (terms, N), in episode_sums order
            self._episode_sum_rows += terms.masked_fill_(failed, 0.0)
        self.rew_buf = rewards

        # terminations
        roll, pitch = roll_pitch_from_quat(self.base_quat)
        fails, parts = compute_failures(
            TerminationInputs(base_pos=self.base_pos, base_height=self.base_height, roll=roll, pitch=pitch,
                              floor_z=self.floor_z), self.cfg.termination)
        fails = fails | failed
        success = self.commands.course_complete() & ~fails
        timeouts = time_out(self.episode_length_buf, self.episode_limit) & ~fails & ~success
        dones = fails | success | timeouts

        collided = (torch.linalg.vector_norm(self.contact_forces, dim=-1) > self.cfg.rewards.collision_force_threshold)
        collided = (collided & ~self.foot_body_mask).any(dim=1)
        self.metrics.step(rewards, collided, torch.linalg.vector_norm(self.base_lin_vel_world[:, :2], dim=1), reached)

        self.extras = {
            # a finished course is bootstrapped like a time-out (Extreme Parkour): the episode stops
            # because the course ran out, not because the robot failed, so it keeps gamma * V(s)
            "time_outs": timeouts | success,
            "next_base_lin_vel": self.base_lin_vel.clone(),  # before any reset: the estimator target
            "terminations": parts,  # {fall, roll, pitch, gap}: (N,) bool, which failure ended an episode
            "success": success,
        }
        log = {"Parkour/terrain_level": self.terrain_levels.mean(),
               # share of steps whose regularisation sum the reward clip floored (envs/rewards/params.py)
               "Parkour/reward_clipped_share": self.reward_computer.last_clipped.float().mean()}
        done_ids = dones.nonzero(as_tuple=False).flatten()
        if len(done_ids) > 0:
            ep = self.metrics.finish(
                done_ids, goals_reached=self.commands.goal_idx[done_ids], num_goals=self.commands.num_goals,
                fell=fails[done_ids], success=success[done_ids], time_out=timeouts[done_ids],
                row=self.terrain_rows[done_ids], col=self.terrain_cols[done_ids],
                terrain_level=self.terrain_levels[done_ids])
            self.successes += int(success.sum())
            log["Parkour/goals_reached"] = ep["goals_fraction"].mean()
            log["Parkour/collision_ratio"] = ep["collision_ratio"].mean()
            log["Parkour/success_rate"] = ep["success"].float().mean()
            log["Parkour/fall_rate"] = ep["fell"].float().mean()
            ended = self._episode_sum_rows.index_select(1, done_ids).mean(dim=1) / self.cfg.episode_length_s
            log.update(zip(self._episode_reward_keys, ended.unbind(0)))
            self.extras["episode_metrics"] = ep
        log["Parkour/sim_failures"] = torch.tensor(float(self.sim_failures))
        self.extras["log"] = log

        self.last_actions = self.actions.clone()
        self.last_joint_vel = self.joint_vel.clone()
        if len(done_ids) > 0:
            self.reset_idx(done_ids)
            self._read_state()
        # update() above already computed c_t from these poses; only resets change them
        self.obs_buf = self._observations(done_ids, commands_current=len(done_ids) == 0)
        return self.obs_buf, self.rew_buf, dones.to(torch.long), self.extras

    # ------------------------------------------------------------------ resets
    def reset_idx(self, env_ids) -> None:
        """New episodes for `env_ids`: curriculum update, spawn on the tile, small noise around the default pose."""
        ids = _ids_tensor(env_ids, self.num_envs, self.device)
        if ids.numel() == 0:
            return
        if self.eval_tiles is not None:
            self.terrain_rows[ids] = self.eval_tiles[0][ids]
            self.terrain_cols[ids] = self.eval_tiles[1][ids]
        elif self.curriculum_enabled and not self._first_reset:
            # only robots whose episode ran at least one step are judged: a reset right after another
            # (env.reset() after an auto-reset, as gymnasium's loop does) has reached 0 goals by
            # construction and would otherwise move every robot one row down again
            ran = ids[self.episode_length_buf[ids] > 0]
            # judged on the goals the command allowed in the episode's time (envs/commands.py)
            # The time the episode had: its limit minus the steps it started at (rsl-rl's
            # init_at_random_ep_len starts episodes part-way; one cut to less than a goal's worth is not judged)
            had = self.episode_limit[ran] - (self.episode_length_buf[ran] - self._steps_run[ran])
            completion = self.commands.completion(ran, had)
            judged = ~torch.isnan(completion)
            ran, completion = ran[judged], completion[judged]
            self.terrain_rows[ran] = update_rows(self.terrain_rows[ran], completion, self.cfg.terrain, self.generator)
        rows, cols = self.terrain_rows[ids], self.terrain_cols[ids]
        goals = self.goals_table[rows, cols]  # (n, G, 2)
        spawn = self.spawn_table[rows, cols]  # (n, 3)
        qpos, qvel = self._initial_state(spawn.cpu().numpy().astype(np.float64), goals[:, 0].cpu().numpy())
        ids_np = ids.cpu().numpy()
        self.domain_rand.on_reset(ids_np)
        self.terrain_physics.place(ids_np, rows.cpu().numpy(), cols.cpu().numpy())  # before the reset's forward
        self.backend.reset(ids_np, qpos, qvel)
        self._t_ctrl[ids.to(self._sim_device)] = self._default_ctrl
        self.floor_z[ids] = spawn[:, 2]
        self.obstacles.clear(ids)
        self.commands.reset(ids, goals, torch.from_numpy(qpos[:, :2]).to(self.device, torch.float32))
        self.episode_limit[ids] = self.commands.episode_steps(ids, self._min_episode_steps)
        self.perception.reset(ids)
        self.air_time.reset(ids)
        self.actions[ids] = 0.0
        self.last_actions[ids] = 0.0
        self.last_joint_vel[ids] = torch.from_numpy(qvel[:, 6:6 + self.num_actions]).to(self.device, torch.float32)
        self.episode_length_buf[ids] = 0
        self._steps_run[ids] = 0
        self._episode_sum_rows[:, ids] = 0.0
        self.metrics.clear(ids)  # a reset outside step() (reset(), set_eval_mode) starts clean metrics too
        self._first_reset = False

    def _initial_state(self, spawn: np.ndarray, first_goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """qpos (n, nq), qvel (n, nv) at the spawn points, facing the first goal, with small noise."""
        c, rng, n = self.cfg.init_state, self.np_rng, len(spawn)
        a = self.num_actions
        qpos = np.zeros((n, self.model.nq))
        qvel = np.zeros((n, self.model.nv))
        xy = spawn[:, :2] + rng.uniform(-c.pos_noise_xy, c.pos_noise_xy, (n, 2))
        heading = np.arctan2(first_goal[:, 1] - xy[:, 1], first_goal[:, 0] - xy[:, 0])
        yaw = heading + rng.uniform(-c.yaw_noise, c.yaw_noise, n)
        qpos[:, 0:2] = xy
        qpos[:, 2] = spawn[:, 2] + self.robot.init_height + c.height_offset
        qpos[:, 3:7] = yaw_quat(yaw)
        qpos[:, 7:7 + a] = self._default_np + rng.uniform(-c.joint_pos_noise, c.joint_pos_noise, (n, a))
        qvel[:, 0:6] = rng.uniform(-c.base_vel_noise, c.base_vel_noise, (n, 6))
        qvel[:, 6:6 + a] = rng.uniform(-c.joint_vel_noise, c.joint_vel_noise, (n, a))
        return qpos, qvel

    def _report_failures(self, failed: np.ndarray) -> None:
        ids = np.flatnonzero(failed)
        self.sim_failures += len(ids)
        messages = self.backend.failure_messages()
        detail = "; ".join(f"env {i}: {messages.get(int(i), 'unstable')}" for i in ids[:8])
        more = f" (and {len(ids) - 8} more)" if len(ids) > 8 else ""
        warnings.warn(f"unstable simulation(s) {ids.tolist()} reset: {detail}{more}", RuntimeWarning, stacklevel=3)

    def _sanitise(self, failed: torch.Tensor) -> None:
        """Give failed robots finite state so rewards/observations stay finite until their reset."""
        for name in ("base_pos", "base_quat", "joint_pos", "base_lin_vel_world", "base_ang_vel", "joint_vel",
                     "base_lin_vel", "projected_gravity", "base_yaw", "torques", "contact_forces", "feet_pos",
                     "knee_pos", "feet_sole_z", "base_height", "base_height_over_floor"):
            value = getattr(self, name)
            setattr(self, name, torch.nan_to_num(value, nan=0.0, posinf=0.0, neginf=0.0))

    # ------------------------------------------------------------------ observations
    def _observations(self, reset_ids: torch.Tensor, commands_current: bool = False) -> TensorDict:
        """Observation groups of the current state; `commands_current`: c_t is already up to date."""
        actor, critic = self._heightmaps()
        if actor is not None:
            # the floor in the map's frame: what the 'zero' noise (sensor off) shows
            actor = self.perception.apply(actor, self.terrain_levels, floor=self.floor_z - self.base_pos[:, 2])
        command = self.commands.command if commands_current else \
            self.commands.compute(self.base_pos[:, :2], self.base_yaw)
        return self.obs_builder.build(
            command=command,
            dof_pos_rel=self.joint_pos - self.default_joint_pos, dof_vel=self.joint_vel,
            ang_vel=self.base_ang_vel, gravity=self.projected_gravity, last_action=self.last_actions,
            base_lin_vel=self.base_lin_vel, actor_heights=actor, critic_heights=critic, reset_ids=reset_ids)

    @property
    def obs_groups(self) -> dict[str, list[str]]:
        """The runner's `obs_groups` for this configuration: {"actor": [...], "critic": [...]}."""
        o = self.cfg.observations
        return {"actor": list(o.actor_groups), "critic": list(o.critic_groups)}

    def group_dim(self, groups) -> int:
        """Width of the concatenated observation `groups` (unknown names raise, naming the valid ones)."""
        return self.obs_builder.group_dim(groups)

    # ------------------------------------------------------------------ late obstacles
    def drop_obstacle(self, env_ids, distance_ahead: float | None = None, size=None) -> None:
        """Place each robot's `dynamic_obstacle` box `distance_ahead` m in front of it, facing it.

        The physics and the physical heights have it at once; the perceived map only after
        `late_obstacle.perception_lag_s`. `size` (3,) full extents in m overrides the scene's box size.
        """
        ids = _ids_tensor(env_ids, self.num_envs, self.device)
        if ids.numel() == 0:
            return
        dist = self.cfg.late_obstacle.default_distance_ahead if distance_ahead is None else float(distance_ahead)
        if size is None:
            half = np.asarray(self.scene.obstacle_half_size, dtype=np.float64)
        else:
            size = np.asarray(size, dtype=np.float64).reshape(-1)
            if size.shape != (3,) or (size <= 0).any():
                raise ValueError(f"obstacle size must be 3 positive full extents (m), got {size.tolist()}")
            half = size / 2
        ids_np = ids.cpu().numpy()
        resize = ids_np[~np.isclose(self._obstacle_half[ids_np], half).all(axis=1)]
        if resize.size:  # a sim whose box has another size (from an earlier drop) gets this one
            self._set_obstacle_size(resize, half)
            self._obstacle_half[resize] = half
        yaw = self.base_yaw[ids]
        n = len(ids)
        center_xy = self.base_pos[ids, :2] + dist * torch.stack([torch.cos(yaw), torch.sin(yaw)], dim=1)
        ground = self.physical_grid.sample(center_xy)
        half_t = torch.tensor(half, dtype=torch.float32, device=self.device).expand(n, 3)
        center = torch.cat([center_xy, (ground + half_t[:, 2])[:, None]], dim=1)
        mocap = self.scene.obstacle_mocap_id
        sim_ids = ids.to(self._sim_device)
        self._t_mocap_pos[sim_ids, mocap] = center.to(self._sim_device, self._t_mocap_pos.dtype)
        quat = torch.from_numpy(yaw_quat(yaw.cpu().double().numpy()))
        self._t_mocap_quat[sim_ids, mocap] = quat.to(self._sim_device, self._t_mocap_quat.dtype)
        self.obstacles.place(ids, center, half_t, yaw)

    def _set_obstacle_size(self, ids: np.ndarray, half: np.ndarray) -> None:
        g = self.scene.obstacle_geom_id
        size = np.array(self.backend.model_field("geom_size")[ids])
        size[:, g] = half
        self.backend.set_model_field("geom_size", size, ids)
        rbound = np.array(self.backend.model_field("geom_rbound")[ids])
        rbound[:, g] = np.linalg.norm(half)
        self.backend.set_model_field("geom_rbound", rbound, ids)
        aabb = np.array(self.backend.model_field("geom_aabb")[ids])
        aabb[:, g, 3:] = half
        self.backend.set_model_field("geom_aabb", aabb, ids)

    def place_robots(self, env_ids, xy, yaw=None) -> None:
        """Put robots `env_ids` at world `xy` (n, 2), heading `yaw` (n,) (default: towards their current
        goal), in the default pose at standing height above their course's floor, at rest; their
        course, goal index and episode counters are kept (scripted scenarios, tests, evaluation)."""
        ids = _ids_tensor(env_ids, self.num_envs, self.device)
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

    # ------------------------------------------------------------------ evaluation hooks
    def set_eval_mode(self, level: float = 1.0, terrain_type: str | None = None, record_episodes: bool = True) -> None:
        """Fix every robot on the row nearest `level` (TL in [0, 1]) and columns of `terrain_type`
        (all columns when None), turn the curriculum off, record per-episode metrics, reset all."""
        if not 0.0 <= float(level) <= 1.0:
            raise ValueError(f"level must be a terrain level in [0, 1], got {level}")
        row = int(np.argmin(np.abs(self.terrain.levels - float(level))))
        types = self.terrain.col_types
        if terrain_type is None:
            cols = np.arange(len(types))
        else:
            cols = np.array([c for c, t in enumerate(types) if t == terrain_type])
            if cols.size == 0:
                raise ValueError(f"terrain type {terrain_type!r} has no column in this terrain; "
                                 f"available types: {sorted(set(types))}")
        env_cols = torch.tensor(cols[np.arange(self.num_envs) % cols.size], dtype=torch.long, device=self.device)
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

    def close(self) -> None:
        """Nothing to release explicitly (the batch frees itself); present for API symmetry."""
