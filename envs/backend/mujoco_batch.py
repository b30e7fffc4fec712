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

from envs.backend.base import DEFAULT_OUTPUTS, STATE_FIELDS, SimBackend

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
        self._check_construction(model, num_envs, num_threads)
        self._model = model
        self._batch = mjbatch.Batch(model, int(num_envs), int(num_threads), persistent=True)
        self._bvh_plans: dict[int, tuple] = {}  # body -> its BVH refit plan (place_static_boxes)
        b = self._batch
        self._states = {name: b.bind(name) for name in STATE_FIELDS}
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
    def _state(self, name: str) -> np.ndarray:
        return self._states[name]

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
        ids, qpos, qvel = self._check_reset(ids, qpos, qvel)
        if ids.size == 0:
            return
        b = self._batch
        b.reset(ids, stage=_STAGE_NONE)
        self.qpos[ids] = qpos
        self.qvel[ids] = qvel
        b.forward(ids, stage=_STAGE_VEL)
        self._forget_failures(ids)
        self._warn_seen[ids] = self._warning_counts()[ids]

    def step(self, nstep: int = 1) -> None:
        nstep = self._check_nstep(nstep)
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
        nonfinite = ~(np.isfinite(self.qpos).all(axis=1) & np.isfinite(self.qvel).all(axis=1))
        for i in np.flatnonzero(nonfinite & ~failed).tolist():
            messages[i] = "non-finite qpos/qvel"
        failed |= nonfinite
        self._failed = failed
        self._messages = messages

    def _warning_counts(self) -> np.ndarray:
        return self._batch.warning[:, _FAILURE_WARNINGS, 1].copy()

    # -- per-simulation model fields --------------------------------------------------------------
    def set_model_field(self, name: str, values: np.ndarray, ids: np.ndarray | None = None) -> None:
        field = self._expand(name)
        rows, values = self._check_field_values(name, values, field.shape[1:], ids)
        if values.shape[0] == 0:
            return
        field[slice(None) if rows is None else rows] = values
        if name in mujoco.MjModel._setconst_inputs:  # noqa: SLF001 - MuJoCo's list of mj_setConst inputs
            self._batch.set_const(rows)

    def place_static_boxes(self, ids, geom_ids, pos, half, rgba) -> None:
        """See SimBackend: writes geom_pos/size/rgba/rbound/aabb, then refits the BVH of each body holding
        the boxes (bvh_aabb, in the body's inertial frame = the world frame here): leaves from the geoms'
        boxes, inner nodes as the union of their children. The tree's shape stays the compiled one, so
        pruning is exact for any placement (only its tightness depends on which box sits in which slot)."""
        boxes = self._static_boxes(ids, geom_ids, pos, half, rgba)
        if boxes is None:
            return
        r = boxes.rows[:, None]
        for name, cols, values in boxes.fields:
            self._expand(name)[r, cols] = values
        gpos, gaabb, bvh = self._expand("geom_pos"), self._expand("geom_aabb"), self._expand("bvh_aabb")
        for body in boxes.body_ids:
            leaves, geoms, levels = self._bvh_plan(int(body))
            bvh[r, leaves] = np.concatenate([gpos[r, geoms] + gaabb[r, geoms, :3], gaabb[r, geoms, 3:]], axis=2)
            for at, c0, c1 in levels:  # children before their parents
                a, b = bvh[r, c0], bvh[r, c1]
                lo = np.minimum(a[..., :3] - a[..., 3:], b[..., :3] - b[..., 3:])
                hi = np.maximum(a[..., :3] + a[..., 3:], b[..., :3] + b[..., 3:])
                bvh[r, at] = np.concatenate([(lo + hi) / 2, (hi - lo) / 2], axis=2)

    def _bvh_plan(self, body: int):
        """(leaf nodes, their geoms, [(inner nodes, left children, right children)] deepest level first)
        of `body`'s BVH, in absolute node ids; the tree's shape is the compiled one, so it is cached."""
        plans = self._bvh_plans
        if body not in plans:
            m = self._model
            adr = m.body_bvhadr[body]
            nodes = np.arange(adr, adr + m.body_bvhnum[body])
            leaf = m.bvh_nodeid[nodes] >= 0
            inner = nodes[~leaf]
            levels = []
            for depth in sorted(set(m.bvh_depth[inner].tolist()), reverse=True):
                at = inner[m.bvh_depth[inner] == depth]
                c = adr + m.bvh_child[at]  # children are numbered from the body's first node
                levels.append((at, c[:, 0], c[:, 1]))
            plans[body] = (nodes[leaf], m.bvh_nodeid[nodes[leaf]], levels)  # bvh_nodeid: the leaf's geom id
        return plans[body]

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
