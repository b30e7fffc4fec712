"""Simulation backends behind the `SimBackend` interface, by name (`make_backend`)."""
from __future__ import annotations

from envs.backend.base import DEFAULT_OUTPUTS, SimBackend
from envs.backend.mujoco_batch import MujocoBatchBackend

# name -> backend class; a GPU backend (MuJoCo Warp) registers here with the same constructor arguments
BACKENDS: dict[str, type[SimBackend]] = {"mujoco_batch": MujocoBatchBackend}


def make_backend(name: str, model, num_envs: int, num_threads: int, **kwargs) -> SimBackend:
    """Construct the backend registered as `name` over a compiled MjModel."""
    if name not in BACKENDS:
        raise ValueError(f"unknown simulation backend {name!r}; known: {sorted(BACKENDS)}")
    return BACKENDS[name](model, num_envs, num_threads, **kwargs)


__all__ = ["BACKENDS", "DEFAULT_OUTPUTS", "MujocoBatchBackend", "SimBackend", "make_backend"]
