"""The evaluation's batching on the real env with tiny untrained checkpoints: each robot on its own terrain
type, one result per terrain and repeat from its own robots, the per-setting layout, the recorder's and the
pooling's arithmetic, and the --hold option reaching the switching rule."""
import numpy as np
import pytest
import torch

import play
from tiny_checkpoint import play_args as _args, spy_on_runs


def _eval_env(checkpoints, cfg, num_envs):
    import robots
    from envs.parkour_env import ParkourEnv
    from vbcom.checkpoint import load_policy
    from vbcom.evaluation.runner import eval_env_cfg

    vision = load_policy(checkpoints["vision"])
    return vision, ParkourEnv(eval_env_cfg(vision.cfg, cfg), robots.load("g1"), num_envs=num_envs, seed=0)


def test_set_eval_mode_with_one_type_per_robot_puts_each_on_its_own_type(checkpoints):
    from vbcom.evaluation.protocol import EvalCfg

    _, env = _eval_env(checkpoints, EvalCfg(max_episode_s=0.4), 6)
    wanted = ["gap", "gap", "hurdle", "obstacle", "obstacle", "flat"]
    env.set_eval_mode(level=1.0, terrain_type=wanted)
    rows, cols = env.eval_tiles
    assert [env.terrain.col_types[c] for c in cols.tolist()] == wanted
    assert set(rows.tolist()) == {int(np.argmin(np.abs(env.terrain.levels - 1.0)))}
    with pytest.raises(ValueError, match="5 types for 6 robots"):
        env.set_eval_mode(terrain_type=wanted[:5])
    with pytest.raises(ValueError, match="'stairs' has no column"):
        env.set_eval_mode(terrain_type=wanted[:5] + ["stairs"])


def test_batched_protocol_gives_one_result_per_terrain_and_repeat_from_its_own_robots(checkpoints, monkeypatch):
    """terrains x repeats of one (method, noise, level) in one batch: every robot's episode lands in exactly
    one result, the block of (terrain, repeat) ran on that terrain, and the split equals the whole record."""
    from vbcom.evaluation import runner
    from vbcom.evaluation.methods import MethodSpec
    from vbcom.evaluation.protocol import EvalCfg

    cfg = EvalCfg(methods=["vision", "blind"], noises=["forward"], levels=[0.0, 1.0], terrains=["gap", "hurdle"],
                  repeats=2, episodes=3, max_episode_s=0.3)
    assert runner.batch_size(cfg) == 12
    vision, env = _eval_env(checkpoints, cfg, runner.batch_size(cfg))
    from vbcom.checkpoint import load_policy

    shared = {"vision": vision, "blind": load_policy(checkpoints["blind"])}
    records = []

    def on_run(env_, cfg_, terrain, noise, level, seed, rec):
        records.append((terrain, noise, level, seed, rec.arrays()))
        rows, cols = env_.eval_tiles
        assert [env_.terrain.col_types[c] for c in cols.tolist()] == terrain  # every robot on its own type

    spy_on_runs(monkeypatch, on_run)
    results = runner.evaluate(cfg, [MethodSpec("vision"), MethodSpec("blind")], shared, lambda: env, progress=False)
    # vision: 2 levels x (2 terrains x 2 repeats); blind (no heightmap): once, noise 'none'
    assert len(records) == 3 and all(seed == 0 for *_, seed, _ in records)
    assert records[0][0] == ["gap"] * 6 + ["hurdle"] * 6
    assert len(results) == 3 * 4
    keys = [(r.kind, r.terrain, r.noise, r.level, r.repeat) for r in results]
    assert len(set(keys)) == len(keys)
    assert {(r.terrain, r.repeat) for r in results} == {("gap", 0), ("gap", 1), ("hurdle", 0), ("hurdle", 1)}
    for (terrain, noise, level, _, whole), block in zip(records, (results[0:4], results[4:8], results[8:12])):
        for g, r in enumerate(block):
            assert r.arrays["reward"].shape[1] == 3 and r.arrays["failed"].shape == (3,)
            np.testing.assert_array_equal(r.arrays["reward"], whole["reward"][:, 3 * g:3 * g + 3])
            np.testing.assert_array_equal(r.arrays["failed"], whole["failed"][3 * g:3 * g + 3])
            assert terrain[3 * g] == r.terrain
    # the env must be built for the layout: a wrong size is one clear error, not a silent mismatch
    with pytest.raises(ValueError, match="the protocol's batch 12"):
        runner.evaluate(cfg, [MethodSpec("vision")], shared, lambda: _eval_env(checkpoints, cfg, 3)[1], progress=False)


