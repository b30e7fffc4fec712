"""Export the whole VB-Com composite (both actors, both estimators, the switching rule and its state) as
one TorchScript file, the deployable unit: `forward(proprio, proprio_history, heightmap) -> action`,
`reset(env_ids)` and `diagnostics()` behave exactly as in the Python `VBComPolicy`.

The switching rule keeps per-robot state, so the batch size is fixed when the composite is built
(`VBComPolicy(num_envs=...)`, `play.py --export-batch N`). The file records it with the input sizes
in `vbcom_meta.json` (read it with `exported_meta(path)`): batch, proprio, proprio_history and
heightmap widths, the number of actions, robot and the checkpoints it came from."""
from __future__ import annotations

import copy
import json
import warnings
from pathlib import Path

import torch

from vbcom.vbcom_policy import VBComPolicy


def script_vbcom(policy: VBComPolicy) -> torch.jit.ScriptModule:
    """A TorchScript copy of `policy` (the Python module is left untouched, rule state included)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)  # torch >= 2.9 deprecates jit.script, still supported
        return torch.jit.script(copy.deepcopy(policy).eval())


META_FILE = "vbcom_meta.json"


def export_vbcom(policy: VBComPolicy, path: str | Path, meta: dict | None = None) -> Path:
    """Write the composite to `path` (one .pt TorchScript file) and return the path; `meta` (input sizes,
    robot, ...) is stored beside the code as vbcom_meta.json, with the batch size added."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    info = {"batch_size": int(policy.rule.use_vision.shape[0]), **(meta or {})}
    script_vbcom(policy).save(str(path), _extra_files={META_FILE: json.dumps(info, sort_keys=True)})
    return path


def exported_meta(path: str | Path) -> dict:
    """The sizes recorded in an exported file ({} for files written before they were recorded)."""
    files = {META_FILE: ""}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.jit.load(str(path), map_location="cpu", _extra_files=files)
    return json.loads(files[META_FILE]) if files[META_FILE] else {}


def load_exported(path: str | Path, device: str = "cpu") -> torch.jit.ScriptModule:
    """Load an exported composite (no project code needed: plain `torch.jit.load`)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"exported VB-Com file not found: {path}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return torch.jit.load(str(path), map_location=device)
