"""`SimBackend`: the narrow interface between the environment and whatever steps the physics.

The environment (observations, rewards, terrain, resets) talks to the simulator only through this
class, so a GPU backend (MuJoCo Warp) can replace the CPU batch without touching those layers.

Array conventions (every backend):
- Arrays have the batch first: `(num_envs, ...)`. The CPU backend's are numpy float64; MuJoCo Warp's
  (envs/backend/mjwarp.py) are float32, numpy views on its CPU device and torch tensors on a GPU.
  `tensor(name)` gives a zero-copy torch view of any state or output array on every backend: the env
  binds those once (ParkourEnv._bind_state_views) and writes through them, so the same env code runs
  on either backend and device.
- State arrays `qpos, qvel, ctrl, mocap_pos, mocap_quat` are writable *live views*: a write is the
  simulation's state at its next `step`. Writing `qpos`/`qvel` directly does not refresh the derived
  outputs; use `reset` for that.
- Outputs `xpos, xquat, site_xpos, sensordata, actuator_force` (and any name passed to `output`) are
  read-only arrays that the backend *overwrites in place* after every `step`/`reset`. Keep a reference
  and read it after each call; `.copy()` it when a value must survive the next call (for example the
  pre-reset state the velocity estimator needs).
- After `step(nstep)`: positions and velocities (`qpos`, `qvel`, `xpos`, `xquat`, `site_xpos`, position-
  and velocity-stage sensors) describe the new state. Acceleration-stage quantities (contact-force
  sensors, `actuator_force`) are the ones that acted during the last substep, as in legged_gym;
  after `reset` they are zero for the reset simulations until their next `step`.
"""
from __future__ import annotations

import abc
import warnings
from typing import NamedTuple

import mujoco
import numpy as np
import torch

# MjData outputs every backend refreshes after each call; the env reads these.
DEFAULT_OUTPUTS = ("xpos", "xquat", "site_xpos", "sensordata", "actuator_force")
# the writable state fields (the properties below); everything else is an output
STATE_FIELDS = ("qpos", "qvel", "ctrl", "mocap_pos", "mocap_quat")


class StaticBoxes(NamedTuple):
    """The checked arguments of a `place_static_boxes` call, rows sorted by simulation id."""

    rows: np.ndarray  # (n,) sorted simulation ids
    body_ids: np.ndarray  # (B,) the distinct bodies holding the boxes
    geoms: np.ndarray  # (K,) the box geoms
    pos: np.ndarray  # (n, K, 3) world centres
    aabb: np.ndarray  # (n, K, 6) geom_aabb: centre offset 0, then the half sizes
    # (model field, geom ids, (n, K, ...) values) that every backend writes
    fields: tuple[tuple[str, np.ndarray, np.ndarray], ...]


