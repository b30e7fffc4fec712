"""Robot sensors computed from the simulation state (heightmaps)."""
from envs.sensors.config import HeightmapCfg, ScanPatternCfg
from envs.sensors.heightmap import HeightScanner, yaw_from_quat

__all__ = ["HeightmapCfg", "ScanPatternCfg", "HeightScanner", "yaw_from_quat"]
