"""A regular grid of the terrain's top surface, used for heightmaps, base height and "fell into a gap".

Layout: `heights[ix, iy]` is the surface height at the cell centre
`(origin[0] + ix * resolution, origin[1] + iy * resolution)` (x major, like the world's course axis).
The value is the highest top of any static box covering the cell centre (the pit floor inside a gap).

Sampling is nearest-cell, not bilinear: hurdles and walls are boxes with vertical faces, and a bilinear
read would turn every face into a one-cell ramp. Points outside the grid read the nearest edge cell;
the grid spans the terrain's flat border, so this is the border floor height.
"""
from __future__ import annotations

import math

import numpy as np
import torch

# float32 represents every integer up to 2**24 exactly
_FLOAT32_EXACT_INT = 2 ** 24


class HeightGrid:
    """Surface heights on a regular xy grid; `sample` is vectorised over any batch shape."""

    def __init__(self, heights: torch.Tensor | np.ndarray, origin: tuple[float, float], resolution: float):
        heights = torch.as_tensor(heights, dtype=torch.float32)
        if heights.ndim != 2 or min(heights.shape) < 1:
            raise ValueError(f"heights must be a non-empty 2-D array (nx, ny), got shape {tuple(heights.shape)}")
        if not resolution > 0.0:
            raise ValueError(f"resolution must be > 0, got {resolution}")
        self.heights = heights
        self.origin = (float(origin[0]), float(origin[1]))
        self.resolution = float(resolution)

    @classmethod
    def covering(cls, x_range: tuple[float, float], y_range: tuple[float, float], resolution: float,
                 fill: float) -> "HeightGrid":
        """A grid whose cell centres all lie inside the rectangle (a partial last strip is left out)."""
        nx = int(math.floor((x_range[1] - x_range[0]) / resolution + 1e-9))
        ny = int(math.floor((y_range[1] - y_range[0]) / resolution + 1e-9))
        if nx < 1 or ny < 1:
            raise ValueError(f"rectangle x {x_range} y {y_range} is smaller than one cell of {resolution} m")
        origin = (x_range[0] + resolution / 2, y_range[0] + resolution / 2)
        return cls(torch.full((nx, ny), float(fill)), origin, resolution)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.heights.shape)

    @property
    def device(self) -> torch.device:
        return self.heights.device

    def cell_centres_x(self) -> np.ndarray:
        return self.origin[0] + self.resolution * np.arange(self.shape[0])

    def cell_centres_y(self) -> np.ndarray:
        return self.origin[1] + self.resolution * np.arange(self.shape[1])

    def _cell_span(self, lo: float, hi: float, axis: int) -> slice:
        """Indices of the cells whose centre lies in [lo, hi] along one axis (both ends inclusive)."""
        o, r, n = self.origin[axis], self.resolution, self.shape[axis]
        first = max(0, math.ceil((lo - o) / r - 1e-6))
        last = min(n - 1, math.floor((hi - o) / r + 1e-6))
        return slice(first, last + 1) if last >= first else slice(0, 0)

    def add_box(self, center, half_size) -> None:
        """Raise the cells whose centre the box covers to the box's top (highest top wins)."""
        cx, cy, cz = (float(v) for v in center)
        hx, hy, hz = (float(v) for v in half_size)
        sx = self._cell_span(cx - hx, cx + hx, 0)
        sy = self._cell_span(cy - hy, cy + hy, 1)
        block = self.heights[sx, sy]
        block.clamp_(min=cz + hz)

    def sample(self, xy: torch.Tensor) -> torch.Tensor:
        """Nearest-cell heights at world points `xy` (..., 2) -> (...), on `xy`'s device."""
        if xy.shape[-1] != 2:
            raise ValueError(f"xy must have a last dimension of 2 (x, y), got shape {tuple(xy.shape)}")
        dtype = xy.dtype if xy.is_floating_point() else torch.get_default_dtype()  # integer points: as floats
        fx = self.cell_coord_(xy[..., 0].to(dtype, copy=True), 0)
        fy = self.cell_coord_(xy[..., 1].to(dtype, copy=True), 1)
        return self.take(self.flat_index_(fx, fy))

    def cell_coord_(self, u: torch.Tensor, axis: int) -> torch.Tensor:
        """In place: world coordinates `u` along `axis` (0: x, 1: y) -> nearest-cell coordinates.

        The result, clamped to [0, n - 1], truncates to the nearest cell's index: for a clamped value
        truncation equals floor, so this is floor((u - origin) / resolution + 0.5) clamped to the grid,
        computed with the same float operations (same rounding at cell boundaries) as a plain formula."""
        n = self.heights.shape[axis]
        return u.sub_(self.origin[axis]).div_(self.resolution).add_(0.5).clamp_(0, n - 1)

    def flat_index_(self, fx: torch.Tensor, fy: torch.Tensor, out: torch.Tensor | None = None,
                    finite: bool = False) -> torch.Tensor:
        """Nearest-cell coordinates from `cell_coord_` (consumed: both are edited) -> the row-major index
        ix * ny + iy of each cell into `heights.view(-1)`: int64, or written into `out` (a preallocated
        int64 or int32 tensor of their shape). A NaN point reads cell 0 rather than indexing out of
        range; `finite=True` promises there is none (the caller checked its inputs) and skips that pass."""
        ny = self.heights.shape[1]
        if out is None:
            out = torch.empty(fx.shape, dtype=torch.long, device=fx.device)
        if self.heights.numel() <= _FLOAT32_EXACT_INT:  # integer arithmetic in float32 is exact here
            flat = fx.trunc_().mul_(ny).add_(fy.trunc_())
            return out.copy_(flat if finite else flat.nan_to_num_(0.0))
        if out.dtype != torch.long:
            raise ValueError(f"a grid of {self.heights.numel()} cells needs an int64 index, got {out.dtype}")
        out.copy_(fx if finite else fx.nan_to_num_(0.0)).mul_(ny)
        return out.add_((fy if finite else fy.nan_to_num_(0.0)).long())

    @property
    def index_dtype(self) -> torch.dtype:
        """The narrowest integer type `flat_index_` can write this grid's indices into (int32 gathers faster)."""
        return torch.int32 if self.heights.numel() <= _FLOAT32_EXACT_INT else torch.long

    def take(self, flat_index: torch.Tensor) -> torch.Tensor:
        """Heights at row-major cell indices (any shape) -> same shape, on the index's device."""
        heights = self.heights.to(flat_index.device).reshape(-1)
        return heights.index_select(0, flat_index.reshape(-1)).view(flat_index.shape)

    def copy(self) -> "HeightGrid":
        """An independent grid (e.g. a perceived map that lags the physical one)."""
        return HeightGrid(self.heights.clone(), self.origin, self.resolution)

    def to(self, device: torch.device | str) -> "HeightGrid":
        return HeightGrid(self.heights.to(device), self.origin, self.resolution)
