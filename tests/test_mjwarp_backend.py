"""MjWarpBackend (MuJoCo Warp on Warp's CPU device) against MujocoBatchBackend: the same G1 on the same
small parkour terrain, from the same states and controls, stays within a stated tolerance over a short
horizon on flat ground and on each obstacle type; resets by mask, per-world mocap, per-world model fields
(domain randomisation and terrain geom fields) and failure reporting behave as the CPU backend's; a
2-iteration training run completes on it.

Tolerance: MuJoCo Warp is float32, MuJoCo float64, and their collision routines differ in rounding, so
the comparison is over 10 policy steps (40 substeps, 0.2 s) of non-chaotic motion (standing, a slow walk
of the hands into a wall) with ~100x the differences measured (1e-5 m, 0.05 N): positions 1e-3, velocities
3e-2, contact forces 2 N + 2 %. Starts never interpenetrate (a deep initial penetration is resolved
differently by the two collision routines). The first Warp construction in a process compiles the kernels
(about a minute on 2 cores, cached on disk in Warp's kernel cache afterwards).
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("warp", reason="MuJoCo Warp tests need the gpu extra: pip install -e '.[gpu]'")
pytest.importorskip("mujoco_warp", reason="MuJoCo Warp tests need the gpu extra: pip install -e '.[gpu]'")

import mujoco  # noqa: E402

import robots  # noqa: E402
from envs.backend import MjWarpBackend, make_backend  # noqa: E402
from envs.config import EnvCfg  # noqa: E402
from envs.scene import build_scene  # noqa: E402
from envs.terrain import Terrain  # noqa: E402
from envs.terrain.config import TerrainCfg  # noqa: E402
from envs.terrain.course_boxes import CourseTerrainPhysics  # noqa: E402

POS_TOL, VEL_TOL, FORCE_ABS, FORCE_REL = 1e-3, 3e-2, 2.0, 0.02
STEPS, DECIMATION = 10, 4
# one course per type, one row (TL = 1): gap, hurdle, obstacle, flat columns at y = 0-4, 4-8, 8-12, 12-16
TERRAIN = TerrainCfg(num_rows=1, num_cols=4, max_init_level=0,
                     terrain_proportions={"gap": 0.25, "hurdle": 0.25, "obstacle": 0.25, "flat": 0.25})


@pytest.fixture(scope="module")
def world():
    robot = robots.load("g1")
    terrain = Terrain(TERRAIN)
    scene = build_scene(robot, terrain, EnvCfg().sim)
    return robot, terrain, scene


def _box(terrain, kind):
    return terrain.boxes[terrain.box_kinds == kind][0]  # centre xyz, half sizes


def _gap_start(terrain):
    """x where the first pit of the gap course begins (the floor's edge), from the pit box."""
    pit = _box(terrain, "pit")
    return pit[0] - pit[3]


def _starts(robot, terrain, model):
    """(names, qpos, qvel): standing on flat ground, feet on the gap's edge, standing on the hurdle,
    walking the hands into the obstacle at 0.5 m/s."""
    hurdle, wall = _box(terrain, "hurdle"), _box(terrain, "obstacle")
    h0 = robot.init_height + 0.02
    placements = {
        "flat": ((2.0, 14.0, h0), 0.0),
        "gap": ((_gap_start(terrain), 2.0, h0), 0.0),
        "hurdle": ((hurdle[0], hurdle[1], 2 * hurdle[2] + h0), 0.0),
        "obstacle": ((wall[0] - wall[3] - 0.35, wall[1], h0), 0.5),
    }
    n = len(placements)
    qpos, qvel = np.zeros((n, model.nq)), np.zeros((n, model.nv))
    for i, (pos, vx) in enumerate(placements.values()):
        qpos[i, 0:3], qpos[i, 3] = pos, 1.0
        qpos[i, 7:] = robot.default_pos_array()
        qvel[i, 0] = vx
    return list(placements), qpos, qvel


def _contact_cols(model, robot):
    """{body: sensordata columns of its contact force}."""
    cols = {}
    for body in robot.collision_bodies:
        adr = model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"contact_{body}")]
        cols[body] = np.arange(adr + 1, adr + 4)
    return cols


