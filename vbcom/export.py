"""Export the whole VB-Com composite (both actors, both estimators, the switching rule and its state) as
one TorchScript file, the deployable unit: `forward(proprio, proprio_history, heightmap) -> action`,
`reset(env_ids)` and `diagnostics()` behave exactly as in the Python `VBComPolicy`."""
from __future__ import annotations

import copy
import warnings
from pathlib import Path

import torch

from vbcom.vbcom_policy import VBComPolicy


def script_vbcom(policy: VBComPolicy) -> torch.jit.ScriptModule:
    """A TorchScript copy of `policy` (the Python module is left untouched, rule state included)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # torch >= 2.9 deprecates jit.script, still supported
        return torch.jit.script(copy.deepcopy(policy).eval())


def export_vbcom(policy: VBComPolicy, path: str | Path) -> Path:
    """Write the composite to `path` (one .pt TorchScript file) and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    script_vbcom(policy).save(str(path))
    return path


def load_exported(path: str | Path, device: str = "cpu") -> torch.jit.ScriptModule:
    """Load an exported composite (no project code needed: plain `torch.jit.load`)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"exported VB-Com file not found: {path}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return torch.jit.load(str(path), map_location=device)