def test_per_setting_layout_runs_one_batch_of_episodes_per_setting(checkpoints, monkeypatch):
    from vbcom.evaluation import runner
    from vbcom.evaluation.methods import MethodSpec
    from vbcom.evaluation.protocol import EvalCfg

    assert runner.batch_size(EvalCfg(batch="setting", episodes=10, repeats=3)) == 10
    assert runner.batch_size(EvalCfg(episodes=10, repeats=3)) == 90  # gap, hurdle, obstacle x 3 repeats x 10
    with pytest.raises(ValueError, match="unknown batch layout 'all'; valid batch layouts: "
                                         r"\['terrains_repeats', 'setting'\]"):
        EvalCfg(batch="all")
    cfg = EvalCfg(batch="setting", methods=["vision"], noises=["forward"], levels=[1.0], terrains=["gap", "hurdle"],
                  repeats=2, episodes=2, max_episode_s=0.3)
    vision, env = _eval_env(checkpoints, cfg, 2)
    seeds = []
    spy_on_runs(monkeypatch, lambda env_, cfg_, terrain, noise, level, seed, rec: seeds.append((terrain, seed)))
    results = runner.evaluate(cfg, [MethodSpec("vision")], {"vision": vision}, lambda: env, progress=False)
    assert seeds == [("gap", 0), ("gap", 1), ("hurdle", 0), ("hurdle", 1)]  # repeat r: seed * 1000 + r
    assert [(r.terrain, r.repeat, r.arrays["reward"].shape[1]) for r in results] == [
        ("gap", 0, 2), ("gap", 1, 2), ("hurdle", 0, 2), ("hurdle", 1, 2)]


def test_recorder_action_rate_is_the_mean_squared_action_change_over_each_episode():
    from vbcom.evaluation.recorder import ACTION_RATE_KEY, SettingRecorder
    rec = SettingRecorder(2)
    zeros, no = torch.zeros(2), torch.zeros(2, dtype=torch.bool)
    # robot 0: actions (0, 0), (1, 0), (1, 2), (1, 2): changes 1, 4, 0 -> 5 / 3. Robot 1: (0, 0), (3, 0), then
    # done on step 2; its later (auto-reset) steps do not count -> 9 / 1
    actions = [[[0, 0], [0, 0]], [[1, 0], [3, 0]], [[1, 2], [5, 5]], [[1, 2], [9, 9]]]
    for t, a in enumerate(actions):
        done = torch.tensor([False, t == 1])
        rec.step(zeros, zeros, no, zeros, done, no, actions=torch.tensor(a, dtype=torch.float32))
    np.testing.assert_allclose(rec.mean_action_rate(), [5 / 3, 9.0])
    assert rec.arrays()[ACTION_RATE_KEY].shape == (2,)
    assert SettingRecorder(2).mean_action_rate() is None


def _vbcom_rule(checkpoints, *extra):
    """The switching rule of the VB-Com method that play.py builds from its arguments `extra`."""
    from vbcom.checkpoint import load_policy
    from vbcom.evaluation.methods import build_method
    from vbcom.evaluation.protocol import load_eval_cfg

    shared = {k: load_policy(checkpoints[k]) for k in ("vision", "blind")}
    args = play.build_parser().parse_args(_args(checkpoints, "unused", *extra))
    spec = next(s for s in play.method_specs(load_eval_cfg("cfg/eval/smoke.yaml"), args) if s.kind == "vbcom")
    return build_method(spec, shared, 2).policy.rule


def test_hold_option_reaches_the_switching_rule(checkpoints):
    assert _vbcom_rule(checkpoints).hold_vision is True
    assert _vbcom_rule(checkpoints, "--hold", "blind").hold_vision is False


def test_confirm_option_reaches_the_switching_rule(checkpoints):
    assert _vbcom_rule(checkpoints).confirm == 1  # the paper's rule unless asked
    assert _vbcom_rule(checkpoints, "--confirm", "3").confirm == 3


def test_return_margin_option_reaches_the_switching_rule(checkpoints):
    assert _vbcom_rule(checkpoints).return_margin == 0.0  # the paper's rule unless asked
    assert _vbcom_rule(checkpoints, "--return-margin", "0.25").return_margin == 0.25


