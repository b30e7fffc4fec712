"""The robot configurations (cfg/robot/*.yaml): gains, default pose and reward weights as SPEC section 2 and
the paper's appendix give them, arrays in action order, and YAML mistakes that name the key and the file."""
from __future__ import annotations

import pytest
import yaml

import robots
from robots.configclass import ConfigError
from test_robots import ARM, ROBOT_NAMES, spec_gains


# The paper's reward table (appendix): name -> (H1, G1)
PAPER_REWARDS = {
    "tracking_goal_vel": (5.0, 2.0), "tracking_yaw": (5.0, 2.0), "collision": (-15.0, -15.0),
    "lin_vel_z": (-1.0, -1.0), "ang_vel_xy": (-0.05, -0.05), "orientation": (-2.0, -2.0),
    "dof_acc": (-2.5e-7, -2.5e-7), "dof_vel": (-5e-4, -5e-4), "torques": (-1e-5, -1e-5),
    "action_rate": (-0.3, -0.3), "dof_pos_limits": (-2.0, -2.0), "dof_vel_limits": (-1.0, -1.0),
    "torque_limits": (-1.0, -1.0), "base_height": (0.0, -10.0), "feet_air_time": (4.0, 1.0),
    "feet_stumble": (-1.0, -1.0), "arm_joint_deviation": (-0.5, -0.5), "hip_joint_deviation": (-5.0, -0.5),
    "waist_joint_deviation": (-5.0, 0.0), "feet_distance": (1.0, 0.0), "feet_lateral_distance": (10.0, 0.5),
    "knee_lateral_distance": (5.0, 0.0), "feet_ground_parallel": (-10.0, -0.02),
}


@pytest.fixture(scope="module", params=ROBOT_NAMES)
def robot(request):
    return robots.load(request.param)


def test_config_values_follow_spec_and_paper(robot):
    cfg = robot
    for joint in cfg.joint_names:
        assert (cfg.stiffness[joint], cfg.damping[joint]) == spec_gains(cfg.name, joint)
        spec_default = {"hip_pitch_joint": -0.1, "knee_joint": 0.3, "ankle_pitch_joint": -0.2, "ankle_joint": -0.2}
        expected = next((v for suffix, v in spec_default.items() if joint.endswith("_" + suffix)), 0.0)
        assert cfg.default_joint_pos[joint] == pytest.approx(expected), joint
    assert cfg.action_scale == 0.25
    assert cfg.min_feet_distance == {"g1": 0.18, "h1": 0.25}[cfg.name]
    if cfg.name == "g1":
        assert cfg.base_height_target == 0.728
    column = 0 if cfg.name == "h1" else 1
    # the paper's table, plus our documented additions (cfg/robot/*.yaml): legged_gym's termination penalty,
    # and Extreme Parkour's feet_edge at weight 0 (off: the paper's reward)
    assert cfg.reward_weights == ({k: v[column] for k, v in PAPER_REWARDS.items()}
                                  | {"termination": -200.0, "feet_edge": 0.0})
    assert set(cfg.hip_joints) == {f"{s}_hip_{j}_joint" for s in ("left", "right") for j in ("roll", "yaw")}
    assert set(cfg.arm_joints) == {f"{s}_{j}_joint" for s in ("left", "right") for j in ARM[cfg.name]}
    assert cfg.waist_joints == (["torso_joint"] if cfg.name == "h1" else [])


def test_arrays_are_in_action_order(robot):
    cfg = robot
    knee = cfg.joint_names.index("left_knee_joint")
    assert cfg.default_pos_array()[knee] == pytest.approx(0.3)
    assert cfg.kp_array()[knee] == spec_gains(cfg.name, "left_knee_joint")[0]
    assert cfg.kd_array().shape == (cfg.num_actions,)
    assert cfg.mjcf_path.is_file()


def test_unknown_robot_lists_the_known_ones():
    assert robots.available() == ["g1", "h1"]
    with pytest.raises(KeyError) as err:
        robots.load("g2")
    assert "g2" in str(err.value) and "['g1', 'h1']" in str(err.value)


def test_misspelled_yaml_key_names_key_and_file(tmp_path):
    data = yaml.safe_load(robots.cfg_path("g1").read_text())
    data["stifness"] = data.pop("stiffness")
    path = tmp_path / "g1.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as err:
        robots.load("g1", path)
    assert "stifness" in str(err.value) and str(path) in str(err.value) and "stiffness" in str(err.value)


def test_inconsistent_joint_tables_are_rejected(tmp_path):
    data = yaml.safe_load(robots.cfg_path("h1").read_text())
    del data["damping"]["torso_joint"]
    path = tmp_path / "h1.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match="damping.*torso_joint"):
        robots.load("h1", path)
