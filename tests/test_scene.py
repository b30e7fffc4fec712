"""Scene assembly: robot + terrain + dynamic obstacle compile into one model with the robot's names
intact, SimCfg's physics options, and an obstacle that each simulation places on its own."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from envs.backend import MujocoBatchBackend
from envs.scene import OBSTACLE_NAME, build_scene
from envs.sim_config import DynamicObstacleCfg, SimCfg
from envs.terrain import Terrain, TerrainCfg

ROBOT_XML = """
<mujoco model="toy">
  <option timestep="0.002" iterations="100"/>
  <worldbody>
    <body name="pelvis" pos="0 0 0.6">
      <freejoint name="floating_base"/>
      <geom name="pelvis_col" type="box" size="0.1 0.15 0.05" mass="5" contype="2" conaffinity="1"/>
      <site name="imu"/>
      <body name="left_leg" pos="0 0.1 -0.05">
        <joint name="left_hip" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.45" size="0.03" mass="1" contype="2" conaffinity="1"/>
      </body>
    </body>
  </worldbody>
  <actuator><position name="left_hip" joint="left_hip" kp="50" kv="2"/></actuator>
  <sensor><contact name="contact_pelvis" body1="pelvis" reduce="netforce" data="found force"/></sensor>
</mujoco>
"""


@pytest.fixture(scope="module")
def robot_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("robot") / "toy.xml"
    path.write_text(ROBOT_XML)
    return path


@pytest.fixture(scope="module")
def terrain():
    return Terrain(TerrainCfg(num_rows=2, num_cols=2, terrain_proportions={"flat": 0.5, "hurdle": 0.5}, max_init_level=1))


def test_scene_compiles_with_robot_names_terrain_and_options(robot_path, terrain):
    cfg = SimCfg(iterations=7, ls_iterations=5, solver="CG", max_contacts=64)
    scene = build_scene(robot_path, terrain, cfg)
    m = scene.model
    # SimCfg overrides the robot file's options
    assert m.opt.timestep == 0.005 and m.opt.iterations == 7 and m.opt.ls_iterations == 5
    assert m.opt.solver == mujoco.mjtSolver.mjSOL_CG
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.nconmax == 64
    # robot names untouched (no prefixes), free joint still first
    assert m.joint(0).name == "floating_base" and m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert m.actuator(0).name == "left_hip" and m.sensor(0).name == "contact_pelvis"
    assert m.site("imu").id >= 0 and m.body("pelvis").id == 1
    # every terrain box is a geom of the world body with the terrain collision classes
    world_geoms = np.flatnonzero(m.geom_bodyid == 0)
    assert len(world_geoms) == len(terrain.boxes)
    assert (m.geom_contype[world_geoms] == 1).all() and (m.geom_conaffinity[world_geoms] == 2).all()
    # the dynamic obstacle: a mocap box of the given size, colliding like terrain, parked below the floor
    assert m.body_mocapid[scene.obstacle_body_id] == scene.obstacle_mocap_id == 0
    g = scene.obstacle_geom_id
    assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX and m.geom(g).name == OBSTACLE_NAME
    np.testing.assert_allclose(m.geom_size[g], [0.15, 0.4, 0.8])
    assert (m.geom_contype[g], m.geom_conaffinity[g]) == (1, 2)
    assert m.body_pos[scene.obstacle_body_id][2] + 0.8 < -terrain.cfg.floor_thickness  # top below the floor boxes
    assert m.ntex >= 1 and m.nlight >= 1  # skybox and sun for rendering


def test_obstacle_moves_per_sim_via_mocap_pos(robot_path, terrain):
    """Sim 1 places the obstacle at x = 3 on its course; a horizontal ray from x = 1 hits its near
    face at distance 3 - 0.15 - 1 = 1.85 m, while the other sims' rays pass freely."""
    scene = build_scene(robot_path, terrain, SimCfg(obstacle=DynamicObstacleCfg(size=(0.3, 0.8, 1.6))))
    m = scene.model
    be = MujocoBatchBackend(m, 3, 1)
    y = 1.0  # on the first (flat) column
    be.mocap_pos[1, scene.obstacle_mocap_id] = [3.0, y, 0.8]  # standing on the floor (z from 0 to 1.6)
    be.step(1)
    hits = []
    for sim in range(3):
        d = be.get_data(sim)
        geomid = np.array([-1], dtype=np.int32)
        dist = mujoco.mj_ray(m, d, np.array([1.0, y, 0.5]), np.array([1.0, 0.0, 0.0]), None, 1, 1, geomid)
        hits.append((dist, int(geomid[0])))
    assert hits[1][1] == scene.obstacle_geom_id and hits[1][0] == pytest.approx(1.85)
    for sim in (0, 2):
        assert hits[sim][1] != scene.obstacle_geom_id
    # the parked copies stayed where the model put them
    np.testing.assert_array_equal(be.xpos[[0, 2], scene.obstacle_body_id], np.tile(scene.obstacle_park_pos, (2, 1)))
    # and a reset returns the obstacle of that sim to its parking place
    be.reset(np.array([1]), m.qpos0[None], np.zeros((1, m.nv)))
    np.testing.assert_array_equal(be.mocap_pos[1, 0], scene.obstacle_park_pos)


SLAB_XML = """
<mujoco model="slab">
  <worldbody>
    <body name="pelvis" pos="0 0 0.6">
      <freejoint name="floating_base"/>
      <geom name="pelvis_col" type="box" size="0.1 0.15 0.05" mass="5" contype="2" conaffinity="1"/>
    </body>
  </worldbody>
</mujoco>
"""


