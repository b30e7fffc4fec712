"""Terrain physics whose cost does not grow with the terrain: each simulation holds only its own course.

A robot only ever touches the tile it is on (and a margin into its neighbours). With `collision:
course` the scene gets a pool of `size` box geoms, all held by one static body at the world origin
(welded to the world), instead of the ~760 static boxes of the whole terrain, and every simulation places
its pool onto its own tile at reset through the backend's `place_static_boxes` (envs/backend/base.py):
each backend writes the per-simulation fields its collision detection reads (MuJoCo: geom_pos/size/
aabb/rbound/rgba and a refit of the body's BVH, stored in the body's inertial frame, which is therefore
pinned to the body origin; MuJoCo Warp: the same geom fields and the static geoms' world poses).

One body rather than one body per box (the first version): every body costs kinematics, com, inertia,
broadphase and constraint bookkeeping in every step, parked or not; measured on G1 with 36 slots, the
one-body pool steps ~1.4x faster (bench/env_throughput.py --terrain-compare). The BVH's shape is fixed
at compile time over slots laid out along x in slot order, and each tile fills its slots in order of
the boxes' x centres, parked slots last, so that a subtree holds boxes near each other along the
course and MuJoCo's midphase prunes most pairs. The pool boxes are
exactly the terrain's boxes whose footprint overlaps the tile grown by `margin` (same centre, half sizes, friction, collision
classes), so a robot on its course meets the same surfaces as in the global scene; unused slots are
parked far below the ground. Beyond the margin a simulation has no ground (a robot that wanders that
far falls and its episode ends); the height grid used for sensing stays global.

Rendering draws a simulation's own pool (envs/render.py reads the simulation's model), so a frame
shows the robot's course and its margin, not the other courses. Every terrain box costs collision
time in every physics step, visual-only copies included (measured: 758 contype-0 copies made the step
slower than the global scene), so there are none. `collision: global` keeps the old scene, for
comparison (bench/env_throughput.py --terrain-collision).
"""
from __future__ import annotations

import mujoco
import numpy as np

from envs.terrain.layout import BOX_STYLE

POOL_BODY = "course_boxes"  # the body holding the pool; its geoms are course_boxes_<slot>
PARK_Z = -50.0  # m: where unused slots wait, far below every floor and pit
_PARK_HALF = 0.01  # m: half size of a parked slot


def boxes_near_tiles(boxes: np.ndarray, tile_length: float, tile_width: float, rows: int, cols: int,
                     margin: float) -> list[list[np.ndarray]]:
    """[row][col] -> indices of the boxes whose xy footprint overlaps the tile grown by `margin` m."""
    lo_xy = boxes[:, 0:2] - boxes[:, 3:5]
    hi_xy = boxes[:, 0:2] + boxes[:, 3:5]
    out = []
    for r in range(rows):
        row = []
        for c in range(cols):
            t_lo = np.array([r * tile_length - margin, c * tile_width - margin])
            t_hi = np.array([(r + 1) * tile_length + margin, (c + 1) * tile_width + margin])
            overlap = (lo_xy < t_hi).all(axis=1) & (hi_xy > t_lo).all(axis=1)
            row.append(np.flatnonzero(overlap))
        out.append(row)
    return out


