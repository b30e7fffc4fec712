"""ParkourEnv: observation groups, history order, terminations, success, resets, seeds, late obstacles,
bad input, unstable simulations and the stock rsl-rl runner."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

import robots
from envs.commands import CommandsCfg
from envs.config import EnvCfg, load_env_cfg
from envs.observations import ObservationsCfg, ProprioNoiseCfg
from envs.perception.config import PerceptionCfg
from envs.parkour_env import ParkourEnv
from envs.sim_config import DomainRandCfg
from envs.terrain.config import TerrainCfg
from robots.configclass import ConfigError

G1_ACTIONS = 20
P = 3 + 3 * G1_ACTIONS + 6  # c_t, q - q0, qd, a_{t-1}, omega, g
ACTOR_POINTS = 25 * 15  # forward -0.35..0.85, lateral -0.35..0.35 at 0.05 m
CRITIC_POINTS = 33 * 21  # forward -0.4..1.2, lateral -0.5..0.5 at 0.05 m
FIXED_LENGTH = CommandsCfg(episode_time_slack=0.0)  # every episode lasts episode_length_s


@pytest.fixture(scope="module")
def g1():
    return robots.load("g1")


def small_cfg(**overrides) -> EnvCfg:
    """Two levels x the four terrain types; everything else as in cfg/env/base.yaml unless overridden."""
    terrain = TerrainCfg(num_rows=2, num_cols=4, max_init_level=1)
    return dataclasses.replace(EnvCfg(terrain=terrain), **overrides)


def quiet_cfg(**overrides) -> EnvCfg:
    """No observation noise, no perception noise, no pushes: exact numbers can be checked."""
    base = dict(
        observations=ObservationsCfg(noise=ProprioNoiseCfg(enabled=False)),
        perception=PerceptionCfg(mode="none"),
        domain_rand=DomainRandCfg(push_robots=False),
    )
    base.update(overrides)
    return small_cfg(**base)


def zeros(env):
    return torch.zeros(env.num_envs, env.num_actions)


def test_observation_groups_shapes_and_dims(g1):
    env = ParkourEnv(small_cfg(), g1, num_envs=3, seed=0)
    obs = env.get_observations()
    expected = {"proprio": P, "proprio_history": 10 * P, "heightmap": ACTOR_POINTS, "critic": P + 3 + CRITIC_POINTS}
    assert set(obs.keys()) == set(expected)
    for name, dim in expected.items():
        assert tuple(obs[name].shape) == (3, dim), name
        assert obs[name].dtype == torch.float32
    assert env.num_obs == P + ACTOR_POINTS  # actor_groups [proprio, heightmap]
    assert env.num_privileged_obs == P + 3 + CRITIC_POINTS
    assert env.num_actions == G1_ACTIONS
    # the longest episode: a 16 m course at v_c = 0.5 m/s with 25 % slack (2000 steps) + 8 holds of 5 steps
    assert env.max_episode_length == 2040
    obs, rew, dones, extras = env.step(zeros(env))
    assert rew.shape == (3,) and dones.shape == (3,)
    assert extras["time_outs"].shape == (3,) and extras["next_base_lin_vel"].shape == (3, 3)
    assert "Parkour/terrain_level" in extras["log"]
    clipped = env.reward_computer.last_clipped.float().mean()
    assert float(extras["log"]["Parkour/reward_clipped_share"]) == float(clipped)  # the share TensorBoard shows


def test_history_is_oldest_first_newest_last(g1):
    env = ParkourEnv(quiet_cfg(), g1, num_envs=2, seed=1)
    obs0 = env.get_observations()
    hist0 = obs0["proprio_history"].view(2, 10, P)
    # after a reset every slot holds the fresh frame
    assert torch.equal(hist0, obs0["proprio"].unsqueeze(1).expand(-1, 10, -1))
    frames = [obs0["proprio"].clone()]
    for _ in range(3):
        obs, _, dones, _ = env.step(0.3 * torch.ones(2, env.num_actions))
        assert not dones.any()
        frames.append(obs["proprio"].clone())
    hist = obs["proprio_history"].view(2, 10, P)
    for k in range(4):  # newest last: slot -1 is this step, slot -4 the reset frame
        assert torch.equal(hist[:, -1 - k], frames[-1 - k])
    assert torch.equal(hist[:, 0], frames[0])  # older slots still hold the reset frame
    assert not torch.equal(frames[-1], frames[-2])


def test_proprio_frame_contents(g1):
    env = ParkourEnv(quiet_cfg(), g1, num_envs=2, seed=2)
    action = torch.linspace(-0.5, 0.5, env.num_actions).expand(2, -1)
    obs, *_ = env.step(action)
    frame = obs["proprio"]
    a = env.num_actions
    # layout: c_t (3), q - q0 (A), qd (A), omega (3), g (3), a_{t-1} (A); scales dof_vel 0.05, ang_vel 0.25
    assert torch.allclose(frame[:, 3:3 + a], env.joint_pos - env.default_joint_pos, atol=1e-6)
    assert torch.allclose(frame[:, 3 + a:3 + 2 * a], 0.05 * env.joint_vel, atol=1e-6)
    assert torch.allclose(frame[:, 3 + 2 * a:6 + 2 * a], 0.25 * env.base_ang_vel, atol=1e-6)
    g = frame[:, 6 + 2 * a:9 + 2 * a]
    assert torch.allclose(g.norm(dim=1), torch.ones(2), atol=1e-5) and bool((g[:, 2] < -0.9).all())
    assert torch.allclose(frame[:, -a:], action)  # the action just applied
    # the critic's copy is the same frame without noise, then 2 * base linear velocity
    critic = obs["critic"]
    assert torch.allclose(critic[:, :P], frame, atol=1e-6)
    assert torch.allclose(critic[:, P:P + 3], 2.0 * env.base_lin_vel, atol=1e-6)


def test_standing_feet_carry_the_robots_weight_upward(g1):
    # contact forces are the forces ON each link (world frame): standing still, the two feet push up
    # with the robot's weight m g and nothing else touches; m is summed from the model's robot bodies
    env = ParkourEnv(quiet_cfg(), g1, num_envs=1, seed=0)
    m = env.model
    root = m.body_rootid[env._foot_bodies[0]]
    weight = float(m.body_mass[m.body_rootid == root].sum()) * 9.81
    support = []
    for step in range(20):  # the first ~3 steps are the 2 cm drop onto the floor
        env.step(zeros(env))
        feet = env.contact_forces[0, env._feet_in_collision]
        if step >= 5:
            assert bool((feet[:, 2] > 0).all())
        support.append(float(feet[:, 2].sum()))
    assert np.mean(support[8:]) == pytest.approx(weight, rel=0.05)
    assert float(env.contact_forces[0, ~env.foot_body_mask].abs().max()) == 0.0


def _over_first_gap(env):
    """Put robot 0 (on a level-1 gap course) above the centre of its first pit; returns that point."""
    row, col = int(env.terrain_rows[0]), int(env.terrain_cols[0])
    # find the first pit on the course line from the height grid itself (cells far below the floor)
    y = (col + 0.5) * env.cfg.terrain.tile_width
    xs = torch.arange(row * 18.0, (row + 1) * 18.0, 0.05)
    h = env.physical_grid.sample(torch.stack([xs, torch.full_like(xs, y)], dim=-1))
    pit = xs[h < -1.0]
    first = pit[: int(torch.nonzero(torch.diff(pit) > 0.051)[0]) + 1] if (torch.diff(pit) > 0.051).any() else pit
    assert first[-1] - first[0] >= 0.55  # level 1 gaps are 0.6-0.8 m wide
    centre = torch.tensor([[float(first.mean()), y]])
    env.place_robots([0], centre, torch.tensor([0.0]))
    return centre


def test_base_height_reward_over_a_gap_reads_the_floor_not_the_pit(g1):
    # right after being placed over a pit the pelvis is ~0.8 m above the floor (z = 0) and 2.3-2.6 m
    # above the pit floor; the base_height term must see the former: weight -10 (G1) * dt 0.02 *
    # (z - 0 - 0.728)^2 is a few 1e-5, where the pit floor would give about -0.5
    env = ParkourEnv(quiet_cfg(), g1, num_envs=1, seed=0)
    env.set_eval_mode(level=1.0, terrain_type="gap")
    _over_first_gap(env)
    _, _, dones, _ = env.step(zeros(env))
    assert not dones[0]
    z = float(env.base_pos[0, 2])
    assert 0.7 < z < 0.85
    assert float(env.episode_sums["base_height"][0]) == pytest.approx(-10.0 * 0.02 * (z - 0.728) ** 2, abs=1e-6)
    assert float(env.base_height[0]) > 2.0  # the terminations still see the pit under the base


def test_robot_over_a_gap_falls_in_and_terminates(g1):
    env = ParkourEnv(quiet_cfg(), g1, num_envs=1, seed=0)
    env.set_eval_mode(level=1.0, terrain_type="gap")
    _over_first_gap(env)
    for step in range(60):
        _, _, dones, extras = env.step(zeros(env))
        if dones[0]:
            break
    assert dones[0], "the robot over a pit must terminate"
    assert not extras["time_outs"][0] and not extras["success"][0]
    assert extras["terminations"]["gap"][0]
    assert extras["episode_metrics"]["fell"][0]
    # the curve's breakdown: the one ended episode was on a gap course and ended by the pit termination
    log = extras["log"]
    assert float(log["Parkour/fall_rate_gap"]) == 1.0 and float(log["Parkour/goals_reached_gap"]) == 0.0
    assert float(log["Parkour/fail_share_gap"]) == 1.0
    # every robot's level by type (TL 1 in this evaluation; no robot on any other type)
    assert {k: float(v) for k, v in log.items() if k.startswith("Parkour/terrain_level_")} == {
        "Parkour/terrain_level_gap": 1.0}
    assert set(k for k in log if k.startswith("Parkour/fail_share_")) == {
        f"Parkour/fail_share_{c}" for c in ("fall", "roll", "pitch", "gap")}
    # it fell ~1.1 m (0.8 m standing + 0.3 m below the floor): free fall takes sqrt(2 * 1.1 / g) = 0.47 s
    assert 15 <= step <= 40
    # the termination penalty, once, on the failure step: weight x dt over the logged episode seconds
    weight = g1.reward_weights["termination"]
    assert extras["log"]["Episode_Reward/termination"] == pytest.approx(weight * env.dt / env.cfg.episode_length_s)


def test_completing_the_course_is_a_success_not_a_failure(g1):
    env = ParkourEnv(quiet_cfg(), g1, num_envs=2, seed=0)
    env.set_eval_mode(level=0.0, terrain_type="flat")
    last_goal = env.commands.goals[0, -1]
    env.commands.goal_idx[0] = env.commands.num_goals - 1  # robot 0: seven goals done already
    env.place_robots([0], last_goal.view(1, 2) + torch.tensor([[0.05, 0.0]]), torch.tensor([0.0]))
    for step in range(5):  # 0.1 s hold at 50 Hz = 5 steps inside the 0.2 m radius
        _, _, dones, extras = env.step(zeros(env))
        if step < 4:
            assert not dones[0]
    assert dones.tolist() == [1, 0]
    # bootstrapped like a time-out (rsl-rl's PPO adds gamma * V on time_outs), still told apart by "success"
    assert extras["success"][0] and extras["time_outs"][0]
    assert not any(bool(m[0]) for m in extras["terminations"].values())
    assert float(extras["log"]["Episode_Reward/termination"]) == 0.0  # finishing is no failure
    ep = extras["episode_metrics"]
    assert ep["success"].tolist() == [True] and ep["fell"].tolist() == [False]
    assert ep["goals_reached"].tolist() == [8] and float(ep["goals_fraction"][0]) == 1.0
    assert ep["reach_steps"].tolist() == [5]
    assert extras["log"]["Parkour/success_rate"] == 1.0 and extras["log"]["Parkour/goals_reached"] == 1.0
    # per terrain type: only the type of the episode that ended (a flat course) is logged
    assert float(extras["log"]["Parkour/goals_reached_flat"]) == 1.0
    assert not any(k in extras["log"] for k in ("Parkour/goals_reached_gap", "Parkour/goals_reached_hurdle"))
    assert float(extras["log"]["Parkour/fall_rate_flat"]) == 0.0 and "Parkour/fall_rate_gap" not in extras["log"]
    assert all(float(extras["log"][f"Parkour/fail_share_{c}"]) == 0.0 for c in ("fall", "roll", "pitch", "gap"))
    # the training curve's speed: a robot placed at rest that holds its pose barely moves in 0.1 s
    assert float(extras["log"]["Parkour/mean_velocity"]) == float(ep["mean_velocity"].mean())
    assert 0.0 <= float(extras["log"]["Parkour/mean_velocity"]) < 0.2
    assert env.successes == 1
    records = env.pop_episode_metrics()
    assert records["success"].tolist() == [True] and records["env_id"].tolist() == [0]


def test_every_command_drawn_leaves_time_to_reach_the_last_goal(g1):
    env = ParkourEnv(quiet_cfg(), g1, num_envs=16, seed=3)
    rows, cols = env.terrain_rows, env.terrain_cols
    start = env.base_pos[:, :2]  # spawn (with its noise), before any step
    path = torch.cat([start[:, None], env.goals_table[rows, cols]], dim=1)
    length = torch.linalg.vector_norm(path[:, 1:] - path[:, :-1], dim=-1).sum(dim=1)
    v_c = env.commands.lin_vel
    assert float(v_c.min()) < 0.79  # a command the fixed 20 s episode could not finish
    walk_time = env.episode_limit.float() * env.dt - 8 * 0.1  # minus the goals' holds
    assert bool((v_c * walk_time >= 1.25 * length - 1e-3).all())
    assert int(env.episode_limit.max()) <= env.max_episode_length


def test_time_out_is_reported_for_bootstrapping(g1):
    env = ParkourEnv(quiet_cfg(episode_length_s=0.1, commands=FIXED_LENGTH),
                     g1, num_envs=2, seed=0)  # 5 steps
    for step in range(5):
        _, _, dones, extras = env.step(zeros(env))
    assert dones.tolist() == [1, 1]
    assert extras["time_outs"].tolist() == [True, True]
    assert env.episode_length_buf.tolist() == [0, 0]


def test_resetting_some_envs_leaves_the_others_untouched(g1):
    a = ParkourEnv(quiet_cfg(), g1, num_envs=3, seed=5)
    b = ParkourEnv(quiet_cfg(), g1, num_envs=3, seed=5)
    for _ in range(5):
        a.step(zeros(a))
        b.step(zeros(b))
    a.reset_idx(torch.tensor([1]))
    assert a.episode_length_buf.tolist() == [5, 0, 5]
    for _ in range(5):
        a.step(zeros(a))
        b.step(zeros(b))
    keep = [0, 2]
    assert np.array_equal(a.backend.qpos[keep], b.backend.qpos[keep])
    assert np.array_equal(a.backend.qvel[keep], b.backend.qvel[keep])
    assert torch.equal(a.commands.goal_idx[keep], b.commands.goal_idx[keep])
    assert a.episode_length_buf.tolist() == [10, 5, 10]


def _rollout(g1, seed, steps=50):
    env = ParkourEnv(small_cfg(), g1, num_envs=3, seed=seed)
    gen = torch.Generator().manual_seed(123)
    out = []
    for _ in range(steps):
        obs, rew, dones, _ = env.step(0.5 * torch.randn(3, env.num_actions, generator=gen))
        out.append((obs["proprio"].clone(), obs["heightmap"].clone(), rew.clone(), dones.clone()))
    return out


def test_same_seed_same_first_50_steps(g1):
    first, second = _rollout(g1, seed=7), _rollout(g1, seed=7)
    for x, y in zip(first, second):
        for u, v in zip(x, y):
            assert torch.equal(u, v)
    other = _rollout(g1, seed=8, steps=3)
    assert not torch.equal(first[2][0], other[2][0])


def test_bad_input_errors_name_the_problem(g1):
    for bad in (0, -3, 2.5):
        with pytest.raises(ValueError, match="num_envs"):
            ParkourEnv(small_cfg(), g1, num_envs=bad)
    with pytest.raises(ValueError, match=r"unknown observation group.*'vision'.*valid groups"):
        ObservationsCfg(actor_groups=["proprio", "vision"])
    with pytest.raises(ConfigError, match="lidar"):
        load_env_cfg(overrides={"observations": {"critic_groups": ["lidar"]}})
    with pytest.raises(ConfigError, match="unknown key 'episode_len'"):
        load_env_cfg(overrides={"episode_len": 3.0})
    with pytest.raises(ValueError, match="heightmap_enabled"):
        small_cfg(heightmap_enabled=False)  # default actor_groups still asks for the heightmap
    env = ParkourEnv(small_cfg(), g1, num_envs=1)
    with pytest.raises(ValueError, match="unknown observation group"):
        env.group_dim(["proprio", "bogus"])
    with pytest.raises(ValueError, match="actions must be"):
        env.step(torch.zeros(1, 3))
    with pytest.raises(ValueError, match="available types"):
        env.set_eval_mode(level=1.0, terrain_type="stairs")


def test_blind_config_skips_the_heightmap(g1):
    cfg = small_cfg(heightmap_enabled=False, observations=ObservationsCfg(actor_groups=["proprio", "proprio_history"]))
    env = ParkourEnv(cfg, g1, num_envs=2)
    obs, *_ = env.step(zeros(env))
    assert "heightmap" not in obs.keys()
    assert env.num_obs == 11 * P


def test_unstable_sim_is_reset_and_counted_with_a_warning(g1):
    env = ParkourEnv(quiet_cfg(), g1, num_envs=3, seed=0)
    for _ in range(3):
        env.step(zeros(env))
    env.backend.qvel[1, 6:] = np.nan  # corrupt robot 1's joint velocities
    with pytest.warns(RuntimeWarning, match=r"unstable simulation.*\[1\]"):
        obs, rew, dones, extras = env.step(zeros(env))
    assert dones.tolist() == [0, 1, 0]
    assert not extras["time_outs"][1]
    assert env.sim_failures == 1
    assert env.episode_length_buf.tolist() == [4, 0, 4]
    assert all(bool(torch.isfinite(obs[k]).all()) for k in obs.keys()) and bool(torch.isfinite(rew).all())
    assert np.isfinite(env.backend.qvel).all()
    env.step(zeros(env))  # and the batch goes on


def test_stock_rsl_rl_runner_trains_two_iterations(g1, tmp_path):
    from rsl_rl.runners import OnPolicyRunner

    env = ParkourEnv(small_cfg(), g1, num_envs=2, seed=0)
    train_cfg = {
        "num_steps_per_env": 4,
        "save_interval": 50,
        "obs_groups": {"actor": ["proprio", "heightmap"], "critic": ["critic"]},
        "algorithm": {"class_name": "PPO", "num_learning_epochs": 1, "num_mini_batches": 1, "learning_rate": 1e-3},
        "actor": {"class_name": "MLPModel", "hidden_dims": [32, 32], "activation": "elu",
                  "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 1.0}},
        "critic": {"class_name": "MLPModel", "hidden_dims": [32, 32], "activation": "elu"},
    }
    runner = OnPolicyRunner(env, train_cfg, log_dir=str(tmp_path), device="cpu")
    runner.learn(num_learning_iterations=2)
    assert runner.current_learning_iteration == 1
    assert (tmp_path / "model_1.pt").is_file()
    policy = runner.get_inference_policy()
    actions = policy(env.get_observations())
    assert actions.shape == (2, G1_ACTIONS) and bool(torch.isfinite(actions).all())


def test_next_base_lin_vel_is_the_pre_reset_velocity(g1):
    short = ParkourEnv(quiet_cfg(episode_length_s=0.1, commands=FIXED_LENGTH), g1, num_envs=2, seed=4)  # time-out after 5 steps
    long = ParkourEnv(quiet_cfg(), g1, num_envs=2, seed=4)
    action = 0.4 * torch.ones(2, short.num_actions)
    for _ in range(5):
        _, _, dones, extras = short.step(action)
        long.step(action)
    assert dones.tolist() == [1, 1]
    assert torch.equal(extras["next_base_lin_vel"], long.base_lin_vel)  # the state the physics reached
    assert not torch.allclose(extras["next_base_lin_vel"], short.base_lin_vel)  # not the fresh reset's


def test_termination_functions_by_hand():
    from envs.terminations import TerminationCfg, TerminationInputs, compute_failures, roll_pitch_from_quat

    # rotations of 0.5 rad about x (roll) and 1.2 rad about y (pitch): q = (cos(a/2), sin(a/2) * axis)
    q = torch.tensor([[math.cos(0.25), math.sin(0.25), 0.0, 0.0], [math.cos(0.6), 0.0, math.sin(0.6), 0.0]])
    roll, pitch = roll_pitch_from_quat(q)
    assert roll.tolist() == pytest.approx([0.5, 0.0], abs=1e-5)
    assert pitch.tolist() == pytest.approx([0.0, 1.2], abs=1e-5)
    cfg = TerminationCfg(min_base_height=0.3, max_roll=1.0, max_pitch=1.0, gap_fall_depth=0.3)
    # robots: standing; pitched over; collapsed on the floor; dropped 0.35 m below the floor into a 1.65 m pit;
    # crouching (pelvis 0.65 m) over a 0.4 m hurdle, 0.25 m above the bar but 0.65 m above the floor;
    # falling into a pit, still 0.1 m above the floor level (the gap termination has not fired yet)
    s = TerminationInputs(
        base_pos=torch.tensor([[0.0, 0.0, 0.75], [0.0, 0.0, 0.75], [0.0, 0.0, 0.25], [0.0, 0.0, -0.35],
                               [0.0, 0.0, 0.65], [0.0, 0.0, 0.1]]),
        base_height=torch.tensor([0.75, 0.75, 0.25, 1.3, 0.25, 1.75]),
        roll=torch.zeros(6), pitch=torch.tensor([0.0, 1.2, 0.0, 0.0, 0.0, 0.0]), floor_z=torch.zeros(6))
    any_failure, parts = compute_failures(s, cfg)
    assert any_failure.tolist() == [False, True, True, True, False, False]
    assert parts["pitch"].tolist() == [False, True, False, False, False, False]
    assert parts["fall"].tolist() == [False, False, True, False, False, False]
    assert parts["gap"].tolist() == [False, False, False, True, False, False]


def test_non_finite_actions_are_rejected(g1):
    env = ParkourEnv(small_cfg(), g1, num_envs=2)
    actions = zeros(env)
    actions[1, 3] = float("nan")
    with pytest.raises(ValueError, match=r"env\(s\) \[1\]"):
        env.step(actions)
