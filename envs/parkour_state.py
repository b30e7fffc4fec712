"""How `ParkourEnv` reads the simulation: model ids, zero-copy views of the backend, the per-step state.

`_read_state` copies each backend array once per step (float32, on the env's device) and exposes the
legged_gym-named fields (`base_pos`, `base_quat`, `joint_pos`, `base_lin_vel`, `projected_gravity`,
`contact_forces`, `feet_pos`, ...) as views into those copies; `_sanitise` makes an unstable robot's
state finite until its reset. Also the quaternion helpers the env uses.

A mixin rather than a helper object: every other part of the env (rewards, terminations,
observations, bench/env_throughput.py's section timer) reads these fields from the env itself.
It reads `model`, `robot`, `backend`, `device`, `num_actions`, `floor_z`, `_gravity_dir` and
`_physical_heights` (envs/parkour_heightmaps.py).
"""
from __future__ import annotations

import warnings

import numpy as np
import torch

import mujoco

from envs.sensors.heightmap import yaw_from_quat


def quat_rotate_inverse(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate world vectors v (N, 3) into the frame of unit quaternions q (N, 4), (w, x, y, z)."""
    w, xyz = q[:, 0:1], q[:, 1:4]
    t = 2.0 * torch.cross(xyz, v, dim=1)
    return v - w * t + torch.cross(xyz, t, dim=1)


def yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """(n,) yaw -> (n, 4) (w, x, y, z) rotations about +z."""
    return np.stack([np.cos(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2)], axis=1)


class StateMixin:
    """Model ids, backend views and the per-step state read of `ParkourEnv`."""

    def _resolve_model_ids(self) -> None:
        """The robot's joint, actuator, body, site and contact-sensor ids; checks the layout the env relies on."""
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
        self.feet_sole_pos = self._t_site_xpos[:, self._sole_site_index].to(dev, f32)  # (N, 2, K, 3)
        self.feet_sole_z = self.feet_sole_pos[..., 2]
        terrain_under = self._physical_heights(self.base_pos[:, None, :2])[:, 0]
        self.base_height = self.base_pos[:, 2] - terrain_under
        # the base_height REWARD's surface: a pit reads as the floor level the robot is crossing at
        # (above a gap the terrain under the pelvis is the pit floor 1.5-1.8 m down, and (h - h_target)^2
        # would punish every step of a gap crossing by ~2.8 x the weight); fall/gap terminations keep
        # `base_height` and `floor_z` as they are
        self.base_height_over_floor = self.base_pos[:, 2] - torch.maximum(terrain_under, self.floor_z)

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
                     "knee_pos", "feet_sole_pos", "feet_sole_z", "base_height", "base_height_over_floor"):
            value = getattr(self, name)
            setattr(self, name, torch.nan_to_num(value, nan=0.0, posinf=0.0, neginf=0.0))
