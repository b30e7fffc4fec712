"""`MujocoBatchBackend`: the CPU backend, over MuJoCo 4's `mujoco.batch.Batch`.

One MjModel, `num_envs` persistent MjData rows stepped on a C thread pool (no GIL, no Python per
simulation). Results are bit-identical to a loop of `mj_step` over one MjData per simulation, at any
thread count. Chosen over a Python ThreadPoolExecutor of per-sim `mj_step` and over
`mujoco.rollout` after measuring all three (bench/env_throughput.py --compare-backends: on the G1
parkour scene, 256-512 sims, 2 threads, all three within noise of each other, about +-15 %), because
only the batch also gives live state views, derived outputs gathered in C, per-simulation model
fields (`expand`, for domain randomisation) and bit-identical results without Python per simulation.
"""
from __future__ import annotations

from typing import Iterable

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from envs.backend.base import DEFAULT_OUTPUTS, SimBackend

_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)
_STAGE_NONE = int(mujoco.mjtStage.mjSTAGE_NONE)
# every warning but mjWARN_INERTIA (a compile-time notice) means the physics of that call is wrong
_FAILURE_WARNINGS = np.array(
    [
        int(w)
        for w in (
            mujoco.mjtWarning.mjWARN_CONTACTFULL,
            mujoco.mjtWarning.mjWARN_CNSTRFULL,
            mujoco.mjtWarning.mjWARN_BADQPOS,
            mujoco.mjtWarning.mjWARN_BADQVEL,
            mujoco.mjtWarning.mjWARN_BADQACC,
            mujoco.mjtWarning.mjWARN_BADCTRL,
        )
    ]
)
_WARNING_NAMES = {int(w): name for name, w in mujoco.mjtWarning.__members__.items() if name != "mjNWARNING"}


