"""`MjWarpBackend`: the GPU backend, over MuJoCo Warp (`mujoco_warp`, optional: `pip install -e .[gpu]`).

One `mujoco_warp.Model` and one `Data` with `num_envs` worlds on one Warp device, which follows the
env's torch device (`cpu`, `cuda`, `cuda:<i>`). The state and outputs are Warp arrays; the backend hands
out zero-copy torch views of them (`tensor(name)`, `wp.to_torch`), so with `--device cuda` the env reads
and writes the simulation on the GPU without a host round trip per step. The numpy-facing properties
(`qpos`, `output(...)`, ...) are zero-copy numpy views on the Warp CPU device and the torch views on a
GPU (numpy cannot address device memory).

Differences from the CPU backend (`mujoco_batch`), all of them MuJoCo Warp's:
- float32 physics (MuJoCo is float64), so trajectories agree only to a tolerance (tests/test_mjwarp_backend.py).
- Contacts are pooled across worlds (`naconmax = sim.max_contacts * num_envs`); when the pool overflows,
  MuJoCo Warp cannot say whose contacts were dropped and every world of that step is reported failed.
- No automatic reset of an unstable world: it is reported by `failed()` (non-finite state, constraint
  rows over `njmax`, contact pool overflow) and keeps a meaningless state until the caller resets it.
- `num_threads` has no effect (the Warp CPU device is for correctness, not speed).

Kernels are compiled on first use and cached on disk in Warp's kernel cache (`WARP_CACHE_PATH`, default
~/.cache/warp/<version>), so a second start skips the compile. On CUDA the `nstep` substeps of a
`step` are captured once into a CUDA graph and replayed; replacing a model array (the first per-world
write of a field) drops the graph and the next step captures a new one.
"""
from __future__ import annotations

import copy
import dataclasses
from typing import Iterable

import mujoco
import numpy as np
import torch

from envs.backend.base import DEFAULT_OUTPUTS, SimBackend

try:  # optional dependency: the CPU path must import without it
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING  # no init banner, no per-module load lines (warnings stay)
    import mujoco_warp as mjw
except ImportError as _err:  # pragma: no cover - exercised only where the extra is absent
    wp = mjw = None
    IMPORT_ERROR: ImportError | None = _err
else:
    IMPORT_ERROR = None

_STATE = ("qpos", "qvel", "ctrl", "mocap_pos", "mocap_quat")
# acceleration-stage outputs that mujoco_warp.reset_data leaves as they were; the contract zeroes them
_ACC_OUTPUTS = ("actuator_force", "qfrc_actuator", "qfrc_constraint", "qfrc_smooth", "cacc", "cfrc_int", "cfrc_ext")
# fields whose per-world change needs derived model constants recomputed (mujoco_warp.set_const groups)
_SETCONST_ALL = {"qpos0", "body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat",
                 "dof_armature", "actuator_gear", "actuator_armature", "eq_data"}
_SETCONST_FIXED = {"geom_size", "hfield_size"}
# what set_const writes: expanded with any input above, so that each world gets its own constants
_SETCONST_OUTPUTS = ("body_subtreemass", "body_invweight0", "dof_invweight0", "tendon_invweight0",
                     "tendon_length0", "actuator_acc0", "geom_aabb", "geom_rbound", "eq_data",
                     "cam_pos0", "cam_poscom0", "cam_mat0", "light_pos0", "light_poscom0", "light_dir0")


def _quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product of (..., 4) (w, x, y, z) quaternions."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], dim=-1)


def _quat_to_mat(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) unit (w, x, y, z) quaternions -> (..., 9) row-major rotation matrices (MuJoCo's xmat)."""
    q = q / torch.linalg.vector_norm(q, dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], dim=-1)


def available() -> bool:
    """True when warp and mujoco_warp import (the `gpu` extra is installed)."""
    return IMPORT_ERROR is None


def _require() -> None:
    if IMPORT_ERROR is not None:
        raise ImportError(f"sim.backend 'mjwarp' needs MuJoCo Warp: pip install -e '.[gpu]' ({IMPORT_ERROR})")


def _batched_model_fields() -> frozenset[str]:
    """mujoco_warp.Model array fields with a leading world dimension ('*' in their spec)."""
    names = []
    for f in dataclasses.fields(mjw.Model):
        shape = getattr(f.type, "shape", None)
        if isinstance(shape, tuple) and shape and shape[0] == "*":
            names.append(f.name)
    return frozenset(names)


