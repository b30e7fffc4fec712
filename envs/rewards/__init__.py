"""Reward terms of the paper's table (registry `REWARDS`), their inputs and their weighted sum."""
from envs.rewards.air_time import FeetAirTime, feet_in_contact
from envs.rewards.compute import RewardComputer, compute_rewards
from envs.rewards.inputs import RewardInputs
from envs.rewards.params import RewardParamsCfg, soft_joint_pos_limits, soft_limits
from envs.rewards.terms import REWARDS, reward

__all__ = ["REWARDS", "FeetAirTime", "RewardComputer", "RewardInputs", "RewardParamsCfg", "compute_rewards",
           "feet_in_contact", "reward", "soft_joint_pos_limits", "soft_limits"]