def _normal_force_from(model, data, geom: int) -> float:
    """Sum of the normal forces of the contacts that involve `geom` (plain MuJoCo, not the backend)."""
    total, f = 0.0, np.zeros(6)
    for j in range(data.ncon):
        c = data.contact[j]
        if geom in (c.geom1, c.geom2):
            mujoco.mj_contactForce(model, data, j, f)
            total += f[0]
    return total


def test_obstacle_collides_with_robot(tmp_path, terrain):
    """What physics guarantees, not one trajectory: a flat slab (one box body, the robot collision
    classes) dropped 1 cm onto the obstacle's top (z = 1.6) is in contact with the obstacle's geom
    within a bounded time, and at rest the top carries its whole weight (sum of normal forces = m g);
    the same drop in a sim whose obstacle is parked never touches it and falls to the floor.
    (A jointed toy with a leg landing on a 0.3 m top tips one way or the other depending on the
    CPU's rounding, so it cannot be asserted where it ends.)"""
    path = tmp_path / "slab.xml"
    path.write_text(SLAB_XML)
    scene = build_scene(path, terrain, SimCfg())
    m = scene.model
    be = MujocoBatchBackend(m, 2, 1)
    q = np.tile(m.qpos0, (2, 1))
    q[:, 0:3] = [1.0, 1.0, 1.6 + 0.05 + 0.01]
    be.reset(np.arange(2), q, np.zeros((2, m.nv)))
    be.mocap_pos[0, 0] = [1.0, 1.0, 0.8]  # reset parked it: place it after the reset (top at z = 1.6)
    weight = float(m.body_subtreemass[m.body("pelvis").id]) * -float(m.opt.gravity[2])
    g = scene.obstacle_geom_id
    first_contact, touched_parked, forces = None, False, []
    steps = 60  # 60 x 4 x 5 ms = 1.2 s: free fall of 1 cm takes 45 ms, the fall to the floor 0.6 s
    for i in range(steps):
        be.step(4)
        on_top = _normal_force_from(m, be.get_data(0), g)
        touched_parked |= _normal_force_from(m, be.get_data(1), g) > 0.0
        if first_contact is None and on_top > 0.0:
            first_contact = i
        forces.append(on_top)
    assert first_contact is not None and first_contact < 10  # within 0.2 s of the drop
    # the last 0.2 s: resting on the top, which carries the weight (soft contacts settle within 1 %)
    np.testing.assert_allclose(forces[-10:], weight, rtol=0.01)
    assert be.qpos[0, 2] > 1.6  # the slab's centre is above the top it rests on
    assert not touched_parked and be.qpos[1, 2] < 0.2  # on the floor (z = 0), 1.5 m below the top


def test_missing_robot_file_is_a_clear_error(tmp_path, terrain):
    with pytest.raises(FileNotFoundError, match="robot MJCF not found"):
        build_scene(tmp_path / "nope.xml", terrain, SimCfg())


def test_name_clash_with_obstacle_is_an_error(tmp_path, terrain):
    path = tmp_path / "clash.xml"
    path.write_text(ROBOT_XML.replace('<body name="left_leg"', f'<body name="{OBSTACLE_NAME}"'))
    with pytest.raises(ValueError, match="already has a body named 'dynamic_obstacle'"):
        build_scene(path, terrain, SimCfg())


def test_bad_sim_cfg_values_are_errors():
    with pytest.raises(ValueError, match="dt must be > 0"):
        SimCfg(dt=0.0)
    with pytest.raises(ValueError, match="decimation must be >= 1"):
        SimCfg(decimation=0)
    with pytest.raises(ValueError, match="obstacle size"):
        DynamicObstacleCfg(size=(0.3, -1.0, 1.0))


@pytest.mark.parametrize("name", ["g1", "h1"])
def test_real_robot_scene_keeps_action_order_and_stands_briefly(name, terrain):
    """Our robots (robots/<name>/<name>.xml) in the scene: joints and actuators in RobotCfg's action
    order behind the free base, and 0.2 s of PD hold at the default pose on the floor runs without a
    failure, feet on the ground (their contact sensors report contact) and the pelvis near its height."""
    import robots

    robot = robots.load(name)
    scene = build_scene(robot, terrain, SimCfg())
    m = scene.model
    assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE and m.joint(0).name == "floating_base"
    assert [m.joint(i).name for i in range(1, m.njnt)] == list(robot.joint_names)
    assert [m.actuator(i).name for i in range(m.nu)] == list(robot.joint_names)
    be = MujocoBatchBackend(m, 2, 1)
    q = np.tile(m.qpos0, (2, 1))
    q[:, 0:3] = [2.0, 1.0, robot.init_height]
    q[:, 3:7] = [1.0, 0.0, 0.0, 0.0]
    q[:, 7:] = robot.default_pos_array()
    be.reset(np.arange(2), q, np.zeros((2, m.nv)))
    be.ctrl[:] = robot.default_pos_array()
    for _ in range(10):
        be.step(4)
        assert not be.failed().any(), be.failure_messages()
    assert np.abs(be.qpos[:, 2] - robot.init_height).max() < 0.03
    for foot in robot.foot_bodies:
        sid = m.sensor(f"contact_{foot}").id
        assert (be.sensordata[:, m.sensor_adr[sid]] > 0).all()  # "found" count of the foot's contacts
