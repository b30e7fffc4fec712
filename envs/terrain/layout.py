"""What one terrain tile is made of: static boxes, gaps in the floor, goals and a spawn point."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Box kinds and how add_to_spec draws them: (rgba, visual group). Groups 0-2 are shown by MuJoCo's
# viewer by default and can be toggled one by one.
BOX_STYLE = {
    "floor": ((0.55, 0.57, 0.60, 1.0), 0),
    "pit": ((0.20, 0.20, 0.24, 1.0), 0),
    "hurdle": ((0.95, 0.60, 0.15, 1.0), 1),
    "obstacle": ((0.80, 0.25, 0.25, 1.0), 2),
}


@dataclass
class TileLayout:
    """One tile's features in world coordinates; the floor itself is built by Terrain from `gaps`."""

    goals: np.ndarray  # (num_goals, 2) world xy, in course order
    spawn: np.ndarray  # (3,) world xyz: the course start on the floor (z = floor top)
    boxes: list[tuple[float, float, float, float, float, float]] = field(default_factory=list)  # centre, half sizes
    kinds: list[str] = field(default_factory=list)  # one BOX_STYLE key per box
    gaps: list[tuple[float, float]] = field(default_factory=list)  # world x intervals without floor (full tile width)

    def add_box(self, kind: str, center, half_size) -> None:
        if kind not in BOX_STYLE:
            raise ValueError(f"unknown box kind '{kind}'; valid kinds: {list(BOX_STYLE)}")
        self.boxes.append(tuple(float(v) for v in (*center, *half_size)))
        self.kinds.append(kind)
