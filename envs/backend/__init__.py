"""Simulation backends behind the `SimBackend` interface, by name (`make_backend`)."""
from __future__ import annotations

from envs.backend.base import DEFAULT_OUTPUTS, SimBackend
from envs.backend.mjwarp import MjWarpBackend
from envs.backend.mujoco_batch import MujocoBatchBackend

# name -> backend class, all with the same constructor arguments; `mjwarp` needs the `gpu` extra
# (it raises an ImportError naming `pip install -e .[gpu]` when constructed without it)
BACKENDS: dict[str, type[SimBackend]] = {"mujoco_batch": MujocoBatchBackend, "mjwarp": MjWarpBackend}


def make_backend(name: str, model, num_envs: int, num_threads: int, device="cpu", **kwargs) -> SimBackend:
    """Construct the backend registered as `name` over a compiled MjModel. `device` is the env's torch
    device: backends that live on it (MuJoCo Warp) get it; the CPU batch steps on the host for any
    env device (the env moves its tensors)."""
    if name not in BACKENDS:
        raise ValueError(f"unknown simulation backend {name!r}; known: {sorted(BACKENDS)}")
    cls = BACKENDS[name]
    if cls.follows_env_device:
        kwargs["device"] = device
    return cls(model, num_envs, num_threads, **kwargs)


__all__ = ["BACKENDS", "DEFAULT_OUTPUTS", "MjWarpBackend", "MujocoBatchBackend", "SimBackend", "make_backend"]
