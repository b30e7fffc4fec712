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

This file holds construction, `step`, `reset` and the observations; the rest of the class comes from
one mixin per responsibility, each a module beside this one (mixins, not helper objects, because the
legged_gym API keeps the state on the env: `env.base_pos`, `env.physical_grid`, `env.reset_idx`, ...
are read, wrapped and overridden there by tests, tools, bench/ and envs/gym_env.py):
- envs/parkour_state.py (`StateMixin`): model ids, zero-copy backend views, the per-step state read;
- envs/parkour_heightmaps.py (`HeightmapsMixin`): physical/perceived heights, actor and critic maps;
- envs/late_obstacles.py (`LateObstacleMixin`, `ObstacleOverlay`): `drop_obstacle` and its bookkeeping;
- envs/parkour_resets.py (`ResetsMixin`): `reset_idx`, initial states, episode limits, `seed_everything`;
- envs/parkour_eval.py (`EvalHooksMixin`): `set_eval_mode`, `clear_eval_mode`, `place_robots`, metrics.

Randomness: a numpy Generator (spawn noise) and torch Generators (commands, observation noise,
curriculum, perception, domain randomisation), all from `seed`, no global RNG; the same seed gives
the same rollout. The terrain itself comes from `cfg.terrain.seed` (one world, many robot seeds).
"""
from __future__ import annotations

import math

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from envs.backend import make_backend
from envs.commands import GoalCommands
from envs.config import EnvCfg
from envs.domain_rand import DomainRandomizer
from envs.episode_log import failure_cause_entries, level_per_type_entries, per_type_entries
from envs.episode_metrics import EpisodeMetrics
from envs.late_obstacles import LateObstacleMixin
from envs.observations import ObservationBuilder
from envs.parkour_eval import EvalHooksMixin
from envs.parkour_heightmaps import HeightmapsMixin
from envs.parkour_resets import ResetsMixin
from envs.parkour_state import StateMixin, quat_rotate_inverse, yaw_quat  # noqa: F401  (importable here as before)
from envs.perception.perception import Perception
from envs.rewards import FeetAirTime, RewardComputer, RewardInputs, feet_in_contact, soft_joint_pos_limits, soft_limits
from envs.rewards.regularisation_curriculum import RegularisationCurriculum
from envs.scene import build_scene
from envs.terminations import TerminationInputs, compute_failures, roll_pitch_from_quat, time_out
from envs.terrain import Terrain, initial_tiles
from envs.terrain.course_boxes import terrain_physics
from robots.robot_cfg import RobotCfg


class ParkourEnv(StateMixin, HeightmapsMixin, LateObstacleMixin, ResetsMixin, EvalHooksMixin, VecEnv):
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
        self._init_heightmaps()  # physical and perceived grids, actor and critic scanners
        self._init_late_obstacles()  # the per-robot obstacle overlay, box sizes, perception lag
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
        self._init_edge_band("feet_edge" in self.reward_computer.names)
        reg_cfg = cfg.rewards.regularisation_curriculum
        self.reg_curriculum = RegularisationCurriculum(reg_cfg, self.dt) if reg_cfg.enabled else None
        if self.reg_curriculum is not None:
            self.reward_computer.regularisation_scale = self.reg_curriculum.scale
        # row of the goal-velocity term in the episode sums: the tracking the command curriculum judges
        names = self.reward_computer.names
        self._tracking_row = names.index("tracking_goal_vel") if "tracking_goal_vel" in names else None
        if self.commands.curriculum is not None and self._tracking_row is None:
            raise ValueError("commands.curriculum judges the goal-velocity tracking, but the robot's reward_weights "
                             "give tracking_goal_vel weight 0; give it a weight or set commands.curriculum.enabled: "
                             "false")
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
        self._no_tracking = torch.zeros(0, device=dev)
        self.terrain_rows, self.terrain_cols = initial_tiles(n, cfg.terrain, self.generator, dev)
        self.terrain_levels_table = torch.tensor(self.terrain.levels, dtype=torch.float32, device=dev)
        self._col_type_names = list(dict.fromkeys(self.terrain.col_types))  # the grid's types, column order
        self._col_type_ids = torch.tensor([self._col_type_names.index(k) for k in self.terrain.col_types], device=dev)
        self._judged_cols = self._curriculum_columns()
        self.goals_table = torch.tensor(self.terrain.goals, dtype=torch.float32, device=dev)
        self.spawn_table = torch.tensor(self.terrain.spawn_points, dtype=torch.float32, device=dev)
        self.floor_z = torch.zeros(n, device=dev)
        self._init_episode_limits()  # episode_limit (per robot), max_episode_length (the longest)
        self.curriculum_enabled = cfg.curriculum
        self.eval_tiles: tuple[torch.Tensor, torch.Tensor] | None = None
        self.sim_failures = 0  # unstable simulations reset so far
        self.successes = 0  # completed courses so far
        self._default_ctrl = torch.from_numpy(self._default_np).to(self._sim_device, self._t_ctrl.dtype)  # exact defaults
        self._gravity_dir = torch.tensor([0.0, 0.0, -1.0], device=dev).expand(n, 3)
        self.extras: dict = {}
        self._first_reset = True
        self.reset()

    @property
    def terrain_levels(self) -> torch.Tensor:
        """(N,) normalised terrain level TL in [0, 1] of each robot's tile."""
        return self.terrain_levels_table[self.terrain_rows]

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

        # terminations first: the `termination` reward term reads them
        roll, pitch = roll_pitch_from_quat(self.base_quat)
        fails, parts = compute_failures(
            TerminationInputs(base_pos=self.base_pos, base_height=self.base_height, roll=roll, pitch=pitch,
                              floor_z=self.floor_z), self.cfg.termination)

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
            min_feet_distance=float(self.robot.min_feet_distance), terminated=fails,
            feet_sole_on_edge=self._feet_sole_on_edge(),
            params=self.reward_computer.params,
        )
        rewards, per_term = self.reward_computer.compute(inputs)
        # the env fills RewardInputs the same way every step: its shapes are checked on the first step only
        self.reward_computer.validate_inputs = False
        if self.reg_curriculum is not None:  # judged on this step's floor; the scale weights the next step on
            self.reg_curriculum.step(self.reward_computer.last_below_floor)
            self.reward_computer.regularisation_scale = self.reg_curriculum.scale
        rewards = torch.where(failed, torch.zeros_like(rewards), rewards)
        if per_term:
            terms = torch.stack(list(per_term.values()))  # (terms, N), in episode_sums order
            self._episode_sum_rows += terms.masked_fill_(failed, 0.0)
        self.rew_buf = rewards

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
               "Parkour/reward_clipped_share": self.reward_computer.last_clipped.float().mean(),
               # share of steps whose (scaled) regularisation lies below that floor, whatever the clip
               "Parkour/regularisation_below_floor_share": self.reward_computer.last_below_floor.float().mean()}
        if self.reg_curriculum is not None:
            log["Parkour/regularisation_scale"] = torch.tensor(self.reg_curriculum.scale)
        log.update(level_per_type_entries(self._col_type_ids[self.terrain_cols], self._col_type_names,
                                          self.terrain_levels))
        done_ids = dones.nonzero(as_tuple=False).flatten()
        if len(done_ids) > 0:
            ep = self.metrics.finish(
                done_ids, goals_reached=self.commands.goal_idx[done_ids], num_goals=self.commands.num_goals,
                fell=fails[done_ids], success=success[done_ids], time_out=timeouts[done_ids],
                row=self.terrain_rows[done_ids], col=self.terrain_cols[done_ids],
                terrain_level=self.terrain_levels[done_ids])
            self.successes += int(success.sum())
            log["Parkour/goals_reached"] = ep["goals_fraction"].mean()
            # which challenge holds robots back, and how they fail (envs/episode_log.py)
            log.update(per_type_entries(self._col_type_ids[self.terrain_cols[done_ids]], self._col_type_names,
                                        ep["goals_fraction"], ep["fell"]))
            log.update(failure_cause_entries(parts, done_ids))
            log["Parkour/collision_ratio"] = ep["collision_ratio"].mean()
            log["Parkour/success_rate"] = ep["success"].float().mean()
            log["Parkour/fall_rate"] = ep["fell"].float().mean()
            # m/s, horizontal base speed over the episode: tells a robot that walks from one that stands
            log["Parkour/mean_velocity"] = ep["mean_velocity"].float().mean()
            ended = self._episode_sum_rows.index_select(1, done_ids).mean(dim=1) / self.cfg.episode_length_s
            log.update(zip(self._episode_reward_keys, ended.unbind(0)))
            self.extras["episode_metrics"] = ep
            if self._tracking_row is not None:
                tracking = self._episode_tracking(done_ids, ep["episode_steps"])
                log["Parkour/goal_vel_tracking"] = tracking.mean()
        if self.commands.curriculum is not None:
            if len(done_ids):
                self.commands.curriculum.step(tracking, self._judged_cols[self.terrain_cols[done_ids]])
            else:
                self.commands.curriculum.step(self._no_tracking)
            log["Parkour/command_lin_vel_max"] = torch.tensor(self.commands.speed_range[1])
            if not math.isnan(self.commands.curriculum.last_tracking):  # the last judged window's mean
                log["Parkour/command_curriculum_tracking"] = torch.tensor(self.commands.curriculum.last_tracking)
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

    def _curriculum_columns(self) -> torch.Tensor:
        """(cols,) bool: the courses whose episodes the command curriculum judges (`judge_on`)."""
        c = self.cfg.commands.curriculum
        flat = torch.tensor([k == "flat" for k in self.terrain.col_types], device=self.device)
        if not c.enabled or c.judge_on == "all":
            return torch.ones_like(flat)
        if not bool(flat.any()):
            raise ValueError("commands.curriculum.judge_on: flat needs flat courses, but the terrain has none "
                             f"(its types: {sorted(set(self.terrain.col_types))}); give terrain_proportions.flat a "
                             "share or set judge_on: all")
        return flat

    def _episode_tracking(self, ids: torch.Tensor, steps: torch.Tensor) -> torch.Tensor:
        """(k,) episode mean of min(<d, v>, v_c) / v_c of the robots `ids` whose episodes just ended."""
        scale = self.reward_computer.scales["tracking_goal_vel"]
        return self._episode_sum_rows[self._tracking_row, ids] / (scale * steps.float().clamp_min(1.0))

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

    def close(self) -> None:
        """Nothing to release explicitly (the batch frees itself); present for API symmetry."""
