"""`precision: auto`: bf16 autocast only where the hardware computes bf16 natively.

On a CPU without native bf16 (no AMX-BF16, no AVX512-BF16) autocast emulates it and made the update
3.9x slower than float32 (issue 10); with AMX it was 2.5x faster (cfg/train/base.yaml). So `auto` reads
the CPU flags (/proc/cpuinfo on Linux) and, on CUDA, torch.cuda.is_bf16_supported().
"""
from __future__ import annotations

from pathlib import Path

import torch

NATIVE_BF16_FLAGS = ("amx_bf16", "avx512_bf16")
PRECISIONS = ("auto", "float32", "bf16")


def _cpuinfo_field(key: str, cpuinfo: str | Path) -> str | None:
    """The value of `key` in the first processor entry of /proc/cpuinfo (None where absent)."""
    path = Path(cpuinfo)
    try:
        lines = path.read_text().splitlines() if path.is_file() else []
    except OSError:
        return None
    for line in lines:
        if line.startswith(key):
            return line.split(":", 1)[1].strip()
    return None


def cpu_flags(cpuinfo: str | Path = "/proc/cpuinfo") -> set[str]:
    """The CPU feature flags of the first processor entry (empty where the file does not exist)."""
    return set((_cpuinfo_field("flags", cpuinfo) or "").split())


def cpu_model(cpuinfo: str | Path = "/proc/cpuinfo") -> str:
    """The CPU's model name, for benchmark headers and model cards (platform's guess off Linux)."""
    import platform

    return _cpuinfo_field("model name", cpuinfo) or platform.processor() or platform.machine() or "unknown CPU"


def resolve_precision(requested: str, device: str | torch.device, flags: set[str] | None = None) -> tuple[str, str]:
    """(float32 | bf16, why) for `requested` (auto | float32 | bf16) on `device`."""
    if requested not in PRECISIONS:
        raise ValueError(f"precision must be one of {list(PRECISIONS)}, got {requested!r}")
    if requested != "auto":
        return requested, "set explicitly"
    if torch.device(device).type == "cuda":
        if torch.cuda.is_bf16_supported():
            return "bf16", "auto: this CUDA device supports bf16"
        return "float32", "auto: this CUDA device has no bf16 support"
    flags = cpu_flags() if flags is None else flags
    native = [f for f in NATIVE_BF16_FLAGS if f in flags]
    if native:
        return "bf16", f"auto: the CPU computes bf16 natively ({', '.join(native)})"
    return "float32", "auto: the CPU has no native bf16 (no amx_bf16 / avx512_bf16 flag): bf16 would be emulated"
