"""Per-course terrain collision: a simulation that holds only its own course's boxes gives the robot the
same contacts as the scene with the whole terrain, on every tile, also after its course changed."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

import robots
from envs.backend import MujocoBatchBackend
from envs.scene import build_scene
from envs.sim_config import SimCfg
from envs.terrain import Terrain, TerrainCfg
from envs.terrain.course_boxes import PARK_Z, CourseTerrainPhysics, boxes_near_tiles, terrain_physics

TERRAIN = TerrainCfg(num_rows=2, num_cols=3, terrain_proportions={"gap": 1 / 3, "hurdle": 1 / 3, "obstacle": 1 / 3},
                     max_init_level=1)


@pytest.fixture(scope="module")
def g1():
    return robots.load("g1")


@pytest.fixture(scope="module")
def terrain():
    return Terrain(TERRAIN)


def _states(robot, model, terrain, rows, cols, rng):
    """Standing poses 3 cm into the floor near each course's features, with joint noise."""
    n = len(rows)
    q = np.tile(model.qpos0, (n, 1))
    spawn = terrain.spawn_points[rows, cols]
    goals = terrain.goals[rows, cols]
    k = rng.integers(0, TERRAIN.num_goals, n)
    q[:, 0] = goals[np.arange(n), k, 0] - TERRAIN.goal_spacing * rng.uniform(0.35, 0.65, n)
    q[:, 1] = spawn[:, 1] + rng.uniform(-0.3, 0.3, n)
    q[:, 2] = robot.init_height - 0.03
    yaw = rng.uniform(-0.3, 0.3, n)
    q[:, 3] = np.cos(yaw / 2)
    q[:, 6] = np.sin(yaw / 2)
    a = robot.num_actions
    q[:, 7:7 + a] = robot.default_pos_array() + rng.uniform(-0.3, 0.3, (n, a))
    return q


def _contacts(backend, sim):
    """Sorted (robot body, robot geom index in body, partner box centre and half size, pos, normal from the
    robot to the box, dist): independent of the geom ids, which differ between the two scenes."""
    m, d = backend.get_model(sim), backend.get_data(sim)
    out = []
    for c in d.contact[:d.ncon] if d.ncon else []:
        g_robot, g_box = (c.geom[0], c.geom[1]) if m.geom_bodyid[c.geom[0]] != 0 and m.geom_contype[c.geom[0]] == 2 \
            else (c.geom[1], c.geom[0])
        body = m.geom_bodyid[g_robot]
        key = (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body), int(g_robot - m.body_geomadr[body]))
        box = np.concatenate([d.geom_xpos[g_box], m.geom_size[g_box]])
        normal = c.frame[:3] if c.geom[0] == g_robot else -c.frame[:3]  # from the robot towards the box
        out.append((key, tuple(np.round(box, 9)), np.concatenate([c.pos, normal, [c.dist]])))
    out.sort(key=lambda t: (t[0], t[1], tuple(np.round(t[2], 6))))
    return out


def _backend(robot, physics, n):
    scene = build_scene(robot, physics, SimCfg())
    be = MujocoBatchBackend(scene.model, n, 1)
    physics.bind(be)
    return be


def test_course_pool_holds_the_boxes_of_each_tile(terrain):
    physics = CourseTerrainPhysics(terrain, margin=1.0)
    near = boxes_near_tiles(terrain.boxes, TERRAIN.tile_length, TERRAIN.tile_width, TERRAIN.num_rows,
                            TERRAIN.num_cols, 1.0)
    assert physics.size == max(len(i) for row in near for i in row) < len(terrain.boxes)
    # gap tile (column 0): its pits' floor runs, its pit slab and the border are in its pool
    idx = near[1][0]
    x_lo, x_hi = TERRAIN.tile_length, 2 * TERRAIN.tile_length
    lo, hi = terrain.boxes[idx, 0] - terrain.boxes[idx, 3], terrain.boxes[idx, 0] + terrain.boxes[idx, 3]
    assert ((lo < x_hi + 1.0) & (hi > x_lo - 1.0)).all()
    assert "pit" in set(terrain.box_kinds[idx]) and "floor" in set(terrain.box_kinds[idx])
    with pytest.raises(ValueError, match="collision must be one of"):
        terrain_physics(terrain, "everything", 1.0)


