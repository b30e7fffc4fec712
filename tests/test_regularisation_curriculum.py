"""Regularisation curriculum: the scale's schedule, how it weights the reward, and the env's state round trip."""
from __future__ import annotations

import pytest
import torch

import robots
from envs.config import EnvCfg
from envs.observations import ObservationsCfg, ProprioNoiseCfg
from envs.parkour_env import ParkourEnv
from envs.perception.config import PerceptionCfg
from envs.rewards import RewardComputer, RewardParamsCfg
from envs.rewards.regularisation_curriculum import RegularisationCurriculum, RegularisationCurriculumCfg
from envs.sim_config import DomainRandCfg
from envs.terrain.config import TerrainCfg
from robots.configclass import ConfigError
from tests.test_rewards import N, _set, neutral_state
from vbcom.config import compose, experiment_from_dict

DT = 0.02


def curriculum(**cfg) -> RegularisationCurriculum:
    return RegularisationCurriculum(RegularisationCurriculumCfg(enabled=True, **cfg), dt=DT)


def test_scale_grows_at_the_end_of_a_window_whose_clipped_share_is_at_most_the_target():
    c = curriculum(initial_scale=0.5, growth=1.5, target_below_floor_share=0.25, window_s=4 * DT)
    # one of four robots clipped on every step: share 0.25, at the target
    clipped = torch.tensor([True, False, False, False])
    assert [c.step(clipped) for _ in range(4)] == [False, False, False, True]
    assert c.scale == pytest.approx(0.75) and c.last_share == pytest.approx(0.25)
    # half of them clipped on two of the four steps, none on the others: share 0.25 again
    half = torch.tensor([True, True, False, False])
    none = torch.zeros(4, dtype=torch.bool)
    for step in (half, none, half, none):
        c.step(step)
    assert c.scale == pytest.approx(1.0)  # 0.75 x 1.5 capped at the paper's weights
    # above the target: the scale never shrinks; at 1 it no longer moves
    for _ in range(4):
        c.step(torch.ones(4, dtype=torch.bool))
    assert c.scale == 1.0 and c.last_share == 1.0 and c.advances == 2
    for _ in range(4):
        c.step(none)
    assert c.scale == 1.0 and c.advances == 2


def test_state_round_trip_and_bad_values():
    c = curriculum()
    c.load_state_dict({"scale": 0.3, "advances": 7})
    d = curriculum()
    d.load_state_dict(c.state_dict())
    assert (d.scale, d.advances) == (0.3, 7)
    with pytest.raises(ValueError, match="scale must be in"):
        d.load_state_dict({"scale": 0.0})
    for bad, match in [({"initial_scale": 1.5}, "initial_scale"), ({"growth": 1.0}, "growth"),
                       ({"target_below_floor_share": 1.0}, "target_below_floor"), ({"window_s": 0.0}, "window_s")]:
        with pytest.raises(ValueError, match=match):
            RegularisationCurriculumCfg(enabled=True, **bad)
    for bad in (0.0, 1.2):
        with pytest.raises(ValueError, match="pin_scale must be in"):
            RegularisationCurriculumCfg(enabled=True, pin_scale=bad)


def test_a_pinned_scale_never_grows_and_replaces_a_saved_one():
    # every window at share 0: unpinned, each window would grow the scale by 1.5
    c = curriculum(initial_scale=0.05, growth=1.5, target_below_floor_share=0.25, window_s=2 * DT, pin_scale=0.28)
    assert c.scale == 0.28
    none = torch.zeros(4, dtype=torch.bool)
    assert not any(c.step(none) for _ in range(8))
    assert c.scale == 0.28 and c.last_share == 0.0
    note = c.load_state_dict({"scale": 0.21, "advances": 5})
    assert c.scale == 0.28 and c.advances == 5
    assert "0.28" in note and "0.21" in note
    assert curriculum().load_state_dict({"scale": 0.21}) is None


