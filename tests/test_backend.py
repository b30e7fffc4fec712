"""MujocoBatchBackend: isolation of resets, determinism, substep equivalence, failure reporting, pushes,
per-simulation model fields. A small two-legged toy robot on a plane keeps every test fast."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from envs.backend import MujocoBatchBackend, make_backend

TOY_XML = """
<mujoco model="toy">
  <option timestep="0.005" integrator="implicitfast"/>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1" contype="1" conaffinity="2"/>
    <body name="pelvis" pos="0 0 0.6">
      <freejoint name="floating_base"/>
      <geom name="pelvis" type="box" size="0.1 0.15 0.05" mass="5" contype="2" conaffinity="1"/>
      <body name="left_leg" pos="0 0.1 -0.05">
        <joint name="left_hip" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.45" size="0.03" mass="1" contype="2" conaffinity="1"/>
        <site name="left_foot" pos="0 0 -0.48"/>
      </body>
      <body name="right_leg" pos="0 -0.1 -0.05">
        <joint name="right_hip" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.45" size="0.03" mass="1" contype="2" conaffinity="1"/>
      </body>
    </body>
    <body name="box_mocap" mocap="true" pos="0 0 -5"><geom type="box" size=".1 .1 .1" contype="1" conaffinity="2"/></body>
  </worldbody>
  <actuator>
    <position name="left_hip" joint="left_hip" kp="50" kv="2" forcerange="-40 40"/>
    <position name="right_hip" joint="right_hip" kp="50" kv="2" forcerange="-40 40"/>
  </actuator>
  <sensor>
    <framepos name="pelvis_pos" objtype="body" objname="pelvis"/>
    <contact name="contact_left_leg" body1="left_leg" reduce="netforce" data="found force"/>
  </sensor>
