"""Fit primitive collision shapes (capsule, box, sole spheres) to a link's mesh vertices.

Fits are deliberately simple and reproducible (no optimisation): a capsule along the vertices'
principal axis, a box as the link-frame bounding box, feet as a grid of spheres whose lowest points lie
on the reference sole plane. All results are in the link frame of the vertices.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.spatial import mat_to_quat

# A capsule's radius is this percentile of the vertices' distances from its axis: the full maximum
# would let a single protruding bolt or motor flange inflate the whole link.
CAPSULE_RADIUS_PERCENTILE = 90.0


@dataclass
class Shape:
    """One primitive geom in a link frame: MuJoCo type name, size, and either fromto or pos/quat."""

    type: str
    size: tuple[float, ...]
    pos: np.ndarray | None = None
    quat: np.ndarray | None = None
    fromto: np.ndarray | None = None


def fit_capsule(vertices: np.ndarray) -> Shape:
    """Capsule along the principal axis of `vertices`, spanning their extent along it."""
    if len(vertices) < 4:
        raise ValueError("fit_capsule needs a mesh (at least 4 vertices)")
    centre = vertices.mean(axis=0)
    rel = vertices - centre
    _, _, vt = np.linalg.svd(rel, full_matrices=False)
    axis = vt[0]
    t = rel @ axis
    radial = np.linalg.norm(rel - np.outer(t, axis), axis=1)
    radius = float(np.percentile(radial, CAPSULE_RADIUS_PERCENTILE))
    lo, hi = t.min() + radius, t.max() - radius
    if hi <= lo:  # short, fat part: a sphere-like capsule at the middle
        lo = hi = 0.5 * (t.min() + t.max())
        hi += 1e-4
    return Shape("capsule", (radius,), fromto=np.concatenate([centre + lo * axis, centre + hi * axis]))


def fit_box(vertices: np.ndarray) -> Shape:
    """Axis-aligned (link-frame) bounding box of `vertices`."""
    if len(vertices) < 4:
        raise ValueError("fit_box needs a mesh (at least 4 vertices)")
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    return Shape("box", tuple(float(v) for v in 0.5 * (hi - lo)), pos=0.5 * (lo + hi),
                 quat=mat_to_quat(np.eye(3)))


@dataclass
class Sole:
    """A foot's contact rectangle in its link frame: where the sole spheres touch a flat ground."""

    z: float  # height of the sole plane (lowest point of the reference's foot collision geometry)
    front_x: float
    back_x: float
    front_half_width: float
    back_half_width: float

    def corners(self) -> np.ndarray:
        """Contact corners, in the order front-left, front-right, back-left, back-right (+y is left)."""
        return np.array([
            [self.front_x, self.front_half_width, self.z],
            [self.front_x, -self.front_half_width, self.z],
            [self.back_x, self.back_half_width, self.z],
            [self.back_x, -self.back_half_width, self.z],
        ])

    def widened(self, half_width: float | None) -> "Sole":
        """The same sole with at least `half_width` of lateral reach (None: unchanged)."""
        if half_width is None:
            return self
        return Sole(self.z, self.front_x, self.back_x, max(self.front_half_width, half_width),
                    max(self.back_half_width, half_width))


def sole_from_spheres(centres: np.ndarray, radii: np.ndarray) -> Sole:
    """Sole of a foot whose reference collision geometry is corner spheres (Unitree G1): their contact points."""
    z = float(np.min(centres[:, 2] - radii))
    xs = centres[:, 0]
    front, back = centres[xs >= xs.mean()], centres[xs < xs.mean()]
    if len(front) == 0 or len(back) == 0:
        raise ValueError("foot spheres must span the sole front to back")
    return Sole(z, float(front[:, 0].mean()), float(back[:, 0].mean()),
                float(np.abs(front[:, 1]).max()), float(np.abs(back[:, 1]).max()))


def sole_from_mesh(vertices: np.ndarray, radius: float, tolerance: float = 0.005) -> Sole:
    """Sole of a foot mesh: the outline of the vertices within `tolerance` of the lowest one, inset by
    `radius` so that spheres of that radius on the contact points stay inside the outline."""
    z = float(vertices[:, 2].min())
    low = vertices[vertices[:, 2] < z + tolerance]
    half = max(float(np.abs(low[:, 1]).max()) - radius, 0.0)
    return Sole(z, float(low[:, 0].max()) - radius, float(low[:, 0].min()) + radius, half, half)


def sole_spheres(sole: Sole, radius: float, rows: int = 3) -> list[Shape]:
    """Spheres of `radius` resting on the sole's contact points: `rows` from heel to toe, two across
    (one on the centre line if the sole has no width). Each sphere's lowest point lies on the sole
    plane, so the standing height equals the reference's."""
    xs = np.linspace(sole.back_x, sole.front_x, rows)
    shapes = []
    for x in xs:
        frac = (x - sole.back_x) / (sole.front_x - sole.back_x)
        y = sole.back_half_width + frac * (sole.front_half_width - sole.back_half_width)
        for side in ([y, -y] if y > 1e-4 else [0.0]):
            shapes.append(Shape("sphere", (radius,), pos=np.array([x, side, sole.z + radius]),
                                quat=np.array([1.0, 0, 0, 0])))
    return shapes
