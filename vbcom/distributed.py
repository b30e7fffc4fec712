"""torch.distributed set-up for multi-process training under torchrun (gloo on CPU, nccl on CUDA).

rsl-rl's runner only supports CUDA (nccl, device cuda:<local rank>); VB-Com trains on CPU machines too,
so each process (one env batch each) joins a gloo group there.
"""
from __future__ import annotations

import atexit
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistInfo:
    world_size: int
    global_rank: int
    local_rank: int

    @property
    def is_distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.global_rank == 0


def dist_info() -> DistInfo:
    """Ranks from torchrun's environment variables (a single process when they are absent)."""
    return DistInfo(int(os.getenv("WORLD_SIZE", "1")), int(os.getenv("RANK", "0")), int(os.getenv("LOCAL_RANK", "0")))


def init_distributed(device: str) -> DistInfo:
    """Join the process group for `device` (no-op for one process); validates ranks and the CUDA device."""
    info = dist_info()
    if not info.is_distributed:
        return info
    if not 0 <= info.global_rank < info.world_size or not 0 <= info.local_rank < info.world_size:
        raise ValueError(f"ranks out of range: RANK={info.global_rank}, LOCAL_RANK={info.local_rank}, "
                         f"WORLD_SIZE={info.world_size}")
    kind = torch.device(device).type
    if kind == "cuda":
        expected = f"cuda:{info.local_rank}"
        if device != expected:
            raise ValueError(f"device '{device}' does not match local rank {info.local_rank}: expected '{expected}'")
        torch.cuda.set_device(info.local_rank)
        backend = "nccl"
    elif kind == "cpu":
        backend = "gloo"
    else:
        raise ValueError(f"distributed training supports cpu (gloo) and cuda (nccl) devices, got '{device}'")
    if not dist.is_initialized():
        dist.init_process_group(backend=backend, rank=info.global_rank, world_size=info.world_size)
        atexit.register(leave_process_group)
    return info


def leave_process_group() -> None:
    """Destroy the process group before the interpreter exits. Left to the C++ teardown, gloo's threads
    sometimes aborted a rank at exit ("terminate called without an active exception"), after training had
    finished: a run that succeeded then exited with SIGABRT (1 of 6 two-process test runs)."""
    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


def device_for_rank(device: str) -> str:
    """'cuda' becomes 'cuda:<local rank>' under torchrun; other devices pass through."""
    if device == "cuda":
        return f"cuda:{dist_info().local_rank}"
    return device
