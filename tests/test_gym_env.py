"""The single-robot Gymnasium wrapper passes Gymnasium's own environment checker, follows the gymnasium
1.x episode convention (terminal observation returned, the caller resets), is registered, renders."""
from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from envs.commands import CommandsCfg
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


def _short_cfg(episode_s: float = 0.1) -> EnvCfg:
    # episode_time_slack 0: a fixed episode length (not stretched to the course at the command)
    return EnvCfg(episode_length_s=episode_s, commands=CommandsCfg(episode_time_slack=0.0),
                  terrain=TerrainCfg(num_rows=2, num_cols=4, max_init_level=1))


def test_time_out_returns_the_terminal_observation_and_the_caller_resets():
    """0.1 s episodes at 50 Hz: the 5th step is truncated. The observation returned with it is the state
    the episode ended in (the batched env's auto-reset would have returned step 0 of the next episode,
    making value bootstrapping at time-outs wrong): the env's step counter still reads 5, the history
    holds the episode's frames, and stepping on without reset() is refused."""
    env = ParkourGymEnv(_short_cfg(), robot="g1")
    try:
        first, _ = env.reset(seed=5)
        steps, truncated, terminated = 0, False, False
        while not (truncated or terminated):
            obs, _, terminated, truncated, _ = env.step(np.zeros(20, dtype=np.float32))
            steps += 1
        assert (steps, truncated, terminated) == (5, True, False)
        assert int(env.env.episode_length_buf[0]) == 5  # not reset inside step
        np.testing.assert_array_equal(obs, env._actor_obs(env.env.get_observations()))
        p = 3 + 3 * 20 + 6
        history = env.env.get_observations()["proprio_history"][0].reshape(10, p)
        assert not np.allclose(history[0].numpy(), history[-1].numpy())  # a history, not one frame repeated
        with pytest.raises(RuntimeError, match="call reset"):
            env.step(np.zeros(20, dtype=np.float32))
        again, _ = env.reset()
        assert int(env.env.episode_length_buf[0]) == 0 and not np.array_equal(again, obs)
    finally:
        env.close()


def test_registered_ids_make_the_wrapper():
    import envs  # noqa: F401  (registers the ids)

    env = gymnasium.make("VBCom/G1Parkour-v0", cfg=_short_cfg(1.0))
    try:
        assert isinstance(env.unwrapped, ParkourGymEnv) and env.unwrapped.robot_cfg.name == "g1"
        obs, _ = env.reset(seed=0)
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample() * 0)
        assert obs.shape == env.observation_space.shape and isinstance(reward, float)
    finally:
        env.close()
    assert gymnasium.spec("VBCom/H1Parkour-v0").kwargs == {"robot": "h1"}


def test_rgb_array_render_and_check_env_with_rendering():
    from envs.render import RenderUnavailable

    env = ParkourGymEnv(_short_cfg(1.0), robot="g1", render_mode="rgb_array", render_width=96, render_height=64)
    try:
        env.reset(seed=0)
        try:
            frame = env.render()
        except RenderUnavailable as err:
            pytest.skip(f"rendering unavailable here: {err}")
        assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8 and frame.std() > 5.0
        check_env(env)  # including gymnasium's render checks
    finally:
        env.close()


def test_unknown_render_mode_is_refused():
    with pytest.raises(ValueError, match="unknown render_mode 'human'; valid: None, \\['rgb_array'\\]"):
        ParkourGymEnv(_short_cfg(1.0), render_mode="human")
