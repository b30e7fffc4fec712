"""Registry of heightmap noises: small functions `fn(heights, level, shape, generator, *, scale, sign, floor)`.

`heights` is the perceived map `(N, nx*ny)`, x (forward) major: cell (ix, iy) is column `ix*ny + iy`, ix = 0
the rearmost row, ix = nx-1 the farthest ahead; iy = 0 the rightmost column (-y), iy = ny-1 the leftmost.
`level` is a float or a `(N,)` tensor in [0, 1] (per-robot levels for the curriculum); level 0 returns the
map unchanged. `scale` (m) is the size at level 1; `sign` `(N,)` of +-1 is the floating direction (drawn
from `generator` when None). `floor` `(N,)` is the course's floor level in the map's frame (floor height
minus base height, about -0.73 m for a standing G1): what a featureless world would read. Every function
returns a new tensor and never edits its input.
"""
from __future__ import annotations

from typing import Callable

import torch

NoiseFn = Callable[..., torch.Tensor]
NOISES: dict[str, NoiseFn] = {}


def register(name: str) -> Callable[[NoiseFn], NoiseFn]:
    def add(fn: NoiseFn) -> NoiseFn:
        NOISES[name] = fn
        return fn

    return add


def _per_robot(level: float | torch.Tensor, heights: torch.Tensor) -> torch.Tensor:
    """Level as an (N, 1) tensor on the map's device."""
    lv = torch.as_tensor(level, dtype=heights.dtype, device=heights.device)
    return lv.reshape(-1, 1).expand(heights.shape[0], 1)


def _randn(heights: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    return torch.randn(heights.shape, generator=generator, device=heights.device, dtype=heights.dtype)


def _replace_band(heights, band, scale, generator):
    """Cells where `band` (N, nx*ny) is True become N(mean of the robot's clean map, scale^2) samples."""
    mean = heights.mean(dim=1, keepdim=True)
    noise = mean + scale * _randn(heights, generator)
    return torch.where(band, noise, heights)


@register("gaussian")
def gaussian(heights, level, shape, generator=None, *, scale=1.0, sign=None, floor=None):
    """Additive noise, std = level * scale (level 0.1 is the training noise)."""
    # (level * scale) * draw + heights, evaluated in place in the fresh draw
    return _randn(heights, generator).mul_(_per_robot(level, heights) * scale).add_(heights)


@register("forward")
def forward_shift(heights, level, shape, generator=None, *, scale=1.0, sign=None, floor=None):
    """The farthest round(level * nx) rows (a band growing from the front edge back toward the robot) become
    Gaussian noise: the perception range shrinks along the heading; level 1 is a map of pure noise."""
    nx, ny = shape
    rows = torch.round(_per_robot(level, heights) * nx)  # (N, 1) band length in rows
    ix = torch.arange(nx * ny, device=heights.device) // ny  # row index of each column
    return _replace_band(heights, ix.unsqueeze(0) >= nx - rows, scale, generator)


@register("lateral")
def lateral_shift(heights, level, shape, generator=None, *, scale=1.0, sign=None, floor=None):
    """The leftmost round(level * ny) columns (a band growing from the +y edge sideways) become Gaussian
    noise; level 1 is a map of pure noise."""
    nx, ny = shape
    cols = torch.round(_per_robot(level, heights) * ny)
    iy = torch.arange(nx * ny, device=heights.device) % ny
    return _replace_band(heights, iy.unsqueeze(0) >= ny - cols, scale, generator)


@register("floating")
def floating(heights, level, shape, generator=None, *, scale=1.0, sign=None, floor=None):
    """The whole map moves up (sign +1) or down (-1) by level * scale metres."""
    if sign is None:
        sign = torch.randint(0, 2, (heights.shape[0],), generator=generator, device=heights.device) * 2 - 1
    offset = _per_robot(level, heights) * scale * sign.to(heights.dtype).reshape(-1, 1)
    return heights + offset


@register("zero")
def zero(heights, level, shape, generator=None, *, scale=1.0, sign=None, floor=None):
    """Sensor off: with probability `level` at each step (1: always off) a robot's map reads featureless
    ground at the course's floor level `floor` (N,). The map holds terrain height minus base height, so an
    all-zeros map would mean terrain at pelvis height all around, a wall, not a blank sensor; the paper's
    zero heightmap (legged_gym's frame, where 0 is the nominal floor) means flat ground."""
    if floor is None:
        raise ValueError("the 'zero' noise needs floor (N,): the floor level in the map's frame "
                         "(floor height - base height)")
    draw = torch.rand((heights.shape[0], 1), generator=generator, device=heights.device, dtype=heights.dtype)
    blank = _per_robot(floor, heights).expand_as(heights)
    return torch.where(draw < _per_robot(level, heights), blank, heights)