class MjWarpBackend(SimBackend):
    """`num_envs` worlds of `model` in MuJoCo Warp on `device` (see the module docstring for the contract)."""

    follows_env_device = True  # make_backend passes the env's torch device

    def __init__(self, model: mujoco.MjModel, num_envs: int, num_threads: int = 1,
                 outputs: Iterable[str] = DEFAULT_OUTPUTS, device: str | torch.device = "cpu"):
        _require()
        if not isinstance(model, mujoco.MjModel):
            raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        if int(num_threads) < 1:
            raise ValueError(f"num_threads must be >= 1, got {num_threads}")
        self._tdev = torch.device(device)
        if self._tdev.type == "cuda" and self._tdev.index is None:
            self._tdev = torch.device("cuda", torch.cuda.current_device())
        if self._tdev.type not in ("cpu", "cuda"):
            raise ValueError(f"mjwarp runs on 'cpu' or 'cuda' devices, got {str(device)!r}")
        self._on_gpu = self._tdev.type == "cuda"
        wp.init()
        self._wdev = wp.device_from_torch(self._tdev)
        self._model = model
        self._nworld = int(num_envs)
        self._host_data = mujoco.MjData(model)  # shapes of MjData fields; scratch for get_data
        self._batched = _batched_model_fields()
        with wp.ScopedDevice(self._wdev):
            self._m = mjw.put_model(model)
            self._m.opt.warn_overflow = 0  # overflows are reported through failed(), not printed by kernels
            self._d = mjw.make_data(model, nworld=self._nworld, nconmax=int(model.nconmax), njmax=int(model.njmax))
        self._fail_bits = int(mjw.OverflowType.NEFC | mjw.OverflowType.NJMAX_NNZ | mjw.OverflowType.BROADPHASE
                              | mjw.OverflowType.NARROWPHASE | mjw.OverflowType.CCD)
        stages = model.sensor_needstage
        self._posvel_sensors = bool(model.nsensor) and bool((stages < int(mujoco.mjtStage.mjSTAGE_ACC)).any())
        self._graphs: dict[int, object] = {}
        self._t: dict[str, torch.Tensor] = {}  # torch views of Data fields, by MjData name
        self._np: dict[str, np.ndarray] = {}  # numpy views (CPU device only)
        self._model_views: dict[str, torch.Tensor] = {}  # per-world model fields (expanded)
        self._t_overflow = wp.to_torch(self._d.overflow)
        for name in _STATE:
            self.tensor(name)
        for name in outputs:
            self.output(name)
        self._failed = np.zeros(self._nworld, dtype=bool)
        self._messages: dict[int, str] = {}
        self._launch(self._refresh)

    # -- sizes ----------------------------------------------------------------------------------
    @property
    def num_envs(self) -> int:
        return self._nworld

    @property
    def model(self) -> mujoco.MjModel:
        return self._model

    @property
    def device(self) -> torch.device:
        """The torch device of the Warp arrays (the env's device)."""
        return self._tdev

    @property
    def warp_model(self):
        """The `mujoco_warp.Model` (for benchmarks and tools; the env should not need it)."""
        return self._m

    @property
    def warp_data(self):
        """The `mujoco_warp.Data` (for benchmarks and tools)."""
        return self._d

    def describe(self) -> str:
        cache = wp.config.kernel_cache_dir
        return (f"mjwarp (MuJoCo Warp {mjw.__version__}, Warp {wp.__version__}) on {self._wdev.alias} "
                f"[{self._wdev.name}], {self._nworld} worlds, kernel cache {cache}")

    # -- views ----------------------------------------------------------------------------------
    def tensor(self, name: str) -> torch.Tensor:
        t = self._t.get(name)
        if t is None:
            arr = getattr(self._d, name, None)
            template = getattr(self._host_data, name, None)
            if not isinstance(arr, wp.array) or template is None or arr.shape[0] != self._nworld:
                raise ValueError(f"cannot bind MjData output {name!r}: not a per-world MuJoCo Warp Data array")
            t = wp.to_torch(arr, requires_grad=False).view(self._nworld, *np.shape(template))
            self._t[name] = t
        return t

    def _array(self, name: str, writable: bool):
        if self._on_gpu:
            return self.tensor(name)
        a = self._np.get(name)
        if a is None:
            a = self.tensor(name).numpy()
            if not writable:
                a = a.view()
                a.flags.writeable = False
            self._np[name] = a
        return a

    @property
    def qpos(self):
        return self._array("qpos", True)

    @property
    def qvel(self):
        return self._array("qvel", True)

    @property
    def ctrl(self):
        return self._array("ctrl", True)

    @property
    def mocap_pos(self):
        return self._array("mocap_pos", True)

    @property
    def mocap_quat(self):
        return self._array("mocap_quat", True)

    def output(self, name: str):
        if name in _STATE:
            raise ValueError(f"{name!r} is a state field: use the writable property, not output()")
        self.tensor(name)
        return self._array(name, False)

    # -- stepping -------------------------------------------------------------------------------
    def _launch(self, fn) -> None:
        """Run Warp work `fn` on the backend's device, ordered after and before torch's current stream."""
        if not self._on_gpu:
            with wp.ScopedDevice(self._wdev):
                fn()
            return
        torch_stream = wp.stream_from_torch(torch.cuda.current_stream(self._tdev))
        warp_stream = self._wdev.stream
        warp_stream.wait_stream(torch_stream)
        with wp.ScopedDevice(self._wdev):
            fn()
        torch_stream.wait_stream(warp_stream)

    def _refresh(self) -> None:
        """Position-stage outputs (and position/velocity sensors, if the model has any) at the current qpos/qvel."""
        if self._posvel_sensors:
            mjw.fwd_position(self._m, self._d)
            mjw.sensor_pos(self._m, self._d)
            mjw.fwd_velocity(self._m, self._d)
            mjw.sensor_vel(self._m, self._d)
        else:
            mjw.fwd_kinematics(self._m, self._d)

    def _substeps(self, nstep: int) -> None:
        for _ in range(nstep):
            mjw.step(self._m, self._d)
        self._refresh()  # mjw.step leaves the outputs at the last substep's start: bring them to the new state

    def reset(self, ids, qpos, qvel) -> None:
        ids, order = self._check_ids(ids)
        if ids.size == 0:
            return
        qpos = np.asarray(qpos, dtype=np.float64)
        qvel = np.asarray(qvel, dtype=np.float64)
        if qpos.shape != (ids.size, self.nq) or qvel.shape != (ids.size, self.nv):
            raise ValueError(f"reset: qpos must be ({ids.size}, {self.nq}) and qvel ({ids.size}, {self.nv}); "
                             f"got {qpos.shape} and {qvel.shape}")
        if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
            raise ValueError("reset: qpos/qvel contain NaN or inf")
        rows = torch.from_numpy(ids.astype(np.int64)).to(self._tdev)
        mask = torch.zeros(self._nworld, dtype=torch.bool, device=self._tdev)
        mask[rows] = True
        wmask = wp.from_torch(mask, dtype=wp.bool)

        def work():
            mjw.reset_data(self._m, self._d, reset=wmask)

        self._launch(work)
        self._t["qpos"][rows] = torch.from_numpy(qpos[order]).to(self._tdev, torch.float32)
        self._t["qvel"][rows] = torch.from_numpy(qvel[order]).to(self._tdev, torch.float32)
        for name in _ACC_OUTPUTS:
            if isinstance(getattr(self._d, name, None), wp.array):
                self.tensor(name)[rows] = 0
        self._launch(self._refresh)  # deterministic in qpos/qvel: the other worlds' outputs do not change
        self._failed[ids] = False
        for i in ids.tolist():
            self._messages.pop(i, None)

    def step(self, nstep: int = 1) -> None:
        nstep = int(nstep)
        if nstep < 1:
            raise ValueError(f"nstep must be >= 1, got {nstep}")
        self._t_overflow.zero_()
        if self._on_gpu and wp.is_mempool_enabled(self._wdev):
            graph = self._graphs.get(nstep)
            if graph is None:
                def capture():
                    with wp.ScopedCapture(device=self._wdev) as cap:
                        self._substeps(nstep)
                    self._graphs[nstep] = cap.graph
                self._launch(capture)
                graph = self._graphs[nstep]
            self._launch(lambda: wp.capture_launch(graph))
        else:
            self._launch(lambda: self._substeps(nstep))
        qpos, qvel = self._t["qpos"], self._t["qvel"]
        nonfinite = ~(torch.isfinite(qpos).all(dim=1) & torch.isfinite(qvel).all(dim=1))
        overflow = self._t_overflow & self._fail_bits
        flags = torch.stack([nonfinite, overflow != 0]).cpu().numpy()  # the one host transfer per step
        failed = flags.any(axis=0)
        messages: dict[int, str] = {}
        if failed.any():
            bits = self._t_overflow.cpu().numpy()
            for i in np.flatnonzero(failed).tolist():
                messages[i] = self._failure_message(bool(flags[0, i]), int(bits[i]))
        self._failed = failed
        self._messages = messages

    def _failure_message(self, nonfinite: bool, bits: int) -> str:
        parts = ["non-finite qpos/qvel"] if nonfinite else []
        for flag, text in ((mjw.OverflowType.NEFC, "constraint rows over njmax (raise sim.max_constraints)"),
                           (mjw.OverflowType.NJMAX_NNZ, "constraint Jacobian non-zeros overflow"),
                           (mjw.OverflowType.BROADPHASE, "broadphase contact pool overflow (raise sim.max_contacts)"),
                           (mjw.OverflowType.NARROWPHASE, "contact pool overflow (raise sim.max_contacts)"),
                           (mjw.OverflowType.CCD, "convex-collision buffer overflow")):
            if bits & int(flag):
                parts.append(text)
        return "MuJoCo Warp: " + ", ".join(parts)

    def failed(self) -> np.ndarray:
        return self._failed.copy()

    def failure_messages(self) -> dict[int, str]:
        return dict(self._messages)

    def push(self, ids, dvel) -> None:
        ids = np.asarray(ids)
        dvel = np.asarray(dvel, dtype=np.float64)
        if ids.ndim != 1 or dvel.shape != (ids.shape[0], 3):
            raise ValueError(f"push: ids must be (n,) and dvel (n, 3); got {ids.shape} and {dvel.shape}")
        if self.model.njnt == 0 or self.model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
            raise ValueError("push: the model's first joint must be the base's free joint")
        rows = torch.from_numpy(ids.astype(np.int64)).to(self._tdev)
        self._t["qvel"][rows, 0:3] += torch.from_numpy(dvel).to(self._tdev, torch.float32)

    # -- per-world model fields -------------------------------------------------------------------
    def _check_model_field(self, name: str) -> None:
        if name not in self._batched or not hasattr(self._model, name):
            raise ValueError(f"{name!r} cannot be set per simulation in MuJoCo Warp: not a batched "
                             "mujoco_warp.Model field (e.g. geom_friction, geom_pos, geom_size, body_mass, "
                             "body_ipos, actuator_gainprm, actuator_biasprm)")

    def _expand(self, name: str) -> torch.Tensor:
        """The (N, ...) torch view of model field `name`, replacing its shared row by N rows on first use."""
        view = self._model_views.get(name)
        if view is not None:
            return view
        old = getattr(self._m, name)
        template = np.asarray(getattr(self._model, name))
        if old.shape[0] != self._nworld:
            base = wp.to_torch(old, requires_grad=False)[0:1]
            new = wp.empty((self._nworld, *old.shape[1:]), dtype=old.dtype, device=self._wdev)
            view = wp.to_torch(new, requires_grad=False)
            view.copy_(base.expand_as(view))
            setattr(self._m, name, new)
            self._graphs.clear()  # captured graphs hold the old array's address
        else:
            view = wp.to_torch(old, requires_grad=False)
        view = view.view(self._nworld, *template.shape)
        self._model_views[name] = view
        if name in _SETCONST_ALL or name in _SETCONST_FIXED:
            for derived in _SETCONST_OUTPUTS:
                if derived != name and derived in self._batched and getattr(self._m, derived, None) is not None \
                        and hasattr(self._model, derived):
                    self._expand(derived)
        return view

    def set_model_field(self, name: str, values, ids=None) -> None:
        self._check_model_field(name)
        template = np.asarray(getattr(self._model, name))
        values = np.asarray(values)
        if ids is None:
            rows, order, nrows = None, slice(None), self._nworld
        else:
            rows, order = self._check_ids(ids)
            nrows = rows.size
        want = (nrows, *template.shape)
        if values.shape != want:
            raise ValueError(f"set_model_field({name!r}): values must have shape {want}, got {values.shape}")
        if nrows == 0:
            return
        field = self._expand(name)
        src = torch.from_numpy(np.ascontiguousarray(values[order])).to(self._tdev, field.dtype)
        if rows is None:
            field.copy_(src)
        else:
            field[torch.from_numpy(rows.astype(np.int64)).to(self._tdev)] = src
        if name in ("geom_pos", "geom_quat"):
            self._place_static_geoms(rows)
        groups = None
        if name in _SETCONST_ALL:
            groups = mjw.SetConstGroup.ALL
        elif name in _SETCONST_FIXED:
            groups = mjw.SetConstGroup.FIXED
        if groups is not None:
            # every world's constants are recomputed; worlds whose inputs did not change get the same values
            self._launch(lambda: mjw.set_const(self._m, self._d, groups=groups))
            self._launch(self._refresh)

    def _place_static_geoms(self, rows: np.ndarray | None) -> None:
        """World poses of the static geoms (welded to the world, e.g. terrain boxes) of worlds `rows`.

        MuJoCo Warp computes them once, in make_data, and its kinematics skips them; a per-world
        geom_pos / geom_quat (issue 10's per-simulation terrain) must be carried into them here."""
        m = self._model
        body = m.geom_bodyid
        static = np.flatnonzero((m.body_weldid[body] == 0) & (m.body_mocapid[m.body_rootid[body]] == -1))
        if static.size == 0:
            return
        sel = slice(None) if rows is None else torch.from_numpy(rows.astype(np.int64)).to(self._tdev)
        g = torch.from_numpy(static).to(self._tdev)
        b = torch.from_numpy(body[static].astype(np.int64)).to(self._tdev)
        xpos, xquat = self.tensor("xpos")[sel][:, b], self.tensor("xquat")[sel][:, b]
        pos = self._expand("geom_pos")[sel][:, g] if "geom_pos" in self._model_views else \
            torch.from_numpy(m.geom_pos[static]).to(self._tdev, xpos.dtype).expand_as(xpos)
        quat = self._expand("geom_quat")[sel][:, g] if "geom_quat" in self._model_views else \
            torch.from_numpy(m.geom_quat[static]).to(self._tdev, xpos.dtype).expand_as(xquat)
        rot = _quat_to_mat(xquat).view(*xquat.shape[:-1], 3, 3)
        geom_xpos = xpos + (rot @ pos.unsqueeze(-1)).squeeze(-1)
        geom_xmat = _quat_to_mat(_quat_mul(xquat, quat))
        out_pos, out_mat = self.tensor("geom_xpos"), self.tensor("geom_xmat")
        rows_t = torch.arange(self._nworld, device=self._tdev) if rows is None else sel
        out_pos[rows_t[:, None], g] = geom_xpos.to(out_pos.dtype)
        out_mat[rows_t[:, None], g] = geom_xmat.to(out_mat.dtype)

    def place_static_boxes(self, ids, body_ids, pos, half, rgba) -> None:
        """See SimBackend: writes body_pos, geom_size/rgba/rbound/aabb (what MuJoCo Warp's broadphase and
        narrowphase read; it has no body BVH) and the boxes' world poses geom_xpos/geom_xmat, which its
        kinematics never recomputes for geoms welded to the world."""
        rows, order = self._check_ids(ids)
        body_ids = np.asarray(body_ids)
        geoms = self._static_box_geoms(body_ids)
        pos, half, rgba = self._check_box_values(rows.size, body_ids.size, pos, half, rgba)
        if rows.size == 0 or body_ids.size == 0:
            return
        pos, half, rgba = pos[order], half[order], rgba[order]
        aabb = np.concatenate([np.zeros_like(half), half], axis=2)  # centre offset 0, then the half sizes
        r = torch.from_numpy(rows.astype(np.int64)).to(self._tdev)[:, None]
        b = torch.from_numpy(body_ids.astype(np.int64)).to(self._tdev)
        g = torch.from_numpy(geoms.astype(np.int64)).to(self._tdev)
        for name, cols, values in (("body_pos", b, pos), ("geom_size", g, half), ("geom_rgba", g, rgba),
                                   ("geom_rbound", g, np.linalg.norm(half, axis=2)), ("geom_aabb", g, aabb),
                                   ("geom_xpos", g, pos)):
            field = self.tensor(name) if name == "geom_xpos" else self._expand(name)
            field[r, cols] = torch.from_numpy(values).to(self._tdev, field.dtype)
        xmat = self.tensor("geom_xmat")  # body and geom unrotated (checked): identity
        xmat[r, g] = torch.eye(3, dtype=xmat.dtype, device=self._tdev).reshape(9)

    def model_field(self, name: str) -> np.ndarray:
        self._check_model_field(name)
        template = np.asarray(getattr(self._model, name))
        arr = getattr(self._m, name)
        t = wp.to_torch(arr, requires_grad=False).view(arr.shape[0], *template.shape)
        if arr.shape[0] != self._nworld:
            t = t.expand(self._nworld, *template.shape)
        values = t.cpu().numpy() if self._on_gpu else t.numpy()
        values = values.view()
        values.flags.writeable = False
        return values

    # -- rendering support ----------------------------------------------------------------------
    def get_data(self, sim: int, data: mujoco.MjData | None = None) -> mujoco.MjData:
        sim = self._check_sim(sim)
        data = mujoco.MjData(self._model) if data is None else data
        mjw.get_data_into(data, self._model, self._d, world_id=sim)
        return data

    def get_model(self, sim: int, model: mujoco.MjModel | None = None) -> mujoco.MjModel:
        sim = self._check_sim(sim)
        model = copy.copy(self._model) if model is None else model
        for name in self._model_views:
            getattr(model, name)[...] = self.model_field(name)[sim]
        return model
