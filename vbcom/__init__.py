"""Learning: networks, the PPO extension with velocity and return estimators, runners, composition, evaluation.

Entry points are re-exported lazily (PEP 562) so that importing a light submodule stays light.
"""
from __future__ import annotations

import importlib

_EXPORTS = {
    "VBComPPO": "vbcom.ppo",
    "VBComRunner": "vbcom.runner",
    "load_policy": "vbcom.checkpoint",
    "LoadedPolicy": "vbcom.checkpoint",
    "CheckpointMismatchError": "vbcom.checkpoint",
    "compose": "vbcom.config",
    "experiment_from_dict": "vbcom.config",
    "ExperimentCfg": "vbcom.config",
    "VBComPolicy": "vbcom.vbcom_policy",
    "SwitchRule": "vbcom.switching",
    "SwitchCfg": "vbcom.switching",
    "export_vbcom": "vbcom.export",
    "load_exported": "vbcom.export",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'vbcom' has no attribute '{name}'; exported: {__all__}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value
