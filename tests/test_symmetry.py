"""Mirror symmetry: joint maps from the MJCF, observation maps checked against mirrored MuJoCo states,
start-up checks of bad maps, and a short training run with mirror augmentation."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch
from tensordict import TensorDict

import robots
from envs.config import load_env_cfg
from envs.observation_mirror import MirrorMap, ObservationMirror, check_mirror_map
from envs.parkour_env import ParkourEnv
from robots.configclass import ConfigError
from robots.mirror import joint_mirror

ROBOTS = ("g1", "h1")
SMALL_FLAT = {"terrain_proportions": {"flat": 1.0}, "num_rows": 2, "num_cols": 2, "max_init_level": 1,
              "tile_length": 8.0, "num_goals": 3}


def expected_by_name(names: list[str]) -> tuple[list[int], list[float]]:
    """Hand-written rule, independent of the MJCF: left <-> right; roll and yaw joints (and the torso's
    yaw) flip sign, pitch, knee, ankle (pitch) and elbow joints do not."""
    swap = {"left": "right", "right": "left"}
    perm, sign = [], []
    for n in names:
        side = n.split("_")[0]
        perm.append(names.index(swap[side] + n[len(side):]) if side in swap else names.index(n))
        sign.append(-1.0 if ("roll" in n or "yaw" in n or n == "torso_joint") else 1.0)
    return perm, sign


def env_for(robot: str, num_envs: int = 2, heightmap_enabled: bool = True, **env_overrides) -> ParkourEnv:
    overrides = {"terrain": SMALL_FLAT, "observations": {"noise": {"enabled": False}},
                 "perception": {"mode": "none"}, "domain_rand": {"push_robots": False},
                 "heightmap_enabled": heightmap_enabled}
    if not heightmap_enabled:
        overrides["observations"]["actor_groups"] = ["proprio"]
    overrides.update(env_overrides)
    return ParkourEnv(load_env_cfg(overrides=overrides), robots.load(robot), num_envs=num_envs, seed=0)


@pytest.mark.parametrize("name", ROBOTS)
def test_joint_map_from_the_mjcf_matches_the_naming_rule(name):
    robot = robots.load(name)
    mirror = joint_mirror(robot)
    perm, sign = expected_by_name(robot.joint_names)
    assert list(mirror.perm) == perm
    assert list(mirror.sign) == sign


@pytest.mark.parametrize("name", ROBOTS)
def test_mirrored_joint_angles_put_every_link_at_the_reflected_place(name):
    """Forward kinematics: with the base at the origin, the mirrored joint vector puts each body where the
    reflection (y -> -y) of its left/right partner was (bodies paired by their names)."""
    robot = robots.load(name)
    mirror = joint_mirror(robot)
    model = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    a = robot.num_actions
    bodies = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(1, model.nbody)]
    partner = [bodies.index(b.replace("left", "#").replace("right", "left").replace("#", "right")) for b in bodies]
    for _ in range(3):
        q = rng.uniform(-0.6, 0.6, a)
        poses = []
        for joints in (q, mirror.apply(q)):
            data.qpos[:] = 0.0
            data.qpos[3] = 1.0
            data.qpos[7:7 + a] = joints
            mujoco.mj_kinematics(model, data)
            poses.append(np.array(data.xpos[1:]))
        reflected = poses[0][partner] * np.array([1.0, -1.0, 1.0])
        np.testing.assert_allclose(poses[1], reflected, atol=1e-4)  # the MJCF is symmetric to 1e-5 m
        assert np.abs(poses[1] - poses[0]).max() > 0.01  # the pose is not symmetric itself


@pytest.mark.parametrize("name", ROBOTS)
def test_mirroring_twice_is_the_identity_for_every_group(name):
    env = env_for(name, num_envs=3)
    mirror = ObservationMirror.from_env(env)
    obs = env.get_observations()
    random = TensorDict({k: torch.randn_like(v) for k, v in obs.items()}, batch_size=obs.batch_size)
    assert set(mirror.groups) == set(obs.keys()) == {"proprio", "proprio_history", "heightmap", "critic"}
    once = mirror.mirror_obs(random)
    twice = mirror.mirror_obs(once)
    for k in obs.keys():
        torch.testing.assert_close(twice[k], random[k], rtol=0, atol=0)
        assert not torch.equal(once[k], random[k])
    actions = torch.randn(3, env.num_actions)
    torch.testing.assert_close(mirror.mirror_actions(mirror.mirror_actions(actions)), actions, rtol=0, atol=0)


def mirrored_state(qpos: np.ndarray, qvel: np.ndarray, names: list[str], y_plane: float):
    """Reflect a MuJoCo state about the world plane y = y_plane (by the naming rule, not the code under test):
    position y and linear velocity y flip, the quaternion (w, x, y, z) -> (w, -x, y, -z), the body-frame
    angular velocity (pseudo-vector) (wx, wy, wz) -> (-wx, wy, -wz), joints swap sides with roll/yaw negated."""
    perm, sign = expected_by_name(names)
    a = len(names)
    q, v = qpos.copy(), qvel.copy()
    q[1] = 2.0 * y_plane - qpos[1]
    q[3:7] = qpos[3:7] * np.array([1.0, -1.0, 1.0, -1.0])
    q[7:7 + a] = qpos[7:7 + a][perm] * sign
    v[0:6] = qvel[0:6] * np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
    v[6:6 + a] = qvel[6:6 + a][perm] * sign
    return q, v


def symmetric_features(env: ParkourEnv, x0: float, y_plane_index: int) -> None:
    """A laterally asymmetric step and pit near (x0, plane), written symmetrically about the grid row
    `y_plane_index` (each feature and its reflection), into the physical and the perceived grid."""
    grid = env.physical_grid
    xs = torch.as_tensor(grid.cell_centres_x(), dtype=torch.float32)
    rows = torch.arange(grid.shape[1])
    dy = (rows - y_plane_index).float() * grid.resolution  # lateral offset of each column from the plane
    feature = torch.zeros(grid.shape)
    near_x = lambda lo, hi: ((xs >= x0 + lo) & (xs <= x0 + hi))[:, None]  # noqa: E731
    feature += 0.15 * (near_x(0.15, 0.5) & ((dy >= 0.12) & (dy <= 0.4))[None, :])  # a step to the left, ahead
    feature -= 0.2 * (near_x(-0.3, 0.05) & ((dy >= -0.45) & (dy <= -0.18))[None, :])  # a pit to the right
    mirror_cols = (2 * y_plane_index - rows).clamp(0, grid.shape[1] - 1)
    total = feature + feature[:, mirror_cols]
    grid.heights += total.to(grid.heights.device)
    env.perceived_grid.heights += total.to(env.perceived_grid.heights.device)


@pytest.mark.parametrize("name", ROBOTS)
def test_observing_a_mirrored_state_equals_mirroring_the_observation(name):
    """Robot 0 gets random states, robot 1 their reflections about a world plane y = const (with the goals
    and the terrain reflected too); over several frames (history included) robot 1's observation equals the
    mirrored observation of robot 0, in every group, heightmaps on a laterally asymmetric terrain included."""
    env = env_for(name)
    mirror = ObservationMirror.from_env(env)
    rng = np.random.default_rng(1)
    a = env.num_actions
    names = env.robot.joint_names
    spawn = env.spawn_table[env.terrain_rows[0], env.terrain_cols[0]].cpu().numpy()
    grid = env.physical_grid
    k = int(round((spawn[1] - grid.origin[1]) / grid.resolution))
    y_plane = grid.origin[1] + k * grid.resolution  # a cell centre: the grid is symmetric about it
    symmetric_features(env, float(spawn[0]), k)
    goals = env.commands.goals[0].clone()
    env.commands.goals[1] = goals * torch.tensor([1.0, -1.0]) + torch.tensor([0.0, 2.0 * y_plane])
    env.commands.goal_idx[:] = 0
    env.commands.lin_vel[1] = env.commands.lin_vel[0]
    ids = torch.arange(2)
    lateral_asymmetry = 0.0
    for frame in range(4):
        qpos = np.zeros(env.model.nq)
        qvel = np.zeros(env.model.nv)
        qpos[0:3] = [spawn[0] + rng.uniform(-0.1, 0.1), y_plane + rng.uniform(-0.1, 0.1),
                     spawn[2] + env.robot.init_height + rng.uniform(-0.05, 0.05)]
        to_goal = np.arctan2(goals[0, 1].item() - qpos[1], goals[0, 0].item() - qpos[0])
        axis = rng.normal(size=3) * np.array([0.3, 0.3, 0.0]) + np.array([0.0, 0.0, 1.0])
        axis /= np.linalg.norm(axis)
        quat = np.zeros(4)
        mujoco.mju_axisAngle2Quat(quat, axis, to_goal + rng.uniform(-1.2, 1.2))
        qpos[3:7] = quat
        qpos[7:7 + a] = env.robot.default_pos_array() + rng.uniform(-0.4, 0.4, a)
        qvel[0:6] = rng.uniform(-1.0, 1.0, 6)
        qvel[6:6 + a] = rng.uniform(-3.0, 3.0, a)
        mq, mv = mirrored_state(qpos, qvel, names, y_plane)
        env.backend.reset(np.array([0, 1]), np.stack([qpos, mq]), np.stack([qvel, mv]))
        last = torch.from_numpy(rng.uniform(-1.0, 1.0, a)).float()
        perm, sign = expected_by_name(names)
        env.last_actions[0] = last
        env.last_actions[1] = last[perm] * torch.tensor(sign)
        env._read_state()
        obs = env._observations(ids if frame == 0 else ids[:0])
        expected = mirror.mirror_obs(obs[0:1])
        for group in obs.keys():
            torch.testing.assert_close(obs[group][1:2], expected[group], atol=2e-5, rtol=1e-5, msg=group)
        heights = obs["heightmap"][0]
        lateral_asymmetry = max(lateral_asymmetry, float((heights - mirror.mirror_group("heightmap", heights)).abs().max()))
    assert lateral_asymmetry > 0.1  # the terrain seen was not laterally symmetric itself
    assert float(obs["proprio_history"][0].std()) > 0  # frames differ: the history's order is exercised


def test_a_map_that_is_not_an_involution_fails_naming_group_and_index():
    with pytest.raises(ValueError, match=r"group 'proprio' is not an involution: index 0 -> 1 -> 2"):
        check_mirror_map("proprio", MirrorMap.of([1, 2, 0], [1, 1, 1]), 3)
    with pytest.raises(ValueError, match=r"group 'critic' is not an involution: index 1 has sign -1"):
        check_mirror_map("critic", MirrorMap.of([0, 2, 1], [1, -1, 1]), 3)
    with pytest.raises(ValueError, match=r"group 'heightmap': index 2 maps to 7, outside \[0, 3\)"):
        check_mirror_map("heightmap", MirrorMap.of([0, 1, 7], [1, 1, 1]), 3)


def test_a_map_of_the_wrong_size_fails_at_start_up_naming_the_group():
    env = env_for("g1", heightmap_enabled=False)
    good = ObservationMirror.from_env(env)
    groups = dict(good.groups)
    groups["proprio"] = MirrorMap.of(range(5), [1.0] * 5)
    with pytest.raises(ValueError, match=r"group 'proprio' has 5 indices .* gives 'proprio' 69 values"):
        ObservationMirror(groups, good.actions, dict(env.obs_builder.dims), env.num_actions)


def test_an_asymmetric_scan_pattern_fails_at_start_up_naming_group_and_index():
    env = env_for("g1", heightmap={"actor": {"forward_range": [-0.35, 0.85], "lateral_range": [-0.35, 0.45],
                                             "spacing": 0.05}})
    with pytest.raises(ValueError, match=r"group 'heightmap': index 15 \(point x=-0.350, y=0.400 m\) has no mirror"):
        ObservationMirror.from_env(env)


def test_symmetry_switch_rejects_a_mirror_loss_without_weight():
    from vbcom.config import compose, experiment_from_dict

    resolved = compose("g1", "blind", "flat", overrides=["train.symmetry.use_mirror_loss=true"])
    with pytest.raises((ConfigError, ValueError), match="mirror_loss_coeff"):
        experiment_from_dict(resolved)


@pytest.mark.parametrize("policy", ["vision", "blind"])
def test_two_iterations_with_augmentation_and_mirror_loss(tmp_path, policy):
    """Augmented minibatches (PPO and estimators) and the mirror loss run through VBComPPO's update."""
    from tests.test_training import make_runner
    from vbcom.symmetry import MirrorAugmentation

    runner = make_runner(policy=policy, log_dir=tmp_path, num_envs=8, extra=[
        "train.symmetry.use_data_augmentation=true", "train.symmetry.use_mirror_loss=true",
        "train.symmetry.mirror_loss_coeff=0.5"])
    alg = runner.alg
    assert isinstance(alg.symmetry.data_augmentation_func, MirrorAugmentation)
    assert alg.estimator_mirror is alg.symmetry.data_augmentation_func
    seen, calls = [], []
    forward = alg.actor.estimate_velocity
    alg.actor.estimate_velocity = lambda h: (seen.append(h.shape[0]), forward(h))[1]
    augment = alg.symmetry.data_augmentation_func

    def recording(env=None, obs=None, actions=None):
        calls.append((None if obs is None else (obs.batch_size[0], sorted(obs.keys())),
                      None if actions is None else actions.shape[0]))
        return augment(env=env, obs=obs, actions=actions)

    alg.symmetry.data_augmentation_func = recording
    runner.learn(2)
    assert runner.iterations_done == 2
    # minibatches: 8 envs x 4 steps / 2 = 16 rows; 2 epochs x 2 minibatches x 2 iterations = 8 of each kind
    keys = ["critic", "proprio", "velocity_estimate"] + (["heightmap"] if policy == "vision" else [])
    assert calls.count(((16, sorted(keys)), 16)) == 8  # augment_batch: observations and actions
    assert calls.count((None, 16)) == 8  # the mirror loss mirrors the action means
    assert len(calls) == 16
    # the estimators' minibatches are doubled to 32 by the mirror
    assert seen and set(seen) == {32}
    obs = runner.env.get_observations()
    with torch.no_grad():  # the stored groups are back in place and the actor still runs on them
        assert runner.alg.actor(obs).shape == (8, runner.env.num_actions)


