"""The weighted reward sum (weights, dt, the regularisation clip and its modes, skipped zero-weight terms,
bad weights and names) and the reward inputs (validation, soft limits, params, feet air time, contact),
on the neutral state of test_rewards.py."""
from __future__ import annotations

from pathlib import Path

import pytest
import torch

from envs.rewards import (REWARDS, FeetAirTime, RewardComputer, RewardParamsCfg, compute_rewards, feet_in_contact,
                          soft_joint_pos_limits, soft_limits)
from robots.configclass import ConfigError, from_dict, load_yaml
from test_rewards import B, N, _set, neutral_state


# ---------------------------------------------------------------- the weighted sum

def test_compute_applies_weight_and_dt():
    s = neutral_state()
    _set(delta_yaw=[0.0, 1.0], base_lin_vel=[[0.0, 0.0, 0.5], [0.0, 0.0, 0.0]])(s)
    total, per_term = RewardComputer({"tracking_yaw": 2.0, "lin_vel_z": -1.0, "collision": 0.0}, dt=0.02).compute(s)
    # tracking_yaw: 2 * 0.02 * (1, e^-1) = (0.04, 0.0147152); lin_vel_z: -1 * 0.02 * (0.25, 0) = (-0.005, 0)
    assert set(per_term) == {"tracking_yaw", "lin_vel_z"}  # weight 0: not reported
    torch.testing.assert_close(per_term["tracking_yaw"], torch.tensor([0.04, 0.0147152]))
    torch.testing.assert_close(per_term["lin_vel_z"], torch.tensor([-0.005, 0.0]))
    torch.testing.assert_close(total, torch.tensor([0.035, 0.0147152]))
    total2, _ = compute_rewards(s, {"tracking_yaw": 2.0, "lin_vel_z": -1.0}, 0.02)
    torch.testing.assert_close(total2, total)


def test_regularisation_clip_keeps_the_task_terms_in_full():
    # both robots: yaw on target (task +2 * 0.02 = 0.04) and v_z = 2 m/s (regularisation -1 * 0.02 * 4 = -0.08);
    # robot 0 has one non-foot link in contact (-15 * 0.02 = -0.3), robot 1 all three (-0.9)
    s = neutral_state()
    forces = torch.zeros(N, B, 3)
    forces[0, 1, 2] = 5.0
    forces[1, [1, 2, 4], 2] = 5.0
    _set(base_lin_vel=[[0.0, 0.0, 2.0]] * N, delta_yaw=[0.0] * N, contact_forces=forces)(s)
    weights = {"tracking_yaw": 2.0, "collision": -15.0, "lin_vel_z": -1.0}
    computer = RewardComputer(weights, 0.02)  # default: reward_clip regularisation, floor 0.5
    total, _ = computer.compute(s)
    # the regularisation -0.08 is floored at -0.5 * 0.04 = -0.02; the collision counts in full
    torch.testing.assert_close(total[:2], torch.tensor([0.04 - 0.3 - 0.02, 0.04 - 0.9 - 0.02]))
    assert computer.last_clipped[:2].tolist() == [True, True]
    # legged_gym's clip of the total makes one link and three links cost the same (nothing)
    legacy, _ = RewardComputer(weights, 0.02, RewardParamsCfg(reward_clip="total")).compute(s)
    torch.testing.assert_close(legacy[:2], torch.tensor([0.0, 0.0]))
    # a small regularisation is not clipped: v_z = 0.5 costs -0.005 > -0.02
    _set(base_lin_vel=[[0.0, 0.0, 0.5]] * N)(s)
    total, _ = computer.compute(s)
    torch.testing.assert_close(total[:2], torch.tensor([0.04 - 0.3 - 0.005, 0.04 - 0.9 - 0.005]))
    assert computer.last_clipped[:2].tolist() == [False, False]


def test_bad_reward_clip_names_the_choices():
    with pytest.raises(ValueError, match="reward_clip 'positive' is not one of"):
        RewardParamsCfg(reward_clip="positive")
    with pytest.raises(ValueError, match="task_terms \\['tracking_speed'\\] are not reward terms"):
        RewardComputer({"tracking_yaw": 1.0}, 0.02, RewardParamsCfg(task_terms=("tracking_speed",)))


def test_total_is_clipped_at_zero_in_legacy_mode_unless_disabled():
    s = neutral_state()
    _set(base_lin_vel=[[0.0, 0.0, 0.5], [0.0, 0.0, 0.0]], delta_yaw=[0.0, 0.0])(s)
    weights = {"lin_vel_z": -1.0, "tracking_yaw": 0.1}
    # robot 0: -1 * 0.02 * 0.25 + 0.1 * 0.02 * 1 = -0.003 -> clipped to 0; robot 1: 0 + 0.002 = 0.002
    clipped, per_term = RewardComputer(weights, 0.02, RewardParamsCfg(reward_clip="total")).compute(s)
    torch.testing.assert_close(clipped, torch.tensor([0.0, 0.002]))
    torch.testing.assert_close(per_term["lin_vel_z"], torch.tensor([-0.005, 0.0]))  # terms stay unclipped
    raw, _ = RewardComputer(weights, 0.02, RewardParamsCfg(reward_clip="none")).compute(s)
    torch.testing.assert_close(raw, torch.tensor([-0.003, 0.002]))


def test_zero_weight_terms_are_not_evaluated(monkeypatch):
    def broken(s):
        raise AssertionError("a weight-0 term was evaluated")
    monkeypatch.setitem(REWARDS, "collision", broken)
    computer = RewardComputer({"collision": 0.0, "orientation": -2.0}, dt=0.02)
    assert computer.names == ["orientation"]
    computer.compute(neutral_state())