</mujoco>
"""

N = 6


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(TOY_XML)


def _random_start(model, n, rng):
    """Default pose, dropped from slightly different heights with small random velocities."""
    qpos = np.tile(model.qpos0, (n, 1))
    qpos[:, 2] += rng.uniform(0.0, 0.05, n)
    qpos[:, 7:] = rng.uniform(-0.3, 0.3, (n, model.nq - 7))
    qvel = rng.normal(0.0, 0.2, (n, model.nv))
    return qpos, qvel


def _started(model, n=N, seed=0, threads=2):
    be = MujocoBatchBackend(model, n, threads)
    qpos, qvel = _random_start(model, n, np.random.default_rng(seed))
    be.reset(np.arange(n), qpos, qvel)
    return be


def _reference_rollout(model, qpos, qvel, ctrl, nstep):
    """The same rollout on a plain MjData, substep by substep (the independent reference)."""
    d = mujoco.MjData(model)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(model, d)
    d.ctrl[:] = ctrl
    for _ in range(nstep):
        mujoco.mj_step(model, d)
    return d


def test_step_matches_plain_mujoco_and_outputs_are_current(model):
    be = _started(model)
    q0, v0 = be.qpos.copy(), be.qvel.copy()
    be.ctrl[:] = 0.2
    be.step(4)
    for i in (0, N - 1):
        d = _reference_rollout(model, q0[i], v0[i], 0.2, 4)
        np.testing.assert_array_equal(be.qpos[i], d.qpos)
        np.testing.assert_array_equal(be.qvel[i], d.qvel)
        # derived position outputs describe the new state, not the one before the last substep
        mujoco.mj_kinematics(model, d)
        np.testing.assert_array_equal(be.xpos[i], d.xpos)
        np.testing.assert_array_equal(be.site_xpos[i], d.site_xpos)
        np.testing.assert_array_equal(be.sensordata[i, :3], d.xpos[model.body("pelvis").id])


def test_step4_equals_four_single_steps(model):
    a, b = _started(model), _started(model)
    a.ctrl[:] = b.ctrl[:] = -0.1
    for _ in range(5):
        a.step(4)
        for _ in range(4):
            b.step(1)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    np.testing.assert_array_equal(a.qvel, b.qvel)
    np.testing.assert_array_equal(a.sensordata, b.sensordata)
    np.testing.assert_array_equal(a.actuator_force, b.actuator_force)


def test_same_seed_same_states_over_50_steps_across_thread_counts(model):
    a, b = _started(model, seed=3, threads=1), _started(model, seed=3, threads=2)
    ctrl_rng = np.random.default_rng(7)
    for _ in range(50):
        u = ctrl_rng.uniform(-0.5, 0.5, (N, model.nu))
        a.ctrl[:], b.ctrl[:] = u, u
        a.step(4)
        b.step(4)
    np.testing.assert_array_equal(a.qpos, b.qpos)
    np.testing.assert_array_equal(a.xquat, b.xquat)
    assert not np.allclose(a.qpos[0], a.qpos[1])  # the sims really differ from each other


def test_reset_some_leaves_others_bit_identical(model):
    a, b = _started(model), _started(model)
    for be in (a, b):
        be.ctrl[:] = 0.3
        be.step(8)
    ids = np.array([4, 1])  # unsorted on purpose: rows follow the ids given
    new_q = np.tile(model.qpos0, (2, 1))
    new_q[0, 0], new_q[1, 0] = 4.0, 1.0
    a.reset(ids, new_q, np.zeros((2, model.nv)))
    np.testing.assert_array_equal(a.qpos[4, :3], [4.0, 0.0, 0.6])
    np.testing.assert_array_equal(a.qpos[1, :3], [1.0, 0.0, 0.6])
    np.testing.assert_array_equal(a.xpos[4, model.body("pelvis").id], [4.0, 0.0, 0.6])  # forward ran
    np.testing.assert_array_equal(a.ctrl[4], 0.0)  # reset clears the controls of reset sims
    for be in (a, b):
        be.ctrl[:] = 0.3
        be.step(4)
    others = [0, 2, 3, 5]
    np.testing.assert_array_equal(a.qpos[others], b.qpos[others])
    np.testing.assert_array_equal(a.qvel[others], b.qvel[others])
    np.testing.assert_array_equal(a.sensordata[others], b.sensordata[others])


def test_unstable_sim_reported_with_id_others_step_on(model):
    a, b = _started(model), _started(model)
    a.qvel[2, 0] = np.nan
    a.qvel[4, 1] = 1e12  # beyond MuJoCo's mjMAXVAL: "huge velocity"
    a.step(4)
    b.step(4)
    assert a.failed().tolist() == [False, False, True, False, True, False]
    msgs = a.failure_messages()
    assert sorted(msgs) == [2, 4] and "BADQVEL" in msgs[2]
    good = [0, 1, 3, 5]
    np.testing.assert_array_equal(a.qpos[good], b.qpos[good])
    # the caller resets the failed ones; the batch steps on without reporting them again
    q, v = _random_start(model, 2, np.random.default_rng(1))
    a.reset(np.array([2, 4]), q, v)
    a.step(4)
    assert not a.failed().any() and a.failure_messages() == {}


def test_push_adds_to_base_linear_velocity(model):
    be = _started(model)
    before = be.qvel.copy()
    dv = np.array([[0.5, -0.25, 0.0], [0.0, 0.1, 0.0]])
    be.push(np.array([0, 3]), dv)
    np.testing.assert_array_equal(be.qvel[0, :3], before[0, :3] + dv[0])
    np.testing.assert_array_equal(be.qvel[3, :3], before[3, :3] + dv[1])
    np.testing.assert_array_equal(be.qvel[[1, 2, 4, 5]], before[[1, 2, 4, 5]])
    np.testing.assert_array_equal(be.qvel[:, 3:], before[:, 3:])


def test_per_sim_model_field_changes_only_that_sim(model):
    """A heavier pelvis in sim 1 only: after a drop, only sim 1 differs, and its gravity load differs."""
    a, b = _started(model), _started(model)
    pelvis = model.body("pelvis").id
    mass = np.tile(model.body_mass, (N, 1))
    mass[1, pelvis] = 9.0
    a.set_model_field("body_mass", mass)
    np.testing.assert_array_equal(a.model_field("body_mass")[:, pelvis], [5, 9, 5, 5, 5, 5])
    # subtree mass is a mj_setConst output: it must follow (5 + 2 legs of 1 kg)
    assert a.model_field("body_subtreemass")[1, pelvis] == pytest.approx(11.0)
    assert a.model_field("body_subtreemass")[0, pelvis] == pytest.approx(7.0)
    for be in (a, b):
        be.step(20)
    same = [0, 2, 3, 4, 5]
    np.testing.assert_array_equal(a.qpos[same], b.qpos[same])
    assert not np.array_equal(a.qpos[1], b.qpos[1])


def test_bad_input_errors(model):
    be = MujocoBatchBackend(model, 2, 1)
    with pytest.raises(ValueError, match="out of range"):
        be.reset(np.array([2]), np.zeros((1, model.nq)), np.zeros((1, model.nv)))
    with pytest.raises(ValueError, match=r"qpos must be \(1, 9\)"):
        be.reset(np.array([0]), np.zeros((1, 3)), np.zeros((1, model.nv)))
    with pytest.raises(ValueError, match="NaN"):
        be.reset(np.array([0]), np.full((1, model.nq), np.nan), np.zeros((1, model.nv)))
    with pytest.raises(ValueError, match="geom_friction"):
        be.set_model_field("not_a_field", np.zeros((2, 1)))
    with pytest.raises(ValueError, match="shape"):
        be.set_model_field("body_mass", np.zeros((2, 3)))
    with pytest.raises(ValueError, match="unknown simulation backend 'warp'.*mujoco_batch"):
        make_backend("warp", model, 2, 1)
    with pytest.raises(ValueError, match="num_threads"):
        MujocoBatchBackend(model, 2, 0)


# -- domain randomisation -------------------------------------------------------------------------
from envs.domain_rand import DomainRandomizer  # noqa: E402
from envs.sim_config import DomainRandCfg  # noqa: E402

KP, KV, BASE_MASS = 50.0, 2.0, 5.0  # the toy robot's actuators and pelvis


def _randomized(model, cfg, seed=0, n=N):
    be = MujocoBatchBackend(model, n, 1)
    dr = DomainRandomizer(cfg, be, base_body="pelvis", policy_dt=0.02, seed=seed)
    dr.apply_startup()
    return be, dr


def test_domain_rand_values_within_ranges(model):
    cfg = DomainRandCfg(friction_range=(0.4, 0.9), added_mass_range=(-1.0, 2.0), base_com_shift_range=(-0.03, 0.03),
                        motor_strength_range=(0.7, 1.3))
    be, _ = _randomized(model, cfg, n=32)
    pelvis = model.body("pelvis").id
    fr = be.model_field("geom_friction")
    assert ((fr[:, :, 0] >= 0.4) & (fr[:, :, 0] <= 0.9)).all()
    assert (fr[:, :, 0] == fr[:, :1, 0]).all()  # one coefficient for every geom of a sim
    np.testing.assert_array_equal(fr[:, :, 1:], np.broadcast_to(model.geom_friction[:, 1:], fr[:, :, 1:].shape))
    assert np.unique(fr[:, 0, 0]).size == 32  # per sim, not one draw for all
    mass = be.model_field("body_mass")[:, pelvis]
    assert ((mass >= BASE_MASS - 1.0) & (mass <= BASE_MASS + 2.0)).all()
    others = np.delete(np.arange(model.nbody), pelvis)
    np.testing.assert_array_equal(be.model_field("body_mass")[:, others], np.tile(model.body_mass[others], (32, 1)))
    shift = be.model_field("body_ipos")[:, pelvis] - model.body_ipos[pelvis]
    assert (np.abs(shift) <= 0.03 + 1e-12).all() and np.abs(shift).max() > 0.01
    gain, bias = be.model_field("actuator_gainprm"), be.model_field("actuator_biasprm")
    scale = gain[:, :, 0] / KP
    assert ((scale >= 0.7) & (scale <= 1.3)).all()
    np.testing.assert_allclose(bias[:, :, 1], -gain[:, :, 0])  # still a position actuator: bias = -kp q
    np.testing.assert_allclose(bias[:, :, 2], -KV * scale)  # kv scaled with kp


def test_motor_strength_scales_the_applied_torque(model):
    """From rest at q = 0 with target 0.1 rad, the first substep's torque is s * kp * 0.1 (no damping term)."""
    be, dr = _randomized(model, DomainRandCfg(randomize_friction=False, randomize_base_mass=False,
                                              randomize_base_com=False))
    q = np.tile(model.qpos0, (N, 1))
    be.reset(np.arange(N), q, np.zeros((N, model.nv)))
    be.ctrl[:] = 0.1
    be.step(1)
    np.testing.assert_allclose(be.actuator_force, dr.motor_strength * KP * 0.1, rtol=1e-12)