def test_symmetry_off_builds_no_extension():
    from tests.test_training import make_runner

    runner = make_runner(policy="blind", num_envs=4)
    assert runner.alg.symmetry is None and runner.alg.estimator_mirror is None


def test_augmentation_function_concatenates_originals_and_mirrors_and_the_estimator_targets():
    from vbcom.symmetry import MirrorAugmentation

    env = env_for("g1", heightmap_enabled=False)
    aug = MirrorAugmentation.from_env(env)
    obs = env.get_observations()
    stored = TensorDict({"proprio": obs["proprio"], "critic": obs["critic"],
                         "velocity_estimate": torch.tensor([[0.5, 0.2, -0.1], [0.3, -0.4, 0.0]])}, batch_size=[2])
    actions = torch.randn(2, env.num_actions)
    out_obs, out_actions = aug(env=env, obs=stored, actions=actions)
    assert out_obs.batch_size[0] == 4 and out_actions.shape == (4, env.num_actions)
    torch.testing.assert_close(out_obs["velocity_estimate"][2:], torch.tensor([[0.5, -0.2, -0.1], [0.3, 0.4, 0.0]]))
    torch.testing.assert_close(out_obs["proprio"][:2], obs["proprio"], rtol=0, atol=0)
    perm, sign = expected_by_name(env.robot.joint_names)
    torch.testing.assert_close(out_actions[2:], actions[:, perm] * torch.tensor(sign), rtol=0, atol=0)
    history = obs["proprio_history"]
    velocity = torch.tensor([[1.0, 0.25, 0.1], [0.0, -0.5, 0.2]])
    returns = torch.tensor([3.0, 4.0])
    h, v = aug.velocity_batch(history, velocity)
    torch.testing.assert_close(h, torch.cat([history, aug.mirror.mirror_group("proprio_history", history)]))
    torch.testing.assert_close(v[2:], torch.tensor([[1.0, -0.25, 0.1], [0.0, 0.5, 0.2]]))
    h, g = aug.return_batch(history, returns)
    torch.testing.assert_close(h, torch.cat([history, aug.mirror.mirror_group("proprio_history", history)]))
    torch.testing.assert_close(g, torch.tensor([3.0, 4.0, 3.0, 4.0]))
