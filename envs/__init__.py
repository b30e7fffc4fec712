"""How the world steps: simulation backend, terrain, commands, sensors and noise, rewards.

The main entry points are re-exported lazily (PEP 562), so `import envs.terrain` stays light and
only `from envs import ParkourEnv` pulls in MuJoCo, torch and rsl-rl.
"""
from __future__ import annotations

import importlib

_EXPORTS = {
    "ParkourEnv": "envs.parkour_env",
    "ParkourGymEnv": "envs.gym_env",
    "EnvCfg": "envs.config",
    "load_env_cfg": "envs.config",
    "InitStateCfg": "envs.config",
    "LateObstacleCfg": "envs.config",
    "CommandsCfg": "envs.commands",
    "GoalCommands": "envs.commands",
    "ObservationsCfg": "envs.observations",
    "GROUPS": "envs.observations",
    "TerminationCfg": "envs.terminations",
    "EpisodeMetrics": "envs.episode_metrics",
    "METRIC_NAMES": "envs.episode_metrics",
    "Terrain": "envs.terrain",
    "TerrainCfg": "envs.terrain",
    "HeightScanner": "envs.sensors",
    "Perception": "envs.perception",
    "PerceptionCfg": "envs.perception",
}

__all__ = sorted(_EXPORTS)


def _register_gymnasium_ids() -> None:
    """gymnasium.make("VBCom/G1Parkour-v0") and "VBCom/H1Parkour-v0" (the class loads only on make)."""
    try:
        from gymnasium.envs.registration import register, registry
    except ImportError:  # gymnasium is a dependency; without it only the ids are missing
        return
    for robot in ("g1", "h1"):
        env_id = f"VBCom/{robot.upper()}Parkour-v0"
        if env_id not in registry:
            register(id=env_id, entry_point="envs.gym_env:ParkourGymEnv", kwargs={"robot": robot},
                     disable_env_checker=False)


_register_gymnasium_ids()


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'envs' has no attribute '{name}'; exported: {__all__}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value
    return value
