"""The single-robot Gymnasium wrapper passes Gymnasium's own environment checker."""
from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from envs.config import EnvCfg
from envs.gym_env import ParkourGymEnv
from envs.terrain.config import TerrainCfg


@pytest.fixture(scope="module")
def gym_env():
    env = ParkourGymEnv(EnvCfg(terrain=TerrainCfg(num_rows=2, num_cols=4, max_init_level=1)), robot="g1")
    yield env
    env.close()


def test_check_env_passes(gym_env):
    check_env(gym_env, skip_render_check=True)


def test_spaces_match_the_actor_groups(gym_env):
    p = 3 + 3 * 20 + 6
    assert gym_env.observation_space.shape == (p + 25 * 15,)  # proprio + heightmap
    assert gym_env.action_space.shape == (20,)
    obs, info = gym_env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == gym_env.observation_space.shape
    assert info["critic"].shape == (p + 3 + 33 * 21,)


def test_same_seed_same_trajectory(gym_env):
    action = np.full(20, 0.2, dtype=np.float32)
    runs = []
    for _ in range(2):
        obs, _ = gym_env.reset(seed=11)
        traj = [obs]
        for _ in range(5):
            obs, rew, terminated, truncated, _ = gym_env.step(action)
            traj.append(obs)
        runs.append(np.stack(traj))
    assert np.array_equal(runs[0], runs[1])


def test_wrong_action_size_is_rejected(gym_env):
    gym_env.reset(seed=0)
    with pytest.raises(ValueError, match="20 values"):
        gym_env.step(np.zeros(3, dtype=np.float32))