def test_same_state_same_course_gives_the_same_contacts(g1, terrain):
    n = 12
    rng = np.random.default_rng(3)
    rows = np.repeat(np.arange(TERRAIN.num_rows), n // 2)
    cols = np.tile(np.arange(TERRAIN.num_cols), n // TERRAIN.num_cols)
    glob = _backend(g1, terrain_physics(terrain, "global", 1.0), n)
    course_phys = terrain_physics(terrain, "course", 1.0)
    course = _backend(g1, course_phys, n)
    # the pool replaces the terrain's static boxes
    assert course.model.ngeom - course_phys.size == glob.model.ngeom - len(terrain.boxes)
    # first put every pool on another tile, then on its own: the re-placement must leave nothing behind
    course_phys.place(np.arange(n), (rows + 1) % TERRAIN.num_rows, cols)
    course_phys.place(np.arange(n), rows, cols)
    q = _states(g1, glob.model, terrain, rows, cols, rng)
    qv = np.zeros((n, glob.model.nv))
    glob.reset(np.arange(n), q, qv)
    course.reset(np.arange(n), q, qv)
    features = touching = 0
    for s in range(n):
        a, b = _contacts(glob, s), _contacts(course, s)
        touching += len(a) > 0
        assert len(a) == len(b), f"sim {s}: {len(a)} contacts with the whole terrain, {len(b)} with its course"
        for (ka, boxa, va), (kb, boxb, vb) in zip(a, b):
            assert ka == kb and boxa == boxb
            np.testing.assert_allclose(va, vb, atol=1e-9)
        features += sum(box[5] != TERRAIN.floor_thickness / 2 for _, box, _ in a)  # a hurdle, wall or pit slab
    assert touching >= n // 2  # (a pose over a pit touches nothing)
    # some poses touch a feature box, not only the floor (the comparison covers them too)
    np.testing.assert_array_less(0, features)
    # and the physics that follows is the same
    glob.ctrl[:] = g1.default_pos_array()
    course.ctrl[:] = g1.default_pos_array()
    glob.step(4)
    course.step(4)
    np.testing.assert_allclose(course.qpos, glob.qpos, atol=1e-6)


def test_placing_boxes_needs_no_constants_recomputation(g1, terrain):
    """place_static_boxes skips mj_setConst: the derived constants equal those of writing the same fields
    with set_model_field, which recomputes them (geom_pos and geom_size are mj_setConst inputs)."""
    n = 3
    fast_phys, slow_phys = (terrain_physics(terrain, "course", 1.0) for _ in range(2))
    fast, slow = _backend(g1, fast_phys, n), _backend(g1, slow_phys, n)
    rows, cols = np.array([0, 1, 1]), np.array([2, 0, 1])
    fast_phys.place(np.arange(n), rows, cols)
    geoms = fast_phys.geom_ids
    half = slow_phys.half[rows, cols]
    aabb = np.concatenate([np.zeros_like(half), half], axis=2)
    for name, value in (("geom_pos", slow_phys.pos[rows, cols]), ("geom_size", half),
                        ("geom_rbound", np.linalg.norm(half, axis=2)), ("geom_aabb", aabb),
                        ("geom_rgba", slow_phys.rgba[rows, cols])):
        values = np.array(slow.model_field(name))
        values[:, geoms] = value
        slow.set_model_field(name, values)
    for s in range(n):
        a, b = fast.get_model(s), slow.get_model(s)
        for name in ("geom_pos", "geom_size", "geom_aabb", "geom_rbound", "geom_rgba", "body_subtreemass",
                     "body_invweight0", "dof_invweight0", "actuator_acc0", "cam_pos0", "cam_poscom0", "light_pos0"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-12, atol=1e-12, err_msg=name)
    # the boxes did move: sim 0's pool is on tile (0, 2), not parked
    assert (fast.model_field("geom_pos")[0, geoms[:3], 2] > PARK_Z + 1).all()


def test_placed_pool_bvh_bounds_exactly_its_boxes(g1, terrain):
    """After a placement every BVH leaf of the pool body is its box and every inner node the smallest box
    around its two children, so MuJoCo's midphase prunes exactly (a stale node would hide a box)."""
    phys = terrain_physics(terrain, "course", 1.0)
    be = _backend(g1, phys, 2)
    phys.place(np.arange(2), np.array([1, 0]), np.array([0, 1]))
    phys.place(np.arange(2), np.array([0, 1]), np.array([0, 2]))  # and again: refit over the last placement
    for s, (r, c) in enumerate(((0, 0), (1, 2))):
        m = be.get_model(s)
        body = phys.body_id
        adr, num = m.body_bvhadr[body], m.body_bvhnum[body]
        lo, hi = {}, {}

        def bounds(node):  # (lo, hi) of the subtree under `node`, from the tile's boxes alone
            if node not in lo:
                leaf = m.bvh_nodeid[adr + node]
                if leaf >= 0:
                    k = list(phys.geom_ids).index(leaf)  # bvh_nodeid: the geom id
                    lo[node] = phys.pos[r, c, k] - phys.half[r, c, k]
                    hi[node] = phys.pos[r, c, k] + phys.half[r, c, k]
                else:
                    a, b = (bounds(int(ch)) for ch in m.bvh_child[adr + node])
                    lo[node], hi[node] = np.minimum(a[0], b[0]), np.maximum(a[1], b[1])
            return lo[node], hi[node]

        for node in range(num):
            want_lo, want_hi = bounds(node)
            box = m.bvh_aabb[adr + node]
            np.testing.assert_allclose(box[:3] - box[3:], want_lo, atol=1e-12)
            np.testing.assert_allclose(box[:3] + box[3:], want_hi, atol=1e-12)
        assert len(lo) == num == 2 * phys.size - 1  # one tree over every slot


def test_place_static_boxes_rejects_bodies_and_values_it_cannot_place(g1, terrain):
    phys = terrain_physics(terrain, "course", 1.0)
    be = _backend(g1, phys, 2)
    k = phys.geom_ids[:2]
    pos, half, rgba = np.zeros((2, 2, 3)), np.full((2, 2, 3), 0.1), np.ones((2, 2, 4))
    base = mujoco.mj_name2id(be.model, mujoco.mjtObj.mjOBJ_BODY, g1.base_body)
    robot_geom = int(be.model.body_geomadr[base])
    with pytest.raises(ValueError, match=rf"geom .* \(id {robot_geom}\) is not a static box"):
        be.place_static_boxes(np.arange(2), np.array([k[0], robot_geom]), pos, half, rgba)
    with pytest.raises(ValueError, match="must not repeat a geom"):
        be.place_static_boxes(np.arange(2), np.array([k[0], k[0]]), pos, half, rgba)
    with pytest.raises(ValueError, match=r"half must have shape \(2, 2, 3\), got \(2, 3\)"):
        be.place_static_boxes(np.arange(2), k, pos, half[:, 0], rgba)
    with pytest.raises(ValueError, match="half sizes must be > 0"):
        be.place_static_boxes(np.arange(2), k, pos, -half, rgba)
    with pytest.raises(ValueError, match="simulation id 5 out of range"):
        be.place_static_boxes(np.array([0, 5]), k, pos, half, rgba)
