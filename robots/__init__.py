"""Robot models and their configuration: `robots.load("g1")` -> `RobotCfg`, `robots.available()`.

The MJCF models (robots/<name>/<name>.xml) are generated from Unitree's reference files by
`python -m robots.build`; the configuration is strict YAML in cfg/robot/<name>.yaml.
"""
from __future__ import annotations

from pathlib import Path

from robots.configclass import ConfigError, from_yaml
from robots.robot_cfg import REPO_ROOT, RobotCfg

# registry: robot name -> its configuration file (relative to the repository root)
ROBOTS: dict[str, str] = {
    "g1": "cfg/robot/g1.yaml",
    "h1": "cfg/robot/h1.yaml",
}


class UnknownRobotError(KeyError):
    """A robot name that is not in the registry; the message lists the known robots."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


def available() -> list[str]:
    """Names `load` accepts."""
    return sorted(ROBOTS)


def cfg_path(name: str) -> Path:
    """The YAML file of robot `name` (unknown names raise, listing the known robots)."""
    if name not in ROBOTS:
        raise UnknownRobotError(f"unknown robot '{name}'; known robots: {available()}")
    return REPO_ROOT / ROBOTS[name]


def load(name: str, path: str | Path | None = None) -> RobotCfg:
    """Load robot `name` from its registered YAML (or from `path`), strictly: bad keys raise ConfigError."""
    cfg = from_yaml(RobotCfg, path if path is not None else cfg_path(name))
    if cfg.name != name:
        raise ConfigError(f"{path or cfg_path(name)}: name '{cfg.name}' does not match the requested robot '{name}'")
    return cfg


__all__ = ["ConfigError", "RobotCfg", "ROBOTS", "UnknownRobotError", "available", "cfg_path", "load"]