class MujocoBatchBackend(SimBackend):
    """`num_envs` simulations of `model` on `num_threads` threads (MuJoCo's batch, persistent).

    State arrays are views of the batch's state rows; outputs are the batch's bound output arrays,
    which it overwrites after each call on a simulation (see envs.backend.base for the contract).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        num_envs: int,
        num_threads: int = 1,
        outputs: Iterable[str] = DEFAULT_OUTPUTS,
    ):
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if int(num_threads) < 1:
            raise ValueError(f"num_threads must be >= 1, got {num_threads} (0 = 'all CPUs' is not allowed: be explicit)")
        self._model = model
        self._batch = mjbatch.Batch(model, int(num_envs), int(num_threads), persistent=True)
        b = self._batch
        self._qpos, self._qvel, self._ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self._mocap_pos, self._mocap_quat = b.bind("mocap_pos"), b.bind("mocap_quat")
        self._outputs: dict[str, np.ndarray] = {}
        for name in outputs:
            self.output(name)
        self._failed = np.zeros(self.num_envs, dtype=bool)
        self._messages: dict[int, str] = {}
        self._warn_seen = self._warning_counts()
        # every sim starts at the model defaults with its derived fields computed
        b.reset(stage=_STAGE_VEL)
        self._warn_seen = self._warning_counts()

    # -- sizes ----------------------------------------------------------------------------------
    @property
    def num_envs(self) -> int:
        return self._batch.nsim

    @property
    def num_threads(self) -> int:
        return self._batch.nthread

    @property
    def model(self) -> mujoco.MjModel:
        return self._model

    def describe(self) -> str:
        return f"mujoco_batch (MuJoCo {mujoco.__version__}) on cpu, {self.num_envs} simulations, {self.num_threads} threads"

    @property
    def batch(self) -> mjbatch.Batch:
        """The underlying `mujoco.batch.Batch` (for benchmarks and tools; the env should not need it)."""
        return self._batch

    # -- state ----------------------------------------------------------------------------------
    @property
    def qpos(self) -> np.ndarray:
        return self._qpos

    @property
    def qvel(self) -> np.ndarray:
        return self._qvel

    @property
    def ctrl(self) -> np.ndarray:
        return self._ctrl

    @property
    def mocap_pos(self) -> np.ndarray:
        return self._mocap_pos

    @property
    def mocap_quat(self) -> np.ndarray:
        return self._mocap_quat

    def output(self, name: str) -> np.ndarray:
        out = self._outputs.get(name)
        if out is None:
            if name in mjbatch._STATE_FIELDS:  # noqa: SLF001 - the batch's own table of state fields
                raise ValueError(f"{name!r} is a state field: use the writable property, not output()")
            try:
                out = self._batch.bind(name)
            except ValueError as err:
                raise ValueError(f"cannot bind MjData output {name!r}: {err}") from None
            self._outputs[name] = out
        return out

    # -- stepping -------------------------------------------------------------------------------
    def reset(self, ids: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        ids, order = self._check_ids(ids)
        if ids.size == 0:
            return
        qpos = np.asarray(qpos, dtype=np.float64)
        qvel = np.asarray(qvel, dtype=np.float64)
        if qpos.shape != (ids.size, self.nq) or qvel.shape != (ids.size, self.nv):
            raise ValueError(
                f"reset: qpos must be ({ids.size}, {self.nq}) and qvel ({ids.size}, {self.nv}); "
                f"got {qpos.shape} and {qvel.shape}"
            )
        qpos, qvel = qpos[order], qvel[order]
        if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
            raise ValueError("reset: qpos/qvel contain NaN or inf")
        b = self._batch
        b.reset(ids, stage=_STAGE_NONE)
        self._qpos[ids] = qpos
        self._qvel[ids] = qvel
        b.forward(ids, stage=_STAGE_VEL)
        self._failed[ids] = False
        if self._messages:
            for i in np.intersect1d(ids, np.fromiter(self._messages, dtype=np.int64, count=len(self._messages))).tolist():
                del self._messages[i]
        self._warn_seen[ids] = self._warning_counts()[ids]

    def step(self, nstep: int = 1) -> None:
        nstep = int(nstep)
        if nstep < 1:
            raise ValueError(f"nstep must be >= 1, got {nstep}")
        failed = np.zeros(self.num_envs, dtype=bool)
        messages: dict[int, str] = {}
        try:
            # stage VEL: positions, velocities and their sensors are current at the new state, and
            # the persistent batch continues the next step from them at no extra cost
            self._batch.step(nstep=nstep, stage=_STAGE_VEL)
        except mjbatch.SimulationError as err:
            for i in np.asarray(err.ids).tolist():
                failed[i] = True
                messages[i] = f"MuJoCo error: {self._batch.error(i)} (state kept from before the step)"
        counts = self._warning_counts()
        rose = counts > self._warn_seen  # (N, nwarning)
        self._warn_seen = counts
        warned = rose.any(axis=1)
        for i in np.flatnonzero(warned & ~failed).tolist():
            names = ", ".join(_WARNING_NAMES[int(w)] for w in _FAILURE_WARNINGS[rose[i]])
            messages[i] = f"MuJoCo warning {names} (MuJoCo reset this simulation's state to the model defaults)"
        failed |= warned
        nonfinite = ~(np.isfinite(self._qpos).all(axis=1) & np.isfinite(self._qvel).all(axis=1))
        for i in np.flatnonzero(nonfinite & ~failed).tolist():
            messages[i] = "non-finite qpos/qvel"
        failed |= nonfinite
        self._failed = failed
        self._messages = messages

    def _warning_counts(self) -> np.ndarray:
        return self._batch.warning[:, _FAILURE_WARNINGS, 1].copy()

    def failed(self) -> np.ndarray:
        return self._failed.copy()

    def failure_messages(self) -> dict[int, str]:
        return dict(self._messages)

    # -- per-simulation model fields --------------------------------------------------------------
    def set_model_field(self, name: str, values: np.ndarray, ids: np.ndarray | None = None) -> None:
        field = self._expand(name)
        values = np.asarray(values)
        if ids is None:
            rows, order = slice(None), slice(None)
            nrows = self.num_envs
        else:
            rows, order = self._check_ids(ids)
            nrows = rows.size
        want = (nrows, *field.shape[1:])
        if values.shape != want:
            raise ValueError(f"set_model_field({name!r}): values must have shape {want}, got {values.shape}")
        if nrows == 0:
            return
        field[rows] = values[order]
        if name in mujoco.MjModel._setconst_inputs:  # noqa: SLF001 - MuJoCo's list of mj_setConst inputs
            self._batch.set_const(None if ids is None else rows)

    def place_static_boxes(self, ids, body_ids, pos, half, rgba) -> None:
        """See SimBackend: writes body_pos, geom_size/rgba/rbound/aabb and the body's one-leaf bvh_aabb
        (MuJoCo's midphase reads the BVH, stored in the inertial frame, here the body origin)."""
        rows, order = self._check_ids(ids)
        body_ids = np.asarray(body_ids)
        geoms = self._static_box_geoms(body_ids)
        pos, half, rgba = self._check_box_values(rows.size, body_ids.size, pos, half, rgba)
        if rows.size == 0 or body_ids.size == 0:
            return
        m = self._model
        if not (m.body_bvhnum[body_ids] == 1).all():
            bad = int(body_ids[m.body_bvhnum[body_ids] != 1][0])
            raise ValueError(f"place_static_boxes: body id {bad} must hold exactly one BVH leaf (its one box)")
        pos, half, rgba = pos[order], half[order], rgba[order]
        aabb = np.concatenate([np.zeros_like(half), half], axis=2)  # centre offset 0, then the half sizes
        r = rows[:, None]
        for name, cols, values in (("body_pos", body_ids, pos), ("geom_size", geoms, half), ("geom_rgba", geoms, rgba),
                                   ("geom_rbound", geoms, np.linalg.norm(half, axis=2)), ("geom_aabb", geoms, aabb),
                                   ("bvh_aabb", m.body_bvhadr[body_ids], aabb)):
            self._expand(name)[r, cols] = values

    def model_field(self, name: str) -> np.ndarray:
        if name not in mjbatch.MODEL_FIELDS:
            raise ValueError(f"{name!r} is not a per-simulation MjModel field (see mujoco.batch.MODEL_FIELDS)")
        values = self._batch.expanded(name)
        if values is None:
            template = getattr(self._model, name)
            values = np.broadcast_to(template, (self.num_envs, *template.shape))
        return values

    def _expand(self, name: str) -> np.ndarray:
        if name not in mjbatch.MODEL_FIELDS:
            raise ValueError(
                f"{name!r} cannot be set per simulation: not one of mujoco.batch.MODEL_FIELDS "
                "(e.g. geom_friction, body_mass, body_ipos, actuator_gainprm, actuator_biasprm)"
            )
        return self._batch.expand(name)

    # -- rendering support ----------------------------------------------------------------------
    def get_data(self, sim: int, data: mujoco.MjData | None = None) -> mujoco.MjData:
        return self._batch.get_data(self._check_sim(sim), data)

    def get_model(self, sim: int, model: mujoco.MjModel | None = None) -> mujoco.MjModel:
        return self._batch.get_model(self._check_sim(sim), model)
