"""The evaluation env built from a checkpoint's configuration (vbcom.evaluation.runner.eval_env_cfg): the
paper's protocol whatever the run trained with (no proprioception noise or pushes, the paper's features
and full reward weights, the fixed command), and the checkpoint's own configuration left as it is."""
import pytest

import robots
from envs.config import EnvCfg
from envs.parkour_env import ParkourEnv
from envs.rewards.regularisation_curriculum import RegularisationCurriculumCfg
from robots.configclass import to_dict
from vbcom.evaluation.protocol import EvalCfg
from vbcom.evaluation.runner import eval_env_cfg


def test_evaluation_env_has_no_training_noise_on_the_proprioception():
    # a checkpoint trained with the default proprio noise (qd +- 1.5 rad/s): the evaluation env turns it off,
    # keeps the scales, and evaluates perception noise only

    trained = to_dict(EnvCfg())
    assert trained["observations"]["noise"]["enabled"] is True
    env_cfg = eval_env_cfg({"env": trained}, EvalCfg())
    assert env_cfg.observations.noise.enabled is False
    assert env_cfg.observations.noise.dof_vel == 1.5 and env_cfg.perception.mode == "eval"
    assert trained["observations"]["noise"]["enabled"] is True  # the checkpoint's configuration is left as it is


def test_evaluation_rewards_are_at_the_papers_full_weights_whatever_the_training_scale():
    # a run whose regularisation curriculum was pinned at 0.3: its table's Rewards column must not be weighted
    # by 0.3 (nor by the curriculum's initial 0.05, which a fresh env would start at)

    trained = to_dict(EnvCfg())
    trained["rewards"]["regularisation_curriculum"] = to_dict(RegularisationCurriculumCfg(enabled=True, pin_scale=0.3))
    trained["terrain"].update(num_rows=2, num_cols=4, max_init_level=1)
    env_cfg = eval_env_cfg({"env": trained}, EvalCfg())
    assert env_cfg.rewards.regularisation_curriculum.enabled is False
    assert trained["rewards"]["regularisation_curriculum"]["enabled"] is True

    env = ParkourEnv(env_cfg, robots.load("g1"), num_envs=2, seed=0)
    assert env.reg_curriculum is None and env.reward_computer.regularisation_scale == 1.0
    env.close()


def test_evaluation_physics_threads_replace_the_checkpoints_only_when_given():

    trained = to_dict(EnvCfg())
    trained["sim"]["num_threads"] = 1  # what a training run next to others chose
    assert eval_env_cfg({"env": trained}, EvalCfg()).sim.num_threads == 1
    assert eval_env_cfg({"env": trained}, EvalCfg(physics_threads=2)).sim.num_threads == 2
    assert trained["sim"]["num_threads"] == 1


def test_evaluation_courses_keep_the_papers_features_whatever_the_training_feature_curriculum():
    # a checkpoint trained with narrow, shallow gaps and low hurdles at low levels is evaluated on the paper's
    # features at every level: TL 0 gaps 0.1-0.2 m wide and 1.5-1.8 m deep, TL 1 hurdles 0.2-0.4 m high

    trained = to_dict(EnvCfg())
    trained["terrain"]["gap"]["depth"] = {"low": [0.1, 1.4], "high": [0.2, 1.6]}
    trained["terrain"]["gap"]["width"] = {"low": [0.02, 0.58], "high": [0.05, 0.75]}
    trained["terrain"]["hurdle"]["height"] = {"low": [0.02, 0.18], "high": [0.05, 0.35]}
    trained["terrain"]["num_rows"] = 5
    terrain = eval_env_cfg({"env": trained}, EvalCfg()).terrain
    assert terrain.gap.depth.bounds(0.0) == (1.5, 1.8) and terrain.gap.depth.bounds(1.0) == (1.5, 1.8)
    assert terrain.gap.width.bounds(0.0) == pytest.approx((0.1, 0.2))
    assert terrain.gap.width.bounds(1.0) == pytest.approx((0.6, 0.8))
    assert terrain.hurdle.height.bounds(1.0) == pytest.approx((0.2, 0.4))
    assert terrain.num_rows == 5  # the grid itself stays the checkpoint's
    assert trained["terrain"]["gap"]["depth"]["low"] == [0.1, 1.4]  # the checkpoint's configuration is left as it is


def test_evaluation_runs_without_pushes_at_the_fixed_documented_command():
    # training pushes every 8 s and draws v_c from [0.5, 1.0]; the evaluation env does neither

    trained = to_dict(EnvCfg())
    assert trained["domain_rand"]["push_robots"] is True
    env_cfg = eval_env_cfg({"env": trained}, EvalCfg())
    assert env_cfg.domain_rand.push_robots is False
    assert env_cfg.domain_rand.randomize_friction == EnvCfg().domain_rand.randomize_friction  # DR kept
    env = ParkourEnv(env_cfg, robots.load("g1"), num_envs=3, seed=1)
    assert env.commands.lin_vel.tolist() == pytest.approx([0.75] * 3)
    assert env.domain_rand.maybe_push(env.domain_rand.push_interval_steps) is None
    assert trained["domain_rand"]["push_robots"] is True  # the checkpoint's configuration is left as it is