def test_threshold_options_reach_the_switching_rule(checkpoints):
    assert _vbcom_rule(checkpoints).use_threshold and _vbcom_rule(checkpoints).alpha == 0.5  # the paper's
    assert _vbcom_rule(checkpoints, "--alpha", "0.3").alpha == 0.3
    assert not _vbcom_rule(checkpoints, "--no-threshold").use_threshold


def test_backoff_option_reaches_the_switching_rule(checkpoints):
    assert _vbcom_rule(checkpoints).backoff == 1.0  # the paper's rule unless asked
    assert _vbcom_rule(checkpoints, "--backoff", "2").backoff == 2.0


def test_period_option_overrides_the_checkpoints_T(tmp_path):
    from tiny_checkpoint import tiny_checkpoint

    trained_t = ["train.estimators.switch_period=13"]  # not the default 50, so the default is read from the file
    pair = {kind: tiny_checkpoint("g1", kind, tmp_path / f"{kind}.pt", seed, trained_t)
            for seed, kind in enumerate(("vision", "blind"))}
    assert _vbcom_rule(pair).period == 13
    assert _vbcom_rule(pair, "--period", "20").period == 20


def test_pooling_settings_of_different_lengths_pads_inactive_steps_and_holds_the_goal_counts():
    from vbcom.evaluation.recorder import pool

    def rec(steps, goals):
        return {"reward": np.ones((steps, 1)), "goals": np.array(goals, dtype=float).reshape(steps, 1),
                "collision": np.ones((steps, 1), bool), "speed": np.ones((steps, 1)),
                "active": np.ones((steps, 1), bool), "failed": np.array([steps == 1])}

    out = pool([rec(3, [0, 1, 2]), rec(1, [1])])
    assert out["goals"].tolist() == [[0, 1], [1, 1], [2, 1]]  # the short episode's count stays at 1
    assert out["active"].tolist() == [[True, True], [True, False], [True, False]]
    assert out["reward"][:, 1].tolist() == [1, 0, 0] and not out["collision"][1:, 1].any()
    assert out["failed"].tolist() == [False, True]


@pytest.mark.parametrize("batch", ["terrains_repeats", "setting"])
def test_the_clean_setting_runs_once_for_every_noise_type_and_equals_its_own_run(checkpoints, batch, monkeypatch):
    """At 0 % every noise leaves the map as it is: one run stands for the 0 % rows of all noise types, in the
    protocol's order, and equals what each noise type's own 0 % run gives."""
    from vbcom.checkpoint import load_policy
    from vbcom.evaluation import runner
    from vbcom.evaluation.methods import MethodSpec
    from vbcom.evaluation.protocol import EvalCfg

    def evaluate(noises, levels):
        cfg = EvalCfg(batch=batch, methods=["vbcom"], noises=noises, levels=levels, terrains=["gap"], repeats=1,
                      episodes=2, max_episode_s=0.3)
        vision, env = _eval_env(checkpoints, cfg, runner.batch_size(cfg))
        shared = {"vision": vision, "blind": load_policy(checkpoints["blind"])}
        del calls[:]
        return runner.evaluate(cfg, [MethodSpec("vbcom")], shared, lambda: env, progress=False), list(calls)

    calls = []
    spy_on_runs(monkeypatch, lambda env_, cfg_, terrain, noise, level, seed, rec: calls.append((noise, level)))

    results, calls = evaluate(["gaussian", "floating", "zero"], [0.0, 1.0])
    assert calls == [("gaussian", 0.0), ("gaussian", 1.0), ("floating", 1.0), ("zero", 1.0)]  # 4 runs, not 6
    assert [(r.noise, r.level) for r in results] == [("gaussian", 0.0), ("gaussian", 1.0), ("floating", 0.0),
                                                     ("floating", 1.0), ("zero", 0.0), ("zero", 1.0)]
    for noise in ("floating", "zero"):
        (alone,), own_calls = evaluate([noise], [0.0])
        assert own_calls == [(noise, 0.0)]  # really run under that noise type's name
        shared_row = next(r for r in results if (r.noise, r.level) == (noise, 0.0))
        for key, value in alone.arrays.items():
            np.testing.assert_array_equal(shared_row.arrays[key], value, err_msg=f"{noise}: {key}")
