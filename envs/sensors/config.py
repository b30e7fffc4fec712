"""Heightmap sample patterns of the actor and the critic (the env embeds HeightmapCfg)."""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ScanPatternCfg:
    """A robot-frame grid of sample points, both ends of each range included."""

    forward_range: tuple[float, float] = (-0.35, 0.85)  # m along the robot's heading
    lateral_range: tuple[float, float] = (-0.35, 0.35)  # m to the robot's left (+) and right (-)
    spacing: float = 0.05  # m between points; 0.05 resolves a 0.1 m thick hurdle with two points


@dataclass
class HeightmapCfg:
    """The actor's map (the paper: forward -0.35..0.85, lateral -0.35..0.35) and the critic's 1.6 m x 1.0 m map."""

    actor: ScanPatternCfg = field(default_factory=ScanPatternCfg)  # 25 x 15 = 375 points
    critic: ScanPatternCfg = field(
        default_factory=lambda: ScanPatternCfg(forward_range=(-0.4, 1.2), lateral_range=(-0.5, 0.5), spacing=0.05)
    )  # 33 x 21 = 693 points