def test_computer_uses_its_own_params():
    s = neutral_state()
    _set(contact_forces=[[[0, 0, 0], [0, 0, 0.3], [0, 0, 0], [0, 0, 0], [0, 0, 0]]] * 2)(s)
    # 0.3 N on body 1: counts at the default 0.1 N threshold, not at 0.5 N; weight -15, dt 0.02 -> -0.3
    _, default = RewardComputer({"collision": -15.0}, 0.02).compute(s)
    _, strict = RewardComputer({"collision": -15.0}, 0.02, RewardParamsCfg(collision_force_threshold=0.5)).compute(s)
    torch.testing.assert_close(default["collision"], torch.tensor([-0.3, -0.3]))
    torch.testing.assert_close(strict["collision"], torch.tensor([0.0, 0.0]))
    assert s.params == RewardParamsCfg()  # the caller's inputs are left as they were


def test_unknown_name_is_an_error_listing_valid_names():
    with pytest.raises(ValueError) as err:
        RewardComputer({"colision": -15.0, "orientation": -2.0}, dt=0.02)
    message = str(err.value)
    assert "colision" in message and "did you mean 'collision'" in message
    assert all(name in message for name in REWARDS)


@pytest.mark.parametrize("weights,dt", [({"orientation": float("nan")}, 0.02), ({"orientation": "big"}, 0.02),
                                        ({"orientation": -2.0}, 0.0), ({"orientation": -2.0}, -0.02)])
def test_bad_weight_or_dt_is_an_error(weights, dt):
    with pytest.raises(ValueError):
        RewardComputer(weights, dt=dt)


def test_robot_config_weights_are_valid_names():
    files = sorted(Path(__file__).resolve().parents[1].glob("cfg/robot/*.yaml"))
    assert {p.stem for p in files} >= {"g1", "h1"}
    for path in files:
        weights = load_yaml(path)["reward_weights"]
        RewardComputer(weights, dt=0.02)  # raises naming any unknown term
        assert set(weights) == set(REWARDS), path  # every term of the paper's table has a weight


# ---------------------------------------------------------------- inputs, params, air time

def test_validate_names_the_wrong_field():
    s = neutral_state()
    s.kp = torch.ones(3)
    s.first_contact = torch.zeros(N, 2)
    s.hip_joint_ids = torch.tensor([0, 6])
    with pytest.raises(ValueError) as err:
        s.validate()
    message = str(err.value)
    assert "kp: expected shape (A,) = (6,), got (3,)" in message
    assert "first_contact: expected dtype torch.bool" in message
    assert "hip_joint_ids: indices must be in [0, 6)" in message


def test_computer_rejects_mis_filled_inputs():
    s = neutral_state()
    s.base_height = torch.zeros(N, 1)
    with pytest.raises(ValueError, match="base_height"):
        RewardComputer({"base_height": -10.0}, 0.02).compute(s)


def test_soft_limits():
    # range [-1, 3]: middle 1, half-width 2 * 0.9 = 1.8 -> [-0.8, 2.8]
    torch.testing.assert_close(soft_joint_pos_limits(torch.tensor([[-1.0, 3.0]]), 0.9), torch.tensor([[-0.8, 2.8]]))
    torch.testing.assert_close(soft_limits(torch.tensor([10.0, 20.0]), 0.9), torch.tensor([9.0, 18.0]))
    with pytest.raises(ValueError, match=r"\(A, 2\)"):
        soft_joint_pos_limits(torch.tensor([1.0, 2.0]), 0.9)


def test_params_config():
    with pytest.raises(ValueError, match="soft_torque_limit_factor"):
        RewardParamsCfg(soft_torque_limit_factor=1.5)
    assert from_dict(RewardParamsCfg, {"collision_force_threshold": 0.2}).collision_force_threshold == 0.2
    with pytest.raises(ConfigError):
        from_dict(RewardParamsCfg, {"collision_threshold": 0.2})


def test_feet_air_time_bookkeeping():
    timer = FeetAirTime(num_envs=1, dt=0.02)
    # left foot: on the ground, lifts for two steps, lands on the fourth; right foot stays down
    contacts = [[True, True], [False, True], [False, True], [True, True], [True, True]]
    seen = [timer.update(torch.tensor([c])) for c in contacts]
    air = [a[0].tolist() for a, _ in seen]
    first = [f[0].tolist() for _, f in seen]
    # the air time grows by 0.02 per step off the ground and includes the landing step: 0.02, 0.04, 0.06
    for got, want in zip(air, [[0.02, 0.02], [0.02, 0.02], [0.04, 0.02], [0.06, 0.02], [0.02, 0.02]]):
        assert got == pytest.approx(want)
    assert first == [[False, False], [False, False], [False, False], [True, False], [False, False]]


def test_feet_air_time_reset_and_errors():
    timer = FeetAirTime(num_envs=2, dt=0.02)
    timer.update(torch.tensor([[False, True], [False, True]]))
    timer.reset(torch.tensor([0]))
    air, first = timer.update(torch.tensor([[True, True], [True, True]]))
    # robot 0 restarted standing: no landing; robot 1 lands after 0.04 s
    assert first.tolist() == [[False, False], [True, False]]
    assert air[1, 0].item() == pytest.approx(0.04)
    with pytest.raises(ValueError, match="bool tensor of shape"):
        timer.update(torch.zeros(2, 2))
    with pytest.raises(ValueError, match="dt > 0"):
        FeetAirTime(num_envs=2, dt=0.0)


def test_feet_in_contact_uses_vertical_force():
    forces = torch.tensor([[[5.0, 0.0, 0.5], [0.0, 0.0, 2.0]]])
    assert feet_in_contact(forces, 1.0).tolist() == [[False, True]]