def test_domain_rand_seeded(model):
    cfg = DomainRandCfg()
    a, _ = _randomized(model, cfg, seed=5)
    b, _ = _randomized(model, cfg, seed=5)
    c, _ = _randomized(model, cfg, seed=6)
    for name in ("geom_friction", "body_mass", "body_ipos", "actuator_gainprm"):
        np.testing.assert_array_equal(a.model_field(name), b.model_field(name))
    assert not np.array_equal(a.model_field("body_mass"), c.model_field("body_mass"))


def test_domain_rand_disabled_leaves_model_values(model):
    cfg = DomainRandCfg(randomize_friction=False, randomize_base_mass=False, randomize_base_com=False,
                        randomize_motor_strength=False, push_robots=False)
    be, dr = _randomized(model, cfg)
    for name in ("geom_friction", "body_mass", "body_ipos", "actuator_gainprm", "actuator_biasprm"):
        np.testing.assert_array_equal(be.model_field(name), np.broadcast_to(getattr(model, name), be.model_field(name).shape))
    dr.on_reset(np.arange(N))
    np.testing.assert_array_equal(be.model_field("actuator_gainprm")[:, :, 0], KP)
    assert dr.maybe_push(dr.push_interval_steps) is None


def test_motor_strength_redrawn_only_for_reset_ids(model):
    be, dr = _randomized(model, DomainRandCfg())
    before = be.model_field("actuator_gainprm")[:, :, 0].copy()
    dr.on_reset(np.array([3, 1]))
    after = be.model_field("actuator_gainprm")[:, :, 0]
    changed = np.flatnonzero((after != before).any(axis=1))
    assert changed.tolist() == [1, 3]
    np.testing.assert_allclose(after, dr.motor_strength * KP)


