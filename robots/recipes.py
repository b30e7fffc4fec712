"""Per-robot geometry choices for the builder (what the reference MJCF cannot tell us).

Everything else the builder needs comes from `cfg/robot/<name>.yaml` (kept joints in action order,
PD gains, collision links, feet, sole sites) and from the reference file (kinematics, inertia, limits).
A link not listed in `shapes` gets a capsule fitted to its mesh; "foot" links get sole spheres.
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class BuildRecipe:
    """Shape choices for one robot."""

    # reference link name -> "capsule" | "box" | "foot" | "none" (default "capsule")
    shapes: dict[str, str] = field(default_factory=dict)
    # radius of the sole spheres (m): large enough to roll over box edges, small enough that a row of
    # them stays inside the footprint
    foot_sphere_radius: float = 0.015
    # sole spheres from heel to toe (3: heel, mid-foot, toe, so the mid-sole can bear on an edge)
    foot_sphere_rows: int = 3
    # minimum lateral reach (m) of the sole contact points from the foot's centre line; None keeps the
    # reference footprint
    min_sole_half_width: float | None = None


RECIPES: dict[str, BuildRecipe] = {
    "g1": BuildRecipe(shapes={
        # pelvis and torso are wide, flat blocks; boxes follow them better than capsules
        "pelvis": "box",
        "torso_link": "box",
        # the foot: ankle roll is locked, so the roll link (which carries the sole) merges into the
        # ankle pitch link; the tiny pitch link itself sits inside the foot's volume and gets no geom
        "left_ankle_roll_link": "foot",
        "right_ankle_roll_link": "foot",
        "left_ankle_pitch_link": "none",
        "right_ankle_pitch_link": "none",
    }),
    "h1": BuildRecipe(
        shapes={
            "pelvis": "box",
            "torso_link": "box",
            "left_ankle_link": "foot",
            "right_ankle_link": "foot",
        },
        # Unitree's H1 foot mesh is a 3 cm wide blade. With H1 having no ankle roll joint, a line
        # contact would let each leg roll freely about its sole (the rotation-pinned standing test
        # collapses: the legs splay). Contact points 3 cm either side of the centre line (6 cm wide
        # sole, the width of H1's toe cross-bar) give the foot a roll moment, as the real robot has.
        min_sole_half_width=0.03,
    ),
}