def _pair(model, n):
    return make_backend("mujoco_batch", model, n, 1), make_backend("mjwarp", model, n, 1, device="cpu")


def _start(backends, qpos, qvel, ctrl):
    for b in backends:
        b.reset(np.arange(len(qpos)), qpos, qvel)
        b.ctrl[:] = ctrl


def _started(world, walk_flat=False):
    """(names, qpos, qvel, cpu, gpu): both backends over the scene at `_starts`, default pose held;
    `walk_flat`: the flat robot walks at 0.5 m/s (its hands meet what is put in front of it)."""
    robot, terrain, scene = world
    names, qpos, qvel = _starts(robot, terrain, scene.model)
    if walk_flat:
        qvel[names.index("flat"), 0] = 0.5
    cpu, gpu = _pair(scene.model, len(names))
    _start((cpu, gpu), qpos, qvel, robot.default_pos_array())
    return names, qpos, qvel, cpu, gpu


def _policy_steps(cpu, gpu, what, n=STEPS):
    """Step both backends `n` policy steps; after each, neither failed and they agree (yields its index)."""
    for step in range(n):
        cpu.step(DECIMATION)
        gpu.step(DECIMATION)
        assert not gpu.failed().any() and not cpu.failed().any()
        _assert_close(cpu, gpu, f"{what} after policy step {step}")
        yield step


def _assert_close(cpu, gpu, what=""):
    q0, q1 = np.asarray(cpu.qpos, float), np.asarray(gpu.qpos, float)
    np.testing.assert_allclose(q1[:, 0:7], q0[:, 0:7], atol=POS_TOL, err_msg=f"base pose {what}")
    np.testing.assert_allclose(q1[:, 7:], q0[:, 7:], atol=POS_TOL, err_msg=f"joint positions {what}")
    np.testing.assert_allclose(np.asarray(gpu.qvel, float), np.asarray(cpu.qvel, float), atol=VEL_TOL,
                               err_msg=f"velocities {what}")
    np.testing.assert_allclose(np.asarray(gpu.xpos, float), np.asarray(cpu.xpos, float), atol=POS_TOL,
                               err_msg=f"body positions {what}")
    s0, s1 = np.asarray(cpu.sensordata, float), np.asarray(gpu.sensordata, float)
    np.testing.assert_allclose(s1, s0, atol=FORCE_ABS, rtol=FORCE_REL, err_msg=f"contact sensors {what}")


def _touching(backend, cols, world, bodies):
    s = np.asarray(backend.sensordata, float)[world]
    return {b for b in bodies if np.linalg.norm(s[cols[b]]) > 1.0}


def _follow_over_starts(robot, terrain, model, names, cpu, gpu, where):
    """Step both backends STEPS policy steps from `_starts`, close at each; each start exercised its terrain:
    feet carry the robot everywhere, the hands met the wall (and nothing on flat ground), the robot is still
    on top of the hurdle."""
    cols = _contact_cols(model, robot)
    feet, hands = set(robot.foot_bodies), {b for b in robot.collision_bodies if "hand" in b}
    touched = {name: set() for name in names}
    for _ in _policy_steps(cpu, gpu, where):
        for i, name in enumerate(names):
            touched[name] |= _touching(gpu, cols, i, robot.collision_bodies)
    for name in names:
        assert feet <= touched[name], (name, touched[name])
    assert hands <= touched["obstacle"] and not hands & touched["flat"]
    assert np.asarray(gpu.qpos)[names.index("hurdle"), 2] > 2 * _box(terrain, "hurdle")[2] + 0.6


def test_follows_mujoco_batch_on_flat_ground_and_each_obstacle_type(world):
    robot, terrain, scene = world
    names, _, _, cpu, gpu = _started(world)
    _follow_over_starts(robot, terrain, scene.model, names, cpu, gpu, "on the scene's terrain")


