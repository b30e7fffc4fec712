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

The per-world model fields (domain randomisation, per-world terrain) are in mjwarp_model_fields.py, the
optional import of the extra in warp_import.py.
"""
from __future__ import annotations

import copy
from typing import Iterable

import mujoco
import numpy as np
import torch

from envs.backend.base import DEFAULT_OUTPUTS, STATE_FIELDS, SimBackend
from envs.backend.mjwarp_model_fields import MjWarpModelFields, batched_model_fields
from envs.backend.warp_import import IMPORT_ERROR, available, mjw, require, wp  # noqa: F401 - available: public

# acceleration-stage outputs that mujoco_warp.reset_data leaves as they were; the contract zeroes them
_ACC_OUTPUTS = ("actuator_force", "qfrc_actuator", "qfrc_constraint", "qfrc_smooth", "cacc", "cfrc_int", "cfrc_ext")


class MjWarpBackend(MjWarpModelFields, SimBackend):
    """`num_envs` worlds of `model` in MuJoCo Warp on `device` (see the module docstring for the contract)."""

    follows_env_device = True  # make_backend passes the env's torch device

    def __init__(self, model: mujoco.MjModel, num_envs: int, num_threads: int = 1,
                 outputs: Iterable[str] = DEFAULT_OUTPUTS, device: str | torch.device = "cpu"):
        require()
        self._check_construction(model, num_envs, num_threads)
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
        self._batched = batched_model_fields()
        with wp.ScopedDevice(self._wdev):
            try:
                self._m = mjw.put_model(model)
            except AttributeError as e:  # a MuJoCo newer than this MuJoCo Warp knows (setup.py pins the pair)
                raise RuntimeError(
                    f"MuJoCo Warp {mjw.__version__} cannot read a model of MuJoCo {mujoco.__version__} "
                    f"({e}); install a matching pair: pip install -e '.[gpu]' (mujoco>=4.0,<4.2 with "
                    f"mujoco-warp 4.0)") from None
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
        for name in STATE_FIELDS:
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

    def _state(self, name: str):
        return self._array(name, True)

    def _index(self, ids: np.ndarray) -> torch.Tensor:
        """Integer ids as an int64 index tensor on the backend's device."""
        return torch.from_numpy(ids.astype(np.int64)).to(self._tdev)

    def output(self, name: str):
        if name in STATE_FIELDS:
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
        ids, qpos, qvel = self._check_reset(ids, qpos, qvel)
        if ids.size == 0:
            return
        rows = self._index(ids)
        mask = torch.zeros(self._nworld, dtype=torch.bool, device=self._tdev)
        mask[rows] = True
        wmask = wp.from_torch(mask, dtype=wp.bool)

        def work():
            mjw.reset_data(self._m, self._d, reset=wmask)

        self._launch(work)
        self._t["qpos"][rows] = torch.from_numpy(qpos).to(self._tdev, torch.float32)
        self._t["qvel"][rows] = torch.from_numpy(qvel).to(self._tdev, torch.float32)
        for name in _ACC_OUTPUTS:
            if isinstance(getattr(self._d, name, None), wp.array):
                self.tensor(name)[rows] = 0
        self._launch(self._refresh)  # deterministic in qpos/qvel: the other worlds' outputs do not change
        self._forget_failures(ids)

    def step(self, nstep: int = 1) -> None:
        nstep = self._check_nstep(nstep)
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

    def push(self, ids, dvel) -> None:
        ids, dvel = self._check_push(ids, dvel)
        rows = self._index(ids)
        self._t["qvel"][rows, 0:3] += torch.from_numpy(dvel).to(self._tdev, torch.float32)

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
