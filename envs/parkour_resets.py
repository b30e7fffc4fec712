"""New episodes of `ParkourEnv`: per-robot time limits, curriculum step, initial state, reseeding.

Each robot's time limit is scaled to its command (`episode_limit`, envs/commands.py); the curriculum
moves a robot's row on the goals its command allowed in the episode's time (envs/terrain/curriculum.py).

A mixin rather than a helper object: a reset writes most of the env's buffers and components
(backend, commands, perception, obstacles, metrics), and `reset_idx` is the legged_gym method that
subclasses (envs/gym_env.py) and bench/env_throughput.py wrap on the env.
It reads `cfg`, `robot`, `model`, `commands`, `backend`, the terrain tables and the env's buffers;
`_init_episode_limits` sets `_min_episode_steps`, `episode_limit`, `_steps_run`, `max_episode_length`.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from envs.parkour_state import yaw_quat
from envs.terrain import initial_tiles, update_rows


def ids_tensor(env_ids, num_envs: int, device) -> torch.Tensor:
    """`env_ids` (indices or a bool mask) as a flat long tensor; ids outside [0, num_envs) raise."""
    ids = torch.as_tensor(env_ids, device=device)
    if ids.dtype == torch.bool:
        ids = ids.nonzero(as_tuple=False).flatten()
    ids = ids.long().flatten()
    if ids.numel() and (int(ids.min()) < 0 or int(ids.max()) >= num_envs):
        raise ValueError(f"env ids must lie in [0, {num_envs}), got {ids.tolist()}")
    return ids


class ResetsMixin:
    """`reset_idx`, initial states, episode limits and `seed_everything` of `ParkourEnv`."""

    def _init_episode_limits(self) -> None:
        """Per-robot time limits, in policy steps, scaled to each episode's command (envs/commands.py);
        `max_episode_length` becomes the longest any course and command can get."""
        n, dev = self.num_envs, self.device
        self._min_episode_steps = self.max_episode_length
        self.episode_limit = torch.full((n,), self.max_episode_length, dtype=torch.long, device=dev)
        self._steps_run = torch.zeros(n, dtype=torch.long, device=dev)
        self.max_episode_length = self._longest_episode()

    def _longest_episode(self) -> int:
        """Policy steps of the longest episode: the longest course at the slowest command."""
        c = self.cfg.commands
        if c.episode_time_slack == 0.0:
            return self._min_episode_steps
        start = self.spawn_table[..., :2].reshape(-1, 1, 2)
        goals = self.goals_table.reshape(-1, self.goals_table.shape[-2], 2)
        length = torch.linalg.vector_norm(torch.diff(torch.cat([start, goals], dim=1), dim=1), dim=-1).sum(1).max()
        walk_steps = math.ceil(c.episode_time_slack * float(length) / self.commands.lowest_speed / self.dt - 1e-6)
        return max(self._min_episode_steps, walk_steps + self.commands.hold_steps * self.commands.num_goals)

    def reset_idx(self, env_ids) -> None:
        """New episodes for `env_ids`: curriculum update, spawn on the tile, small noise around the default pose."""
        ids = ids_tensor(env_ids, self.num_envs, self.device)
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

    def curriculum_state(self) -> dict:
        """What checkpoints carry of the env's learning progress: the command and regularisation curricula's
        and, while the terrain curriculum runs, every robot's terrain row (a resumed run would otherwise start
        again from rows 0..max_init_level)."""
        state = {}
        if self.commands.curriculum is not None:
            state["command_curriculum"] = self.commands.curriculum.state_dict()
        if self.reg_curriculum is not None:
            state["regularisation_curriculum"] = self.reg_curriculum.state_dict()
        if self.curriculum_enabled and self.eval_tiles is None:
            state["terrain_rows"] = self.terrain_rows.tolist()
            state["terrain_num_rows"] = self.cfg.terrain.num_rows
        return state

    def load_curriculum_state(self, state: dict) -> list[str]:
        """Restore `curriculum_state()` (a resumed run); returns notes for the console on what could not be
        restored as saved. The command progress is ignored by a run with that curriculum switched off (one
        switched on without a saved progress starts at 0; the regularisation scale likewise, at its initial
        scale). Terrain rows: restored robot by robot for the same number of robots, drawn from the saved
        rows for another number, not restored for a grid of another number of rows; then every robot starts
        a new episode on its row (no curriculum step)."""
        notes = []
        if "command_curriculum" in state and self.commands.curriculum is not None:
            self.commands.curriculum.load_state_dict(state["command_curriculum"])
        if "regularisation_curriculum" in state and self.reg_curriculum is not None:
            note = self.reg_curriculum.load_state_dict(state["regularisation_curriculum"])
            if note:
                notes.append(note)
            self.reward_computer.regularisation_scale = self.reg_curriculum.scale
        saved = state.get("terrain_rows")
        if saved is not None and self.curriculum_enabled and self.eval_tiles is None:
            rows = torch.as_tensor(saved, dtype=torch.long, device=self.device)
            if int(state.get("terrain_num_rows", -1)) != self.cfg.terrain.num_rows:
                notes.append(f"terrain rows not restored: the checkpoint's grid has {state.get('terrain_num_rows')} "
                             f"rows, this one {self.cfg.terrain.num_rows}")
                return notes
            if len(rows) != self.num_envs:
                pick = torch.randint(0, len(rows), (self.num_envs,), generator=self.generator,
                                     device=self.generator.device).to(self.device)
                notes.append(f"terrain rows of {self.num_envs} robots drawn from the checkpoint's {len(rows)}")
                rows = rows[pick]
            self.terrain_rows = rows.clamp(0, self.cfg.terrain.num_rows - 1)
            self._first_reset = True  # the reset below places robots on their rows without a curriculum step
            self.reset()
        return notes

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