class GlobalTerrainPhysics:
    """Every terrain box collides in every simulation (the scene before the per-course pool)."""

    mode = "global"

    def __init__(self, terrain):
        self.terrain = terrain

    def add_to_spec(self, spec: mujoco.MjSpec) -> None:
        self.terrain.add_to_spec(spec)

    def bind(self, backend) -> None:
        pass

    def place(self, ids: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> None:
        pass


class CourseTerrainPhysics:
    """A pool of `size` boxes per simulation, placed on the simulation's tile (see the module doc)."""

    mode = "course"

    def __init__(self, terrain, margin: float):
        cfg = terrain.cfg
        self.terrain = terrain
        self.margin = float(margin)
        near = boxes_near_tiles(terrain.boxes, cfg.tile_length, cfg.tile_width, cfg.num_rows, cfg.num_cols, margin)
        self.size = max(len(i) for row in near for i in row)
        rows, cols, k = cfg.num_rows, cfg.num_cols, self.size
        # (rows, cols, K, 3) centre and half size of each slot per tile; unused slots parked
        self.pos = np.zeros((rows, cols, k, 3))
        self.pos[..., 2] = PARK_Z
        self.half = np.full((rows, cols, k, 3), _PARK_HALF)
        self.rgba = np.tile(np.array(BOX_STYLE["floor"][0]), (rows, cols, k, 1))
        for r in range(rows):
            for c in range(cols):
                idx = near[r][c]
                idx = idx[np.lexsort((terrain.boxes[idx, 1], terrain.boxes[idx, 0]))]  # slot order: x, then y
                self.pos[r, c, :len(idx)] = terrain.boxes[idx, 0:3]
                self.half[r, c, :len(idx)] = terrain.boxes[idx, 3:6]
                self.rgba[r, c, :len(idx)] = [BOX_STYLE[str(kind)][0] for kind in terrain.box_kinds[idx]]
        self.backend = None

    def add_to_spec(self, spec: mujoco.MjSpec) -> None:
        """One static body at the origin holding the pool's `size` parked box geoms (the terrain's own boxes
        are not added). The slots are compiled one metre apart along x, so that the BVH splits them by slot
        index (see the module doc)."""
        # an explicit inertial frame at the body origin: the BVH (bvh_aabb) is stored in the inertial
        # frame, which a massless body would otherwise get at an arbitrary offset
        body = spec.worldbody.add_body(name=POOL_BODY, pos=[0.0, 0.0, 0.0], ipos=[0.0, 0.0, 0.0],
                                       mass=1.0, inertia=[1.0, 1.0, 1.0], explicitinertial=True)
        for k in range(self.size):
            body.add_geom(name=f"{POOL_BODY}_{k}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[float(k), 0.0, PARK_Z],
                          size=[_PARK_HALF] * 3, contype=1, conaffinity=2, friction=self.terrain.cfg.friction,
                          group=0, rgba=BOX_STYLE["floor"][0])

    def bind(self, backend) -> None:
        """Resolve the pool's geom ids in the backend's model (the backend checks they are static boxes)."""
        m = backend.model
        self.geom_ids = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{POOL_BODY}_{k}")
                                  for k in range(self.size)])
        self.body_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, POOL_BODY)
        if (self.geom_ids < 0).any():
            raise ValueError("the model has no course-box pool: build the scene with this CourseTerrainPhysics")
        self.backend = backend
        self.tile = np.full((backend.num_envs, 2), -1)  # the tile each simulation's pool is on

    def place(self, ids: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> None:
        """Put the pools of simulations `ids` onto tiles (rows, cols); sims already there are skipped."""
        ids, rows, cols = np.asarray(ids), np.asarray(rows), np.asarray(cols)
        moved = (self.tile[ids, 0] != rows) | (self.tile[ids, 1] != cols)
        if not moved.any():
            return
        ids, rows, cols = ids[moved], rows[moved], cols[moved]
        self.backend.place_static_boxes(ids, self.geom_ids, self.pos[rows, cols], self.half[rows, cols],
                                        self.rgba[rows, cols])
        self.tile[ids, 0], self.tile[ids, 1] = rows, cols


def terrain_physics(terrain, mode: str, margin: float):
    """The terrain's collision geometry for the scene: 'course' (per-simulation pool) or 'global'."""
    if mode == "course":
        return CourseTerrainPhysics(terrain, margin)
    if mode == "global":
        return GlobalTerrainPhysics(terrain)
    raise ValueError(f"terrain.collision must be one of ['course', 'global'], got {mode!r}")
