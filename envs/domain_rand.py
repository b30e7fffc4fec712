"""Per-simulation domain randomisation over a `SimBackend` (friction, base mass and CoM, motor strength,
pushes), drawn from one seeded generator so that the same seed gives the same draws.

When each is drawn follows legged_gym / Extreme Parkour: friction, added base mass and CoM shift once
at construction (`apply_startup`), motor strength again whenever a robot resets (`on_reset`), pushes
every `push_interval_s` for all robots at once (`maybe_push`). The draws are kept as attributes
(`friction`, `added_mass`, `com_shift`, `motor_strength`) for privileged observations and logging.
"""
from __future__ import annotations

import mujoco
import numpy as np

from envs.backend.base import SimBackend
from envs.sim_config import DomainRandCfg


def position_actuator_ids(model: mujoco.MjModel) -> np.ndarray:
    """Ids of MuJoCo `position` actuators: fixed gain kp = gainprm[0], affine bias [0, -kp, -kv]."""
    fixed = model.actuator_gaintype == mujoco.mjtGain.mjGAIN_FIXED
    affine = model.actuator_biastype == mujoco.mjtBias.mjBIAS_AFFINE
    kp_matches = np.isclose(model.actuator_biasprm[:, 1], -model.actuator_gainprm[:, 0])
    return np.flatnonzero(fixed & affine & kp_matches)


class DomainRandomizer:
    """Draws and writes the randomised model fields of every simulation of `backend`."""

    def __init__(self, cfg: DomainRandCfg, backend: SimBackend, base_body: str, policy_dt: float, seed: int):
        self.cfg = cfg
        self.backend = backend
        self.rng = np.random.default_rng(seed)
        model = backend.model
        self.base_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, base_body)
        if self.base_id < 0:
            raise ValueError(f"base body {base_body!r} not in the model")
        n = backend.num_envs
        self.actuators = position_actuator_ids(model)
        if cfg.randomize_motor_strength:
            if self.actuators.size != model.nu:
                others = sorted(set(range(model.nu)) - set(self.actuators.tolist()))
                raise ValueError(
                    f"motor-strength randomisation needs position actuators (gainprm[0]=kp, biasprm=[0,-kp,-kv]); "
                    f"actuators {[model.actuator(i).name for i in others]} are not"
                )
            if (model.actuator_biasprm[self.actuators, 2] > 0).any():
                raise ValueError("position actuators must give kv (biasprm[2] = -kv <= 0), not a dampratio")
        self._kp = model.actuator_gainprm[self.actuators, 0].copy()
        self._kv = -model.actuator_biasprm[self.actuators, 2].copy()
        self._nominal_mass = float(model.body_mass[self.base_id])
        if cfg.randomize_base_mass and self._nominal_mass + cfg.added_mass_range[0] <= 0:
            raise ValueError(
                f"added_mass_range {list(cfg.added_mass_range)} would make the base mass "
                f"({self._nominal_mass:.3f} kg) non-positive"
            )
        self._nominal_ipos = model.body_ipos[self.base_id].copy()
        self.push_interval_steps = max(1, int(round(cfg.push_interval_s / policy_dt)))
        # the draws (nominal values where disabled)
        self.friction = np.broadcast_to(model.geom_friction[:, 0], (n, model.ngeom)).copy()  # (N, ngeom) sliding
        self.added_mass = np.zeros(n)
        self.com_shift = np.zeros((n, 3))
        self.motor_strength = np.ones((n, self.actuators.size))

    # -- when ---------------------------------------------------------------------------------
    def apply_startup(self) -> None:
        """Draw and write every enabled randomisation for all simulations (call once, at construction)."""
        n = self.backend.num_envs
        cfg = self.cfg
        if cfg.randomize_friction:
            self.friction[:] = self.rng.uniform(*cfg.friction_range, size=(n, 1))
            self._write_friction()
        if cfg.randomize_base_mass:
            self.added_mass = self.rng.uniform(*cfg.added_mass_range, size=n)
            self._write_mass()
        if cfg.randomize_base_com:
            self.com_shift = self.rng.uniform(*cfg.base_com_shift_range, size=(n, 3))
            self._write_com()
        if cfg.randomize_motor_strength:
            self._draw_motor_strength(np.arange(n))

    def on_reset(self, ids: np.ndarray) -> None:
        """Redraw what legged_gym redraws when robots `ids` reset (motor strength, if configured)."""
        ids = np.sort(np.asarray(ids, dtype=np.int64))
        if ids.size and self.cfg.randomize_motor_strength and self.cfg.motor_strength_on_reset:
            self._draw_motor_strength(ids)

    def maybe_push(self, step_count: int) -> np.ndarray | None:
        """Every `push_interval_steps` policy steps (not at step 0), add a random horizontal velocity
        in [-max_push_vel_xy, max_push_vel_xy] to every robot's base; returns the (N, 3) pushes or None."""
        if not self.cfg.push_robots or step_count <= 0 or step_count % self.push_interval_steps:
            return None
        n = self.backend.num_envs
        dvel = np.zeros((n, 3))
        dvel[:, :2] = self.rng.uniform(-self.cfg.max_push_vel_xy, self.cfg.max_push_vel_xy, size=(n, 2))
        self.backend.push(np.arange(n), dvel)
        return dvel

    # -- what ---------------------------------------------------------------------------------
    def _write_friction(self) -> None:
        # MuJoCo takes the larger friction of a contact's two geoms: writing the draw to every geom of
        # the simulation makes it the sliding friction of every robot-terrain contact there
        values = self.backend.model_field("geom_friction").copy()
        values[:, :, 0] = self.friction
        self.backend.set_model_field("geom_friction", values)

    def _write_mass(self) -> None:
        values = self.backend.model_field("body_mass").copy()
        values[:, self.base_id] = self._nominal_mass + self.added_mass
        self.backend.set_model_field("body_mass", values)

    def _write_com(self) -> None:
        values = self.backend.model_field("body_ipos").copy()
        values[:, self.base_id] = self._nominal_ipos + self.com_shift
        self.backend.set_model_field("body_ipos", values)

    def _draw_motor_strength(self, ids: np.ndarray) -> None:
        lo, hi = self.cfg.motor_strength_range
        self.motor_strength[ids] = self.rng.uniform(lo, hi, size=(ids.size, self.actuators.size))
        scale = self.motor_strength[ids]
        kp, kv = self._kp * scale, self._kv * scale
        gain = self.backend.model_field("actuator_gainprm")[ids].copy()
        bias = self.backend.model_field("actuator_biasprm")[ids].copy()
        gain[:, self.actuators, 0] = kp
        bias[:, self.actuators, 1] = -kp
        bias[:, self.actuators, 2] = -kv
        self.backend.set_model_field("actuator_gainprm", gain, ids)
        self.backend.set_model_field("actuator_biasprm", bias, ids)