def test_scale_weights_the_regularisation_before_the_clip_and_never_the_task_terms():
    # as test_rewards' clip case: yaw on target (task +0.04), v_z = 2 m/s (regularisation -0.08), robot 0 with
    # one link in contact (-0.3). Floor: -0.5 x 0.04 = -0.02
    s = neutral_state()
    forces = torch.zeros(N, 5, 3)
    forces[0, 1, 2] = 5.0
    _set(base_lin_vel=[[0.0, 0.0, 2.0]] * N, delta_yaw=[0.0] * N, contact_forces=forces)(s)
    computer = RewardComputer({"tracking_yaw": 2.0, "collision": -15.0, "lin_vel_z": -1.0}, 0.02)
    computer.regularisation_scale = 0.125  # -0.08 x 0.125 = -0.01, above the floor: not clipped
    total, per_term = computer.compute(s)
    torch.testing.assert_close(total, torch.tensor([0.04 - 0.3 - 0.01, 0.04 - 0.01]))
    assert computer.last_clipped.tolist() == [False, False]
    torch.testing.assert_close(per_term["lin_vel_z"], torch.tensor([-0.08, -0.08]))  # logs keep the full weight
    computer.regularisation_scale = 0.5  # -0.04: floored at -0.02 again
    total, _ = computer.compute(s)
    torch.testing.assert_close(total, torch.tensor([0.04 - 0.3 - 0.02, 0.04 - 0.02]))
    assert computer.last_clipped.tolist() == [True, True] and computer.last_below_floor.tolist() == [True, True]
    # without a clip the same steps lie below the floor (what the curriculum judges), but count in full
    plain = RewardComputer({"tracking_yaw": 2.0, "collision": -15.0, "lin_vel_z": -1.0}, 0.02,
                           RewardParamsCfg(reward_clip="none"))
    plain.regularisation_scale = 0.5
    total, _ = plain.compute(s)
    torch.testing.assert_close(total, torch.tensor([0.04 - 0.3 - 0.04, 0.04 - 0.04]))
    assert plain.last_clipped.tolist() == [False, False] and plain.last_below_floor.tolist() == [True, True]


def env_cfg(reg: RegularisationCurriculumCfg) -> EnvCfg:
    return EnvCfg(terrain=TerrainCfg(num_rows=2, num_cols=4, max_init_level=1),
                  observations=ObservationsCfg(noise=ProprioNoiseCfg(enabled=False)),
                  perception=PerceptionCfg(mode="none"), domain_rand=DomainRandCfg(push_robots=False),
                  rewards=RewardParamsCfg(regularisation_curriculum=reg))


def test_env_scales_its_reward_logs_the_scale_and_checkpoints_carry_it():
    g1 = robots.load("g1")
    # target share 0.99: a window grows unless every step of it lies below the floor (zero actions: it does not)
    reg = RegularisationCurriculumCfg(enabled=True, initial_scale=0.1, growth=2.0, target_below_floor_share=0.99,
                                      window_s=5 * DT)
    env = ParkourEnv(env_cfg(reg), g1, num_envs=2, seed=0)
    assert env.reward_computer.regularisation_scale == pytest.approx(0.1)
    for _ in range(10):
        _, _, _, extras = env.step(torch.zeros(env.num_envs, env.num_actions))
    assert env.reward_computer.regularisation_scale == pytest.approx(0.4)
    assert float(extras["log"]["Parkour/regularisation_scale"]) == pytest.approx(0.4)
    state = env.curriculum_state()
    assert state["regularisation_curriculum"] == {"scale": pytest.approx(0.4), "advances": 2}
    resumed = ParkourEnv(env_cfg(reg), g1, num_envs=2, seed=1)
    resumed.load_curriculum_state(state)
    assert resumed.reward_computer.regularisation_scale == pytest.approx(0.4)
    pinned = ParkourEnv(env_cfg(RegularisationCurriculumCfg(enabled=True, pin_scale=0.25)), g1, num_envs=2, seed=1)
    notes = pinned.load_curriculum_state(state)
    assert pinned.reward_computer.regularisation_scale == 0.25
    assert any("pinned at 0.25" in n and "0.4" in n for n in notes)
    # off (the default): full weights, nothing logged or saved
    plain = ParkourEnv(env_cfg(RegularisationCurriculumCfg()), g1, num_envs=2, seed=0)
    _, _, _, extras = plain.step(torch.zeros(plain.num_envs, plain.num_actions))
    assert plain.reward_computer.regularisation_scale == 1.0
    assert "Parkour/regularisation_scale" not in extras["log"]
    assert "regularisation_curriculum" not in plain.curriculum_state()


def test_yaml_switches_it_on_and_keys_are_checked():
    resolved = compose("g1", "vision", "flat", overrides=["env.rewards.regularisation_curriculum.enabled=true"])
    cfg = experiment_from_dict(resolved).env.rewards.regularisation_curriculum
    assert cfg.enabled is True and cfg.initial_scale == 0.05
    with pytest.raises(ConfigError, match="did you mean 'growth'"):
        compose("g1", "vision", "flat", overrides=["env.rewards.regularisation_curriculum.growht=1.2"])
