"""The optional import of Warp and MuJoCo Warp (the `gpu` extra), shared by the mjwarp backend's modules.

The CPU path must import without them: `wp` and `mjw` are None and `IMPORT_ERROR` says why."""
from __future__ import annotations

try:
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING  # no init banner, no per-module load lines (warnings stay)
    import mujoco_warp as mjw
except ImportError as _err:  # pragma: no cover - exercised only where the extra is absent
    wp = mjw = None
    IMPORT_ERROR: ImportError | None = _err
else:
    IMPORT_ERROR = None


def available() -> bool:
    """True when warp and mujoco_warp import (the `gpu` extra is installed)."""
    return IMPORT_ERROR is None


def require() -> None:
    """Raise the ImportError that names the extra to install when it is missing."""
    if IMPORT_ERROR is not None:
        raise ImportError(f"sim.backend 'mjwarp' needs MuJoCo Warp: pip install -e '.[gpu]' ({IMPORT_ERROR})")
