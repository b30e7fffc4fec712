"""Our G1 and H1 models: layout, fidelity to Unitree's reference, collision filtering, standing.

Expected values are written here from SPEC section 2 and the paper's appendix, or computed from the
reference model with MuJoCo; tests that need the reference skip (with the reason) when ../shared is absent.
"""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

import robots
from robots.spatial import quat_to_mat

REFERENCE_FILES = {"g1": "g1/g1_23dof.xml", "h1": "h1/h1.xml"}

# SPEC section 2, written out independently of the YAML files
LEG = {"g1": ["hip_pitch", "hip_roll", "hip_yaw", "knee", "ankle_pitch"],
       "h1": ["hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle"]}
ARM = {"g1": ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_roll"],
       "h1": ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow"]}


def spec_action_joints(name: str) -> list[str]:
    legs = [f"{s}_{j}_joint" for s in ("left", "right") for j in LEG[name]]
    arms = [f"{s}_{j}_joint" for s in ("left", "right") for j in ARM[name]]
    return legs + (["torso_joint"] if name == "h1" else []) + arms


def spec_gains(name: str, joint: str) -> tuple[float, float]:
    """(kp, kd) from SPEC section 2 (G1 arms: our documented 40/1)."""
    table = {
        "g1": [("hip", 100, 2), ("knee", 150, 4), ("ankle", 40, 2), ("shoulder", 40, 1), ("elbow", 40, 1),
               ("wrist", 40, 1)],
        "h1": [("hip", 150, 2), ("knee", 200, 4), ("ankle", 40, 2), ("torso", 300, 6), ("shoulder", 150, 2),
               ("elbow", 100, 2)],
    }[name]
    for part, kp, kd in table:
        if part in joint:
            return kp, kd
    raise KeyError(joint)


ROBOT_NAMES = ["g1", "h1"]


@pytest.fixture(scope="module", params=ROBOT_NAMES)
def robot(request):
    cfg = robots.load(request.param)
    return cfg, mujoco.MjModel.from_xml_path(str(cfg.mjcf_path))


def _reference(reference_dir: Path, name: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(reference_dir / REFERENCE_FILES[name]))


def _robot_bodies(m: mujoco.MjModel, base: str) -> list[int]:
    """Bodies of the tree rooted at the base (drops Unitree's detached dummy bodies)."""
    root = m.body(base).id
    return [b for b in range(m.nbody) if m.body_rootid[b] == root]


def _with_floor(path: Path) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(path))
    floor = spec.worldbody.add_geom()
    floor.type = mujoco.mjtGeom.mjGEOM_PLANE
    floor.size = [0, 0, 1]
    floor.contype, floor.conaffinity = 1, 2  # terrain convention (docs/ARCHITECTURE.md)
    return spec.compile()


def _set_pose(m: mujoco.MjModel, d: mujoco.MjData, cfg, base_z: float) -> None:
    d.qpos[:] = m.qpos0
    d.qpos[2] = base_z
    d.qpos[3:7] = [1, 0, 0, 0]
    for j, q in cfg.default_joint_pos.items():
        d.qpos[m.jnt_qposadr[m.joint(j).id]] = q