def test_per_course_pool_follows_mujoco_batch_after_it_moved_tiles(world):
    """terrain.collision: course (issue 10's pool of static boxes placed per simulation) on MuJoCo Warp:
    each world's pool first on a neighbouring course, then on its own; the same starts as above then give
    the same contacts and motion as on the CPU backend's pool."""
    robot, terrain, _ = world
    physics = [CourseTerrainPhysics(terrain, margin=1.0) for _ in range(2)]
    model = build_scene(robot, physics[0], EnvCfg().sim).model
    names, qpos, qvel = _starts(robot, terrain, model)
    n = len(names)
    cpu, gpu = _pair(model, n)
    rows = np.zeros(n, dtype=int)
    cols = (qpos[:, 1] // TERRAIN.tile_width).astype(int)  # the course each start is on
    assert sorted(cols.tolist()) == list(range(TERRAIN.num_cols))
    for p, b in zip(physics, (cpu, gpu)):
        p.bind(b)
        p.place(np.arange(n), rows, (cols + 1) % TERRAIN.num_cols)
    _start((cpu, gpu), qpos, qvel, robot.default_pos_array())
    for b in (cpu, gpu):
        b.step(1)  # on a neighbour's course: no ground under the feet
    assert not np.asarray(gpu.sensordata).any() and not np.asarray(cpu.sensordata).any()
    for p in physics:
        p.place(np.arange(n), rows, cols)
    np.testing.assert_allclose(gpu.model_field("geom_size"), cpu.model_field("geom_size"), atol=1e-6)
    np.testing.assert_allclose(gpu.model_field("geom_aabb"), cpu.model_field("geom_aabb"), atol=1e-6)
    np.testing.assert_allclose(gpu.model_field("geom_rbound"), cpu.model_field("geom_rbound"), atol=1e-6)
    _start((cpu, gpu), qpos, qvel, robot.default_pos_array())
    _follow_over_starts(robot, terrain, model, names, cpu, gpu, "on the course pool")
    rendered = gpu.get_model(names.index("hurdle"))  # rendering draws the world's own pool
    k = physics[1].geom_ids
    np.testing.assert_allclose(rendered.geom_pos[k], physics[1].pos[0, cols[names.index("hurdle")]], atol=1e-6)


def test_reset_by_mask_restores_defaults_and_leaves_other_worlds_untouched(world):
    robot, _, scene = world
    _, qpos, qvel, cpu, gpu = _started(world)
    for b in (cpu, gpu):
        b.mocap_pos[:, 0] = (0.0, 0.0, 5.0)
        b.step(DECIMATION)
    before = {k: np.array(getattr(gpu, k)) for k in ("qpos", "qvel", "ctrl", "sensordata", "xpos", "actuator_force")}
    ids = np.array([3, 1])  # unsorted on purpose: rows of qpos/qvel follow ids
    new_qpos, new_qvel = qpos[[0, 2]].copy(), qvel[[0, 2]].copy()
    new_qpos[:, 0] += 0.1
    for b in (cpu, gpu):
        b.reset(ids, new_qpos, new_qvel)
    kept = np.array([0, 2])
    for k, v in before.items():
        np.testing.assert_array_equal(np.array(getattr(gpu, k))[kept], v[kept], err_msg=k)
    np.testing.assert_allclose(np.asarray(gpu.qpos)[ids], new_qpos, atol=1e-6)
    assert not np.asarray(gpu.ctrl)[ids].any() and not np.asarray(gpu.actuator_force)[ids].any()
    assert not np.asarray(gpu.sensordata)[ids].any()  # acceleration-stage outputs zero until the next step
    np.testing.assert_allclose(np.asarray(gpu.mocap_pos)[ids, 0], np.asarray(cpu.mocap_pos)[ids, 0])
    np.testing.assert_allclose(np.asarray(gpu.mocap_pos)[ids, 0], scene.obstacle_park_pos[None].repeat(2, 0), atol=1e-6)
    np.testing.assert_allclose(np.asarray(gpu.xpos)[ids], np.asarray(cpu.xpos)[ids], atol=1e-5)  # derived at once
    for b in (cpu, gpu):
        b.ctrl[:] = robot.default_pos_array()
    for _ in _policy_steps(cpu, gpu, "after the reset", 3):
        pass


def test_per_world_mocap_obstacle_is_felt_only_in_its_world(world):
    robot, _, scene = world
    names, qpos, _, cpu, gpu = _started(world, walk_flat=True)  # its hands into the dropped box, as at the wall
    flat = names.index("flat")
    half = scene.obstacle_half_size
    for b in (cpu, gpu):
        b.mocap_pos[flat, scene.obstacle_mocap_id] = (qpos[flat, 0] + 0.35 + half[0], qpos[flat, 1], half[2])
    cols = _contact_cols(scene.model, robot)
    hands = {b for b in robot.collision_bodies if "hand" in b}
    felt = np.zeros(len(names), dtype=bool)
    for _ in _policy_steps(cpu, gpu, "with a mocap obstacle"):
        felt |= [bool(_touching(gpu, cols, i, hands)) for i in range(len(names))]
    assert felt[flat] and felt[names.index("obstacle")]
    assert not felt[names.index("gap")] and not felt[names.index("hurdle")]


def test_per_world_model_fields_match_cpu_including_terrain_geoms(world):
    robot, _, scene = world
    model = scene.model
    names, qpos, qvel, cpu, gpu = _started(world, walk_flat=True)
    n = len(names)
    flat = names.index("flat")
    rng = np.random.default_rng(0)
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, robot.base_body)
    # the wall geom moved (and resized) in front of the flat robot in that world only: issue 10's per-sim boxes
    wall = int(np.flatnonzero([model.geom_size[g, 2] > 0.6 and model.geom_bodyid[g] == 0 for g in range(model.ngeom)])[0])
    wall_half = np.array([0.15, 0.5, 0.8])
    draw = rng.uniform(0.6, 2.0, (n, 1))
    for b in (cpu, gpu):
        friction = np.array(b.model_field("geom_friction"))
        friction[:, :, 0] = draw
        b.set_model_field("geom_friction", friction)
        mass = np.array(b.model_field("body_mass"))
        mass[:, base] += np.array([3.0, -1.0, 2.0, 0.5])
        b.set_model_field("body_mass", mass)  # mj_setConst-dependent: derived constants follow
        gain = np.array(b.model_field("actuator_gainprm")[[1, 2]])
        bias = np.array(b.model_field("actuator_biasprm")[[1, 2]])
        gain[:, :, 0] *= 1.2
        bias[:, :, 1:3] *= 1.2
        b.set_model_field("actuator_gainprm", gain, np.array([2, 1])[::-1])
        b.set_model_field("actuator_biasprm", bias, np.array([1, 2]))
        pos = np.array(b.model_field("geom_pos")[[flat]])
        pos[0, wall] = (qpos[flat, 0] + 0.35 + wall_half[0], qpos[flat, 1], wall_half[2])
        size = np.array(b.model_field("geom_size")[[flat]])
        size[0, wall] = wall_half
        rbound = np.array(b.model_field("geom_rbound")[[flat]])
        rbound[0, wall] = np.linalg.norm(wall_half)
        aabb = np.array(b.model_field("geom_aabb")[[flat]])
        aabb[0, wall, 3:] = wall_half
        for name, value in (("geom_pos", pos), ("geom_size", size), ("geom_rbound", rbound), ("geom_aabb", aabb)):
            b.set_model_field(name, value, np.array([flat]))
    for name in ("geom_friction", "body_mass", "actuator_gainprm", "geom_pos", "geom_size"):
        np.testing.assert_allclose(gpu.model_field(name), cpu.model_field(name), rtol=1e-6, atol=1e-6, err_msg=name)
    np.testing.assert_allclose(gpu.model_field("body_subtreemass"), cpu.model_field("body_subtreemass"), rtol=1e-5)
    assert gpu.model_field("body_subtreemass")[0, base] > gpu.model_field("body_subtreemass")[1, base] + 3.9
    _start((cpu, gpu), qpos, qvel, robot.default_pos_array())
    cols = _contact_cols(model, robot)
    hands = {b for b in robot.collision_bodies if "hand" in b}
    felt = False
    for _ in _policy_steps(cpu, gpu, "with per-world fields"):
        felt |= bool(_touching(gpu, cols, flat, hands))
    assert felt  # the moved wall exists in the flat robot's world
    rendered = gpu.get_model(flat)
    np.testing.assert_allclose(rendered.geom_pos[wall], pos[0, wall], atol=1e-6)
    with pytest.raises(ValueError, match="'geom_type'"):
        gpu.set_model_field("geom_type", np.zeros((n, model.ngeom), dtype=np.int32))