class SimBackend(abc.ABC):
    """A batch of `num_envs` simulations of one compiled MjModel."""

    # True for backends that live on the env's torch device (make_backend passes it as `device`)
    follows_env_device = False

    # -- sizes and the host model ------------------------------------------------------------------
    @property
    @abc.abstractmethod
    def num_envs(self) -> int:
        """Number of simulations in the batch."""

    @property
    @abc.abstractmethod
    def model(self) -> mujoco.MjModel:
        """The host MjModel, for names, ids and sizes (per-simulation fields live in the backend)."""

    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def nv(self) -> int:
        return self.model.nv

    @property
    def nu(self) -> int:
        return self.model.nu

    # -- state: writable live views ----------------------------------------------------------------
    @abc.abstractmethod
    def _state(self, name: str) -> np.ndarray:
        """The live, writable array of state field `name` (one of STATE_FIELDS)."""

    @property
    def qpos(self) -> np.ndarray:
        """(N, nq) generalised positions (live, writable)."""
        return self._state("qpos")

    @property
    def qvel(self) -> np.ndarray:
        """(N, nv) generalised velocities (live, writable)."""
        return self._state("qvel")

    @property
    def ctrl(self) -> np.ndarray:
        """(N, nu) actuator controls: position targets for position actuators (live, writable)."""
        return self._state("ctrl")

    @property
    def mocap_pos(self) -> np.ndarray:
        """(N, nmocap, 3) mocap body positions (live, writable)."""
        return self._state("mocap_pos")

    @property
    def mocap_quat(self) -> np.ndarray:
        """(N, nmocap, 4) mocap body orientations, (w, x, y, z) (live, writable)."""
        return self._state("mocap_quat")

    # -- outputs: read-only, refreshed in place after every call ------------------------------------
    @abc.abstractmethod
    def output(self, name: str) -> np.ndarray:
        """(N, ...) read-only MjData output `name`, refreshed after each step/reset.

        Names outside DEFAULT_OUTPUTS must be requested before the first `step` (binding later is
        allowed, but the array holds zeros until the next call).
        """

    @property
    def xpos(self) -> np.ndarray:
        """(N, nbody, 3) body frame positions (world)."""
        return self.output("xpos")

    @property
    def xquat(self) -> np.ndarray:
        """(N, nbody, 4) body frame orientations (world, w x y z)."""
        return self.output("xquat")

    @property
    def site_xpos(self) -> np.ndarray:
        """(N, nsite, 3) site positions (world)."""
        return self.output("site_xpos")

    @property
    def sensordata(self) -> np.ndarray:
        """(N, nsensordata) all sensor values, laid out as model.sensor_adr / sensor_dim."""
        return self.output("sensordata")

    @property
    def actuator_force(self) -> np.ndarray:
        """(N, nu) actuator forces (joint torques for the robot's position actuators)."""
        return self.output("actuator_force")

    def tensor(self, name: str) -> torch.Tensor:
        """Zero-copy torch view of state field `name` (qpos, qvel, ctrl, mocap_pos, mocap_quat; writable)
        or of output `name` (read it only), on the backend's device."""
        array = self._state(name) if name in STATE_FIELDS else self.output(name)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
            return torch.from_numpy(array)

    def describe(self) -> str:
        """One line naming the backend, its device and size (the training header prints it)."""
        return f"{type(self).__name__} on cpu, {self.num_envs} simulations"

    # -- stepping ---------------------------------------------------------------------------------
    @abc.abstractmethod
    def reset(self, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Reset simulations `ids` to the model defaults, then write `qpos` (n, nq), `qvel` (n, nv)
        and recompute their derived outputs. Other simulations are untouched. Controls, applied
        forces and mocap bodies of the reset simulations return to the model's defaults."""

    @abc.abstractmethod
    def step(self, nstep: int = 1) -> None:
        """Advance every simulation by `nstep` physics substeps with `ctrl` held.

        Never raises for an unstable simulation: it is reported by `failed()` and the rest of the
        batch has stepped normally."""

    # a backend's `step` stores its outcome in `_failed` ((N,) bool) and `_messages` (id -> text)
    def failed(self) -> np.ndarray:
        """(N,) bool: simulations that went unstable in the last `step` (NaN/inf, MuJoCo warnings,
        solver errors). Their state is not meaningful until the caller resets them."""
        return self._failed.copy()

    def failure_messages(self) -> dict[int, str]:
        """Message per failed simulation id of the last `step`."""
        return dict(self._messages)

    def _forget_failures(self, ids: np.ndarray) -> None:
        """Reset simulations `ids` are no longer failed."""
        self._failed[ids] = False
        if self._messages:
            for i in np.intersect1d(ids, np.fromiter(self._messages, dtype=np.int64, count=len(self._messages))).tolist():
                del self._messages[i]

    # -- per-simulation model fields (domain randomisation) ----------------------------------------
    @abc.abstractmethod
    def set_model_field(self, name: str, values: np.ndarray, ids: np.ndarray | None = None) -> None:
        """Give MjModel field `name` per-simulation values: `values` is (N, ...) for all simulations,
        or (len(ids), ...) for those in `ids`; its trailing shape is the model field's shape.
        Derived constants (mj_setConst) follow when the field needs them."""

    @abc.abstractmethod
    def model_field(self, name: str) -> np.ndarray:
        """(N, ...) read-only per-simulation values of MjModel field `name`."""

    @abc.abstractmethod
    def place_static_boxes(self, ids: np.ndarray, geom_ids: np.ndarray, pos: np.ndarray, half: np.ndarray,
                           rgba: np.ndarray) -> None:
        """Move and resize the static box geoms `geom_ids` of simulations `ids` (per-simulation terrain).

        Each of the K geoms is an unrotated box of a body that is a jointless, unrotated child of the
        world at the world origin, with its inertial frame there too (so a geom's `geom_pos` is its world
        centre); one body may hold many of them (MuJoCo's midphase then prunes them through the body's
        BVH). `pos` (n, K, 3) are the boxes' world centres, `half` (n, K, 3) their half sizes, `rgba`
        (n, K, 4) their colours, rows in the order of `ids`. The backend updates everything its collision
        detection derives from them (bounding spheres and boxes, the bodies' BVH, static geom poses) and
        nothing more: such a body carries no degree of freedom, so no other derived constant depends on
        it (no full mj_setConst, unlike `set_model_field` of geom_pos/geom_size). Contacts use the new
        boxes from the next `step`."""

    def _static_box_geoms(self, geom_ids: np.ndarray) -> np.ndarray:
        """The distinct bodies of the box geoms `geom_ids`, after checking the contract of `place_static_boxes`."""
        m = self.model
        geom_ids = np.asarray(geom_ids)
        if geom_ids.ndim != 1 or (geom_ids.size and not np.issubdtype(geom_ids.dtype, np.integer)):
            raise ValueError(f"place_static_boxes: geom_ids must be a 1-D integer array, got {geom_ids.dtype} {geom_ids.shape}")
        if geom_ids.size and (geom_ids.min() < 0 or geom_ids.max() >= m.ngeom):
            raise ValueError(f"place_static_boxes: geom ids must be in [0, {m.ngeom}), got {geom_ids.min()}..{geom_ids.max()}")
        if np.unique(geom_ids).size != geom_ids.size:
            raise ValueError("place_static_boxes: geom_ids must not repeat a geom")
        bodies = m.geom_bodyid[geom_ids]
        ok = ((bodies > 0) & (m.body_parentid[bodies] == 0) & (m.body_jntnum[bodies] == 0)
              & (m.body_mocapid[bodies] == -1) & (m.geom_type[geom_ids] == mujoco.mjtGeom.mjGEOM_BOX)
              & (np.abs(m.body_pos[bodies]).max(axis=1) == 0) & (np.abs(m.body_ipos[bodies]).max(axis=1) == 0)
              & (m.geom_quat[geom_ids] == (1, 0, 0, 0)).all(axis=1) & (m.body_quat[bodies] == (1, 0, 0, 0)).all(axis=1)
              & (m.body_iquat[bodies] == (1, 0, 0, 0)).all(axis=1))
        if not ok.all():
            bad = int(geom_ids[~ok][0])
            raise ValueError(f"place_static_boxes: geom {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, bad)!r} (id {bad}) "
                             "is not a static box: an unrotated box geom of a jointless, unrotated child of the "
                             "world at the world origin, with its inertial frame there")
        return np.unique(bodies)

    def _static_boxes(self, ids, geom_ids, pos, half, rgba) -> StaticBoxes | None:
        """The checked arguments of `place_static_boxes`, or None when there is nothing to place."""
        rows, order = self._check_ids(ids)
        geom_ids = np.asarray(geom_ids)
        bodies = self._static_box_geoms(geom_ids)
        pos, half, rgba = self._check_box_values(rows.size, geom_ids.size, pos, half, rgba)
        if rows.size == 0 or geom_ids.size == 0:
            return None
        pos, half, rgba = pos[order], half[order], rgba[order]
        aabb = np.concatenate([np.zeros_like(half), half], axis=2)  # centre offset 0, then the half sizes
        fields = (("geom_pos", geom_ids, pos), ("geom_size", geom_ids, half), ("geom_rgba", geom_ids, rgba),
                  ("geom_rbound", geom_ids, np.linalg.norm(half, axis=2)), ("geom_aabb", geom_ids, aabb))
        return StaticBoxes(rows, bodies, geom_ids, pos, aabb, fields)

    def _check_box_values(self, n: int, k: int, pos, half, rgba) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = []
        for name, value, width in (("pos", pos, 3), ("half", half, 3), ("rgba", rgba, 4)):
            value = np.asarray(value, dtype=np.float64)
            if value.shape != (n, k, width):
                raise ValueError(f"place_static_boxes: {name} must have shape {(n, k, width)}, got {value.shape}")
            if not np.isfinite(value).all():
                raise ValueError(f"place_static_boxes: {name} contains NaN or inf")
            out.append(value)
        if (out[1] <= 0).any():
            raise ValueError(f"place_static_boxes: half sizes must be > 0, got a minimum of {out[1].min()}")
        return out[0], out[1], out[2]

    # -- rendering support ------------------------------------------------------------------------
    @abc.abstractmethod
    def get_data(self, sim: int, data: mujoco.MjData | None = None) -> mujoco.MjData:
        """An MjData holding simulation `sim`'s state and derived fields (for rendering)."""

    @abc.abstractmethod
    def get_model(self, sim: int, model: mujoco.MjModel | None = None) -> mujoco.MjModel:
        """An MjModel with simulation `sim`'s per-simulation fields (for rendering)."""

    # -- perturbations ----------------------------------------------------------------------------
    def push(self, ids: np.ndarray, dvel: np.ndarray) -> None:
        """Add `dvel` (n, 3) (world frame, m/s) to the linear velocity of the free base of sims `ids`.

        The base's free joint must be the model's first joint (the robots/ contract: qvel[0:3] is the
        base's world-frame linear velocity). The change acts from the next `step`."""
        ids, dvel = self._check_push(ids, dvel)
        self.qvel[ids, 0:3] += dvel

    def _check_push(self, ids, dvel) -> tuple[np.ndarray, np.ndarray]:
        ids = np.asarray(ids)
        dvel = np.asarray(dvel, dtype=np.float64)
        if ids.ndim != 1 or dvel.shape != (ids.shape[0], 3):
            raise ValueError(f"push: ids must be (n,) and dvel (n, 3); got {ids.shape} and {dvel.shape}")
        if self.model.njnt == 0 or self.model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError("push: the model's first joint must be the base's free joint")
        return ids, dvel

    # -- helpers --------------------------------------------------------------------------------
    @staticmethod
    def _check_construction(model, num_envs, num_threads) -> None:
        """The constructor arguments every backend takes."""
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if int(num_threads) < 1:
            raise ValueError(f"num_threads must be >= 1, got {num_threads} (0 = 'all CPUs' is not allowed: be explicit)")

    @staticmethod
    def _check_nstep(nstep) -> int:
        nstep = int(nstep)
        if nstep < 1:
            raise ValueError(f"nstep must be >= 1, got {nstep}")
        return nstep

    def _check_reset(self, ids, qpos, qvel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sorted ids, their qpos and qvel rows in that order) after checking `reset`'s arguments;
        with no ids, nothing else is checked."""
        ids, order = self._check_ids(ids)
        if ids.size == 0:
            return ids, qpos, qvel
        qpos = np.asarray(qpos, dtype=np.float64)
        qvel = np.asarray(qvel, dtype=np.float64)
        if qpos.shape != (ids.size, self.nq) or qvel.shape != (ids.size, self.nv):
            raise ValueError(f"reset: qpos must be ({ids.size}, {self.nq}) and qvel ({ids.size}, {self.nv}); "
                             f"got {qpos.shape} and {qvel.shape}")
        if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
            raise ValueError("reset: qpos/qvel contain NaN or inf")
        return ids, qpos[order], qvel[order]

    def _check_field_values(self, name: str, values, field_shape: tuple, ids) -> tuple[np.ndarray | None, np.ndarray]:
        """(sorted ids or None for all simulations, `values` in their order) of a `set_model_field` call,
        after checking that `values` has one row per simulation of the field's shape `field_shape`."""
        values = np.asarray(values)
        if ids is None:
            rows, order, nrows = None, slice(None), self.num_envs
        else:
            rows, order = self._check_ids(ids)
            nrows = rows.size
        want = (nrows, *field_shape)
        if values.shape != want:
            raise ValueError(f"set_model_field({name!r}): values must have shape {want}, got {values.shape}")
        return rows, values[order]

    def _check_sim(self, sim: int) -> int:
        sim = int(sim)
        if not 0 <= sim < self.num_envs:
            raise ValueError(f"simulation id {sim} out of range [0, {self.num_envs})")
        return sim

    def _check_ids(self, ids) -> tuple[np.ndarray, np.ndarray]:
        """(sorted unique int32 ids, the permutation that sorts the caller's rows); boolean masks
        are accepted. Errors name the bad id."""
        ids = np.asarray(ids)
        if ids.dtype == bool:
            if ids.shape != (self.num_envs,):
                raise ValueError(f"a boolean id mask must have shape ({self.num_envs},), got {ids.shape}")
            sel = np.flatnonzero(ids).astype(np.int32)
            return sel, np.arange(sel.size)
        if ids.ndim != 1:
            raise ValueError(f"ids must be one-dimensional, got shape {ids.shape}")
        if ids.size and not np.issubdtype(ids.dtype, np.integer):
            raise ValueError(f"ids must be integers, got {ids.dtype}")
        ids = ids.astype(np.int64)
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_envs):
            bad = ids[(ids < 0) | (ids >= self.num_envs)][0]
            raise ValueError(f"simulation id {bad} out of range [0, {self.num_envs})")
        order = np.argsort(ids, kind="stable")
        ids = ids[order]
        if ids.size > 1 and (ids[1:] == ids[:-1]).any():
            raise ValueError(f"ids must be unique; {ids[1:][ids[1:] == ids[:-1]][0]} appears twice")
        return ids.astype(np.int32), order