def _lowest_collision_point(m: mujoco.MjModel, d: mujoco.MjData, bodies: list[int]) -> float:
    """Lowest world z of the collision geoms (spheres, boxes, capsules, meshes) of `bodies`."""
    lows = []
    for g in range(m.ngeom):
        if m.geom_bodyid[g] not in bodies or not (m.geom_contype[g] or m.geom_conaffinity[g]):
            continue
        t, size, pos, rot = m.geom_type[g], m.geom_size[g], d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3)
        if t == mujoco.mjtGeom.mjGEOM_SPHERE:
            lows.append(pos[2] - size[0])
        elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            lows.append(pos[2] - abs(rot[2, 2]) * size[1] - size[0])
        elif t == mujoco.mjtGeom.mjGEOM_BOX:
            lows.append(pos[2] - np.abs(rot[2, :]) @ size[:3])
        elif t == mujoco.mjtGeom.mjGEOM_CYLINDER:
            lows.append(pos[2] - abs(rot[2, 2]) * size[1] - np.hypot(rot[2, 0], rot[2, 1]) * size[0])
        elif t == mujoco.mjtGeom.mjGEOM_MESH:
            mid = m.geom_dataid[g]
            v = m.mesh_vert[m.mesh_vertadr[mid]:m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
            lows.append(float((v @ rot.T + pos)[:, 2].min()))
        else:
            raise AssertionError(f"unexpected collision geom type {t}")
    return float(min(lows))


def _standing_height(m: mujoco.MjModel, cfg) -> float:
    d = mujoco.MjData(m)
    _set_pose(m, d, cfg, 0.0)
    mujoco.mj_kinematics(m, d)
    return -_lowest_collision_point(m, d, _robot_bodies(m, cfg.base_body))


def _torque_limit(m: mujoco.MjModel, joint: str) -> float:
    """Reference torque limit: G1 declares actuatorfrcrange, H1 clamps its motors' ctrlrange."""
    j = m.joint(joint).id
    if m.jnt_actfrclimited[j]:
        return float(m.jnt_actfrcrange[j, 1])
    (a,) = [a for a in range(m.nu) if m.actuator_trnid[a, 0] == j]
    return float(m.actuator_ctrlrange[a, 1] * m.actuator_gear[a, 0])


# ---------------------------------------------------------------- layout


def test_joints_and_actuators_follow_the_spec_action_order(robot):
    cfg, m = robot
    expected = spec_action_joints(cfg.name)
    assert len(expected) == {"g1": 20, "h1": 19}[cfg.name]
    assert cfg.joint_names == expected
    assert m.joint(0).name == "floating_base" and m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert m.jnt_bodyid[0] == m.body(cfg.base_body).id
    assert [m.joint(j).name for j in range(1, m.njnt)] == expected
    assert m.nq == 7 + len(expected) and m.nv == 6 + len(expected)
    assert [m.jnt_qposadr[m.joint(j).id] for j in expected] == list(range(7, 7 + len(expected)))
    assert [m.actuator(a).name for a in range(m.nu)] == expected
    for a, joint in enumerate(expected):
        assert m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
        assert m.actuator_trnid[a, 0] == m.joint(joint).id
        kp, kd = spec_gains(cfg.name, joint)
        # position actuator: force = kp * ctrl - kp * q - kv * qdot
        assert m.actuator_gainprm[a, 0] == pytest.approx(kp)
        assert m.actuator_biasprm[a, :3] == pytest.approx([0.0, -kp, -kd])
        assert m.actuator_forcelimited[a]
    assert m.opt.timestep == pytest.approx(0.005)


def test_sites_sensors_keyframe_and_no_floor(robot):
    cfg, m = robot
    assert m.site_bodyid[m.site(cfg.imu_site).id] == m.body(cfg.base_body).id
    for foot, sites in zip(cfg.foot_bodies, cfg.foot_sole_sites):
        assert all(m.site_bodyid[m.site(s).id] == m.body(foot).id for s in sites)
    for body in cfg.collision_bodies:
        s = m.sensor(f"contact_{body}")
        assert s.type == mujoco.mjtSensor.mjSENS_CONTACT and m.sensor_dim[s.id] == 4
    assert m.nsensor == len(cfg.collision_bodies)
    key = m.key("default")
    assert key.qpos[:7] == pytest.approx([0, 0, cfg.init_height, 1, 0, 0, 0], abs=1e-3)
    assert key.qpos[7:] == pytest.approx(cfg.default_pos_array())
    assert key.ctrl == pytest.approx(cfg.default_pos_array())
    assert not any(m.geom_bodyid[g] == 0 for g in range(m.ngeom)), "the robot file must not carry a floor"
    assert m.nmesh == 0, "our models use primitives only"


def test_sole_sites_lie_on_the_sole_plane_at_the_default_pose(robot):
    cfg, m = robot
    d = mujoco.MjData(m)
    _set_pose(m, d, cfg, cfg.init_height)
    mujoco.mj_kinematics(m, d)
    heights = np.array([[d.site_xpos[m.site(s).id, 2] for s in sites] for sites in cfg.foot_sole_sites])
    assert heights == pytest.approx(np.zeros((2, 4)), abs=1e-3)


# ---------------------------------------------------------------- fidelity to the reference


def test_masses_match_the_reference(robot, reference_dir):
    cfg, m = robot
    ref = _reference(reference_dir, cfg.name)
    ref_bodies = _robot_bodies(ref, cfg.base_body)
    ref_total = ref.body_mass[ref_bodies].sum()
    assert m.body_mass.sum() == pytest.approx(ref_total, rel=0.01)
    # each reference link counts toward the nearest ancestor (itself included) that our model keeps
    kept = {m.body(b).name for b in range(1, m.nbody)}
    expected = {name: 0.0 for name in kept}
    for b in ref_bodies:
        owner = b
        while ref.body(owner).name not in kept:
            owner = ref.body_parentid[owner]
        expected[ref.body(owner).name] += ref.body_mass[b]
    merged_into = {}
    for b in ref_bodies:
        owner = b
        while ref.body(owner).name not in kept:
            owner = ref.body_parentid[owner]
        merged_into.setdefault(ref.body(owner).name, []).append(b)
    for name, mass in expected.items():
        assert m.body(name).mass[0] == pytest.approx(mass, rel=0.01), name
        if len(merged_into[name]) == 1:  # a link kept as it is: same centre of mass and inertia
            rb = ref.body(name).id
            assert m.body(name).ipos == pytest.approx(ref.body_ipos[rb], abs=1e-6), name
            tensors = [quat_to_mat(q) @ np.diag(i) @ quat_to_mat(q).T for q, i in
                       ((m.body(name).iquat, m.body(name).inertia), (ref.body_iquat[rb], ref.body_inertia[rb]))]
            assert tensors[0] == pytest.approx(tensors[1], abs=0.01 * ref.body_inertia[rb].max()), name
    if cfg.name == "g1":  # the locked links: torso into pelvis, ankle roll links into the feet
        assert merged_into["pelvis"] == [ref.body("pelvis").id, ref.body("torso_link").id]
        assert len(merged_into["left_ankle_pitch_link"]) == 2


def test_composite_inertia_and_com_match_the_reference(robot, reference_dir):
    """Whole-robot centre of mass and inertia at the default pose: checks merged inertias and frames."""
    cfg, m = robot
    ref = _reference(reference_dir, cfg.name)
    results = []
    for model in (m, ref):
        d = mujoco.MjData(model)
        _set_pose(model, d, cfg, 1.0)
        mujoco.mj_kinematics(model, d)
        mujoco.mj_comPos(model, d)
        bodies = _robot_bodies(model, cfg.base_body)
        results.append((d.subtree_com[model.body(cfg.base_body).id].copy(), d.cinert[bodies, :6].sum(axis=0)))
    (com, inertia), (ref_com, ref_inertia) = results
    assert com == pytest.approx(ref_com, abs=1e-4)
    assert inertia == pytest.approx(ref_inertia, rel=0.01, abs=1e-3 * np.abs(ref_inertia[:3]).max())


def test_joint_ranges_dynamics_and_torque_limits_match_the_reference(robot, reference_dir):
    cfg, m = robot
    ref = _reference(reference_dir, cfg.name)
    for a, joint in enumerate(cfg.joint_names):
        j, rj = m.joint(joint).id, ref.joint(joint).id
        assert m.jnt_range[j] == pytest.approx(ref.jnt_range[rj], abs=1e-9), joint
        assert m.jnt_limited[j]
        assert m.jnt_axis[j] == pytest.approx(ref.jnt_axis[rj], abs=1e-9), joint
        dof, rdof = m.jnt_dofadr[j], ref.jnt_dofadr[rj]
        assert m.dof_armature[dof] == pytest.approx(ref.dof_armature[rdof])
        assert m.dof_damping[dof] == pytest.approx(ref.dof_damping[rdof])
        limit = _torque_limit(ref, joint)
        assert m.actuator_forcerange[a] == pytest.approx([-limit, limit]), joint


def test_standing_height_matches_the_reference(robot, reference_dir):
    cfg, m = robot
    ref = _reference(reference_dir, cfg.name)
    ours, theirs = _standing_height(m, cfg), _standing_height(ref, cfg)
    assert ours == pytest.approx(theirs, abs=0.02)
    assert cfg.init_height == pytest.approx(ours, abs=1e-3)  # the YAML agrees with the model


def test_init_height_in_config_is_the_models_standing_height(robot):
    cfg, m = robot
    assert _standing_height(m, cfg) == pytest.approx(cfg.init_height, abs=1e-3)


def test_pd_response_matches_the_reference(robot, reference_dir):
    """Free robot, PD to the default pose: the pelvis follows the reference's within 5 mm for 0.6 s.

    The reference gets the same PD law as explicit torques on its motors (clipped to its limits).
    """
    cfg, m = robot
    ours = _with_floor(cfg.mjcf_path)
    d = mujoco.MjData(ours)
    mujoco.mj_resetDataKeyframe(ours, d, ours.key("default").id)
    ref = _with_floor(reference_dir / REFERENCE_FILES[cfg.name])
    ref.opt.timestep = ours.opt.timestep
    rd = mujoco.MjData(ref)
    _set_pose(ref, rd, cfg, cfg.init_height)
    jid = [ref.joint(j).id for j in cfg.joint_names]
    qadr, vadr = ref.jnt_qposadr[jid], ref.jnt_dofadr[jid]
    act = np.array([[a for a in range(ref.nu) if ref.actuator_trnid[a, 0] == j][0] for j in jid])
    limit = np.array([_torque_limit(ref, j) for j in cfg.joint_names])
    q0, kp, kd = cfg.default_pos_array(), cfg.kp_array(), cfg.kd_array()
    gap = 0.0
    for _ in range(round(0.6 / ours.opt.timestep)):
        rd.ctrl[act] = np.clip(kp * (q0 - rd.qpos[qadr]) - kd * rd.qvel[vadr], -limit, limit)
        mujoco.mj_step(ref, rd)
        mujoco.mj_step(ours, d)
        gap = max(gap, abs(d.qpos[2] - rd.qpos[2]))
    assert gap < 0.005


def test_builder_reproduces_the_committed_model(robot, reference_dir):
    from robots.build import build

    cfg, _ = robot
    xml, height, _ = build(reference_dir / REFERENCE_FILES[cfg.name], cfg.name)
    assert xml == cfg.mjcf_path.read_text(), "committed model is stale: rerun python -m robots.build"
    assert height == pytest.approx(cfg.init_height, abs=1e-3)


# ---------------------------------------------------------------- collision filtering


def _collides(ct1, ca1, ct2, ca2) -> bool:
    """MuJoCo's contype/conaffinity filter."""
    return bool((ct1 & ca2) or (ct2 & ca1))


def test_only_collision_links_touch_the_terrain_and_never_each_other(robot):
    cfg, m = robot
    colliding = {m.body(b).id for b in cfg.collision_bodies}
    terrain = (1, 2)  # contype, conaffinity of terrain geoms (docs/ARCHITECTURE.md)
    for g in range(m.ngeom):
        pair = (int(m.geom_contype[g]), int(m.geom_conaffinity[g]))
        assert pair in ((2, 1), (0, 0)), f"geom {g}: contype/conaffinity {pair}"
        assert _collides(*pair, *terrain) == (m.geom_bodyid[g] in colliding), m.body(m.geom_bodyid[g]).name
        for h in range(g + 1, m.ngeom):
            assert not _collides(*pair, m.geom_contype[h], m.geom_conaffinity[h])
    for b in colliding:
        assert any(m.geom_bodyid[g] == b and m.geom_contype[g] for g in range(m.ngeom)), m.body(b).name
    assert m.npair == 0, "no explicit contact pairs"


def test_expected_links_are_the_collision_links(robot):
    """C_l^e per the paper: feet, shanks, thighs, pelvis, torso, and the hands on G1."""
    cfg, _ = robot
    per_robot = {
        "g1": {"pelvis", "left_wrist_roll_rubber_hand", "right_wrist_roll_rubber_hand"},
        "h1": {"pelvis", "torso_link"},
    }[cfg.name]
    thigh = {"g1": "hip_yaw_link", "h1": "hip_pitch_link"}[cfg.name]
    legs = {f"{s}_{link}" for s in ("left", "right") for link in (thigh, "knee_link")}
    assert set(cfg.collision_bodies) == per_robot | legs | set(cfg.foot_bodies)


# ---------------------------------------------------------------- standing and contact sensors


def test_stands_under_pd_and_each_foot_carries_half_the_weight(robot):
    """2 s under the PD actuators at the default pose on a plane: the pelvis stays within 5 cm.

    Only the pelvis' height is free (a vertical slide replaces the free joint): at the SPEC ankle
    gains the free robot is a falling inverted pendulum (see robots/README.md), like Unitree's own
    model. With the pelvis only able to sink, the feet carry all the weight, so each foot's contact
    sensor must read half of it, pointing down (force exerted by the foot on the ground, world frame).
    """
    cfg, _ = robot
    spec = mujoco.MjSpec.from_file(str(cfg.mjcf_path))
    floor = spec.worldbody.add_geom()
    floor.type, floor.size, floor.contype, floor.conaffinity = mujoco.mjtGeom.mjGEOM_PLANE, [0, 0, 1], 1, 2
    base = spec.joint("floating_base")
    base.type, base.axis = mujoco.mjtJoint.mjJNT_SLIDE, [0, 0, 1]
    for key in list(spec.keys):
        spec.delete(key)
    m = spec.compile()
    d = mujoco.MjData(m)
    d.qpos[0] = 0.0  # slide offset from the body's rest height (init_height)
    d.qpos[1:] = cfg.default_pos_array()
    d.ctrl[:] = cfg.default_pos_array()
    base_id = m.body(cfg.base_body).id
    mujoco.mj_forward(m, d)
    start = d.xpos[base_id, 2]
    assert start == pytest.approx(cfg.init_height, abs=1e-3)
    heights = []
    for _ in range(round(2.0 / m.opt.timestep)):
        mujoco.mj_step(m, d)
        heights.append(d.xpos[base_id, 2])
    assert np.max(np.abs(np.array(heights) - start)) < 0.05
    weight = m.body_subtreemass[base_id] * 9.81
    for foot in cfg.foot_bodies:
        s = m.sensor(f"contact_{foot}")
        found, fx, fy, fz = d.sensordata[m.sensor_adr[s.id]:m.sensor_adr[s.id] + 4]
        assert found >= 1
        assert -fz == pytest.approx(weight / 2, rel=0.05)
    for body in set(cfg.collision_bodies) - set(cfg.foot_bodies):
        s = m.sensor(f"contact_{body}")
        assert d.sensordata[m.sensor_adr[s.id]] == 0, f"{body} should not touch the ground when standing"


# ---------------------------------------------------------------- configuration