def test_unstable_world_is_reported_by_id_and_cleared_by_its_reset(world):
    _, qpos, qvel, cpu, gpu = _started(world)
    for b in (cpu, gpu):
        b.qvel[2, 8] = np.inf  # a joint velocity blows up in world 2 only
        b.step(DECIMATION)
        assert np.flatnonzero(b.failed()).tolist() == [2], type(b).__name__
        assert list(b.failure_messages()) == [2]
    assert "non-finite" in gpu.failure_messages()[2]
    kept = [0, 1, 3]
    np.testing.assert_allclose(np.asarray(gpu.qpos, float)[kept], np.asarray(cpu.qpos, float)[kept], atol=POS_TOL)
    for b in (cpu, gpu):
        b.reset(np.array([2]), qpos[[2]], qvel[[2]])
        assert not b.failed().any() and not b.failure_messages()
        b.step(DECIMATION)
        assert not b.failed().any()


def test_constraint_overflow_is_a_reported_failure(world):
    robot, terrain, _ = world
    from envs.sim_config import SimCfg

    small = build_scene(robot, terrain, SimCfg(max_constraints=4)).model  # fewer rows than two feet need
    names, qpos, qvel = _starts(robot, terrain, small)
    gpu = MjWarpBackend(small, len(names), 1, device="cpu")
    gpu.reset(np.arange(len(names)), qpos, qvel)
    gpu.ctrl[:] = robot.default_pos_array()
    gpu.step(DECIMATION)
    assert gpu.failed().all()
    assert all("njmax" in m for m in gpu.failure_messages().values())