def test_pushes_on_the_interval_within_the_limit(model):
    be, dr = _randomized(model, DomainRandCfg(push_interval_s=0.1, max_push_vel_xy=0.4))
    assert dr.push_interval_steps == 5  # 0.1 s / 0.02 s
    before = be.qvel.copy()
    assert dr.maybe_push(0) is None and dr.maybe_push(4) is None
    np.testing.assert_array_equal(be.qvel, before)
    dv = dr.maybe_push(10)
    assert dv.shape == (N, 3) and (np.abs(dv[:, :2]) <= 0.4).all() and (dv[:, 2] == 0).all()
    np.testing.assert_allclose(be.qvel[:, :3], before[:, :3] + dv)


def test_domain_rand_bad_config_errors(model):
    with pytest.raises(ValueError, match="friction_range"):
        DomainRandCfg(friction_range=(1.0, 0.5))
    be = MujocoBatchBackend(model, 2, 1)
    with pytest.raises(ValueError, match="non-positive"):
        DomainRandomizer(DomainRandCfg(added_mass_range=(-6.0, 0.0)), be, "pelvis", 0.02, 0)
    with pytest.raises(ValueError, match="base body 'torso' not in the model"):
        DomainRandomizer(DomainRandCfg(), be, "torso", 0.02, 0)


def test_mujoco_error_in_one_sim_is_reported_and_its_state_kept():
    """A MuJoCo error (here an unknown constraint type in sim 1, as MuJoCo's own batch test provokes)
    fails that sim alone: failed() names it with MuJoCo's message; it kept its pre-step state."""
    xml = TOY_XML.replace("</worldbody>", '</worldbody><equality><weld body1="box_mocap" body2="pelvis"/></equality>')
    m = mujoco.MjModel.from_xml_string(xml)
    be = _started(m, n=3)
    before = be.qpos.copy()
    eq_type = np.tile(m.eq_type, (3, 1))
    eq_type[1] = 99
    be.set_model_field("eq_type", eq_type)
    be.step(2)
    assert be.failed().tolist() == [False, True, False]
    assert "MuJoCo error" in be.failure_messages()[1]
    np.testing.assert_array_equal(be.qpos[1], before[1])
    assert not np.array_equal(be.qpos[0], before[0])  # the others stepped
