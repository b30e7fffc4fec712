"""Where the terrain has an edge: the band of height-grid cells next to a step in height.

Used by the `feet_edge` reward term (Extreme Parkour's penalty on feet placed at terrain edges): a sole
corner over an edge cell means the foot stands on, or hangs over, the lip of a gap, hurdle or obstacle,
which is where a humanoid's foot slips off or wedges. The band is computed once from the static terrain.
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from envs.terrain.height_grid import HeightGrid


def edge_grid(grid: HeightGrid, min_step: float, width: float) -> HeightGrid:
    """A grid of the same cells: 1.0 within `width` m of a height step, else 0.0.

    A step is a difference of more than `min_step` m between two cells that share a side; both cells of
    the pair are marked (the lip and the cell beyond it), then the marks grow by round(width / resolution)
    cells in x and y (a square neighbourhood), so `width` 0 keeps only the pairs themselves.
    """
    if not min_step > 0.0:
        raise ValueError(f"edge min_step must be > 0 m, got {min_step}")
    if not width >= 0.0:
        raise ValueError(f"edge width must be >= 0 m, got {width}")
    h = grid.heights
    marked = torch.zeros(h.shape, dtype=torch.bool, device=h.device)
    step_x = (h[1:, :] - h[:-1, :]).abs() > min_step
    marked[1:, :] |= step_x
    marked[:-1, :] |= step_x
    step_y = (h[:, 1:] - h[:, :-1]).abs() > min_step
    marked[:, 1:] |= step_y
    marked[:, :-1] |= step_y
    grow = int(round(width / grid.resolution))
    band = marked.to(torch.float32)
    if grow > 0:
        band = F.max_pool2d(band[None, None], kernel_size=2 * grow + 1, stride=1, padding=grow)[0, 0]
    return HeightGrid(band, grid.origin, grid.resolution)