def test_two_training_iterations_on_the_warp_cpu_device(tmp_path, capsys):
    import train
    from tests.test_training import TINY

    sets = [arg for item in TINY + ["env.sim.backend=mjwarp"] for arg in ("--set", item)]
    last = train.main(["--robot", "g1", "--policy", "vision", "--terrain", "flat", "--num-envs", "4", "--max-iterations", "2",
                       "--device", "cpu", "--run-dir", str(tmp_path / "run"), *sets])
    assert last.is_file()
    out = capsys.readouterr().out
    assert "simulation: mjwarp" in out and "on cpu" in out


def test_a_mujoco_newer_than_mujoco_warp_reads_is_one_clear_error(world, monkeypatch):
    """MuJoCo Warp 4.0 under MuJoCo 4.2 fails in put_model on a missing MjModel field; the backend says which
    versions met and how to install a matching pair instead of the raw AttributeError."""
    import envs.backend.mjwarp as backend_module

    def stale_put_model(model):
        raise AttributeError("'mujoco._structs.MjModel' object has no attribute 'nefm0dof'")

    monkeypatch.setattr(backend_module.mjw, "put_model", stale_put_model)
    with pytest.raises(RuntimeError) as err:
        MjWarpBackend(world[2].model, num_envs=1)
    message = str(err.value)
    assert "\n" not in message
    assert f"MuJoCo {mujoco.__version__}" in message and "nefm0dof" in message
    assert "mujoco>=4.0,<4.2" in message
    # the pin it names is the one setup.py installs
    setup_py = (Path(__file__).resolve().parents[1] / "setup.py").read_text()
    assert re.search(r'"(mujoco>=[^"]+)"', setup_py).group(1) in message
