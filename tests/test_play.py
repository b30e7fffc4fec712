"""play.py end to end on the real env with tiny untrained checkpoints; export equality on a real rollout;
bad input. Episodes are cut to a fraction of a second to keep the suite fast."""
import csv
import json

import numpy as np
import pytest
import torch

import play
from tiny_checkpoint import play_args as _args, tiny_checkpoint


def test_smoke_protocol_writes_tables_and_figures_and_is_repeatable(checkpoints, tmp_path):
    res = play.main(_args(checkpoints, tmp_path / "a"))
    a = tmp_path / "a"
    for name in ("table.md", "results.json", "results.csv", "figures/noise_levels.png", "figures/terrains.png",
                 "figures/returns.png"):
        assert (a / name).is_file(), name
    rows = list(csv.DictReader(open(a / "results.csv")))
    # smoke: hurdle x forward x levels {0, 1} x 1 repeat for vbcom and vision (2 each), blind once (no heightmap)
    assert sorted((r["method"], r["level"]) for r in rows) == [
        ("Blind", ""), ("VB-Com", "0.0"), ("VB-Com", "1.0"), ("Vision", "0.0"), ("Vision", "1.0")]
    assert all(r["episodes"] == "2" for r in rows)
    assert all(float(r["action_rate"]) >= 0.0 for r in rows)  # smoothness column (recorder test below)
    table = (a / "table.md").read_text()
    assert "| 100% noise | VB-Com |" in table and "| Goals Completed(%) |" in table
    # how VB-Com used its policies: the CSV's per-setting values (one terrain, noise type and repeat per
    # level here) are the switching table's rows; single policies have none
    assert "## VB-Com switching" in table and "| To Blind by G_th(%) |" in table
    assert ("| Switches at Features(%) | Steps at Features(%) | Fall Hazard after Switch(x) | after Switch to Vision(x) "
            "| after Switch to Blind(x) | G_v - G_b after Vision Steps | after Blind Steps |") in table
    for r in rows:
        share = float(r["vision_steps"])
        assert (0.0 <= share <= 100.0) if r["method"] == "VB-Com" else np.isnan(share)
        at_features = float(r["steps_at_features"])  # recorded with VB-Com's trace only
        assert (0.0 <= at_features <= 100.0) if r["method"] == "VB-Com" else np.isnan(at_features)
        if r["method"] == "VB-Com":
            level = "0% noise" if r["level"] == "0.0" else "100% noise"
            assert f"| {level} | VB-Com | {share:.2f} ± 0.00 | {float(r['switches_per_episode']):.2f} ± 0.00 |" in table
    play.main(_args(checkpoints, tmp_path / "b"))
    first = json.loads((a / "results.json").read_text())["settings"]
    second = json.loads((tmp_path / "b" / "results.json").read_text())["settings"]
    assert first == second  # same seed, same numbers
    assert len(res["results"]) == 5


def test_alpha_ablation_rows(checkpoints, tmp_path):
    play.main(_args(checkpoints, tmp_path / "one", "--ablation", "alpha", "--levels", "1.0"))
    table = (tmp_path / "one" / "table.md").read_text()
    for label in ("alpha = 2.0", "alpha = 0.5", "alpha = 0.1", "w/o G_th"):
        assert f"| {label} |" in table
    assert (tmp_path / "one" / "figures" / "ablation_alpha.png").is_file()
    assert "### Per noise level" not in table  # one level: the pooled row says it all
    # two levels: each variant's goals per level, which the CSV's one-setting rows (one terrain, noise type
    # and repeat per level here) give independently of the pooling
    play.main(_args(checkpoints, tmp_path / "two", "--ablation", "alpha", "--levels", "0,1"))
    table = (tmp_path / "two" / "table.md").read_text()
    per_level = table.split("### Per noise level (noise type: forward; pooled over terrains)")[1]
    per_level = per_level.split("## VB-Com switching")[0]  # not the switching table's rows below it
    rows = list(csv.DictReader(open(tmp_path / "two" / "results.csv")))
    assert sorted({r["method"] for r in rows}) == sorted(["alpha = 2.0", "alpha = 0.5", "alpha = 0.1", "w/o G_th"])
    for r in rows:
        level = "0% noise" if r["level"] == "0.0" else "100% noise"
        assert f"| {level} | {r['method']} | {float(r['goals_completed']):.2f} ± 0.00 |" in per_level


def test_exported_composite_matches_on_a_real_rollout(checkpoints, tmp_path):
    import robots
    from envs.parkour_env import ParkourEnv
    from vbcom.checkpoint import load_policy
    from vbcom.evaluation.protocol import EvalCfg
    from vbcom.evaluation.runner import eval_env_cfg
    from vbcom.export import export_vbcom, load_exported
    from vbcom.vbcom_policy import VBComPolicy

    vision, blind = load_policy(checkpoints["vision"]), load_policy(checkpoints["blind"])
    policy = VBComPolicy.from_loaded(vision, blind, num_envs=2, period=5, alpha=0.01)
    scripted = load_exported(export_vbcom(policy, tmp_path / "vbcom.pt"))
    env = ParkourEnv(eval_env_cfg(vision.cfg, EvalCfg(max_episode_s=1.0)), robots.load("g1"), num_envs=2, seed=3)
    env.perception.set_noise("forward", 0.7)
    env.set_eval_mode(1.0, "hurdle")
    obs = env.get_observations()
    chosen = []
    with torch.no_grad():
        for _ in range(200):
            args = (obs["proprio"], obs["proprio_history"], obs["heightmap"])
            a_py, a_ts = policy(*args), scripted(*args)
            assert torch.allclose(a_py, a_ts, atol=1e-5)
            assert torch.equal(policy.diagnostics()["use_vision"], scripted.diagnostics()["use_vision"])
            chosen.append(policy.diagnostics()["use_vision"].clone())
            obs, _, dones, _ = env.step(a_py)
            ids = dones.nonzero(as_tuple=False).flatten()
            if ids.numel():
                policy.reset(ids)
                scripted.reset(ids)
    chosen = torch.stack(chosen)
    assert chosen.any() and not chosen.all()  # both policies acted during the rollout


@pytest.mark.parametrize("flag, value, message", [
    ("--methods", "vbcom,telepathy", "unknown method 'telepathy'; valid methods: \\['vbcom', 'vision', 'blind', 'noisy', 'alternating'\\]"),
    ("--noise", "fog", "unknown noise type 'fog'; valid noise types: \\['floating', 'forward', 'gaussian', 'lateral', 'zero'\\]"),
    ("--levels", "0,1.5", "noise level 1.5 is outside \\[0, 1\\]"),
    ("--terrains", "stairs", "unknown terrain 'stairs'; valid terrains"),
])
def test_bad_protocol_input_lists_valid_choices(tmp_path, flag, value, message):
    with pytest.raises(ValueError, match=message):
        play.main(["--vision", "x.pt", "--blind", "y.pt", "--cfg", "cfg/eval/smoke.yaml", "--out", str(tmp_path),
                   flag, value])


def test_vision_checkpoint_as_blind_is_refused(checkpoints, tmp_path):
    with pytest.raises(ValueError, match="blind checkpoint: expected policy_type in \\['blind'\\], found 'vision'"):
        play.main(["--vision", str(checkpoints["vision"]), "--blind", str(checkpoints["vision"]),
                   "--cfg", "cfg/eval/smoke.yaml", "--out", str(tmp_path), "--no-progress", "--methods", "vbcom"])


def test_checkpoints_of_different_robots_are_refused(checkpoints, tmp_path):
    h1_blind = tiny_checkpoint("h1", "blind", tmp_path / "h1_blind.pt", 2)
    with pytest.raises(ValueError, match="different robots.*g1.*h1"):
        play.main(["--vision", str(checkpoints["vision"]), "--blind", str(h1_blind), "--cfg", "cfg/eval/smoke.yaml",
                   "--out", str(tmp_path), "--no-progress"])


def test_noisy_method_without_its_checkpoint_says_what_is_missing(checkpoints, tmp_path):
    with pytest.raises(ValueError, match="needs checkpoint\\(s\\) for \\['noisy'\\]"):
        play.main(_args(checkpoints, tmp_path, "--methods", "noisy"))


def test_period_ablation_uses_each_variant_checkpoint_period(checkpoints, tmp_path):
    from vbcom.vbcom_policy import VBComPolicy

    v5 = _tiny_checkpoint_with(tmp_path, "vision", 5)
    b5 = _tiny_checkpoint_with(tmp_path, "blind", 5)
    assert VBComPolicy.from_checkpoints(v5, b5).rule.period == 5
    assert VBComPolicy.from_checkpoints(checkpoints["vision"], checkpoints["blind"]).rule.period == 50
    play.main(_args(checkpoints, tmp_path, "--ablation", "period", "--levels", "1.0",
                    "--variant", f"RE(5)={v5},{b5}",
                    "--variant", f"RE(50)={checkpoints['vision']},{checkpoints['blind']}"))
    table = (tmp_path / "table.md").read_text()
    assert "| RE(5) |" in table and "| RE(50) |" in table and "Reach Steps" in table


def _tiny_checkpoint_with(tmp_path, kind, period):
    return tiny_checkpoint("g1", kind, tmp_path / f"{kind}_T{period}.pt", period,
                            extra=[f"train.estimators.switch_period={period}"])


def test_calibrate_guard_reports_joint_speed_percentiles(checkpoints, tmp_path):
    res = play.main(_args(checkpoints, tmp_path, "--calibrate-guard"))["guard"]
    assert 0.0 <= res["p50"] <= res["max_joint_speed_p99"] <= res["max"]
    assert res["steps"] > 0 and (tmp_path / "guard.json").is_file()


def test_late_obstacle_is_dropped_ahead_of_every_running_robot_once(checkpoints):
    import robots
    from envs.parkour_env import ParkourEnv
    from vbcom.checkpoint import load_policy
    from vbcom.evaluation.methods import MethodSpec, build_method
    from vbcom.evaluation.protocol import EvalCfg
    from vbcom.evaluation.runner import eval_env_cfg, run_setting

    vision = load_policy(checkpoints["vision"])
    cfg = EvalCfg(max_episode_s=0.4, late_obstacle_step=5, late_obstacle_distance=0.8,
                  late_obstacle_size=[0.2, 0.5, 1.5])
    env = ParkourEnv(eval_env_cfg(vision.cfg, cfg), robots.load("g1"), num_envs=2, seed=0)
    calls = []
    real_drop = env.drop_obstacle

    def spy(ids, distance, size):
        calls.append((int(env.episode_length_buf.max()), ids.tolist(), distance, size))
        real_drop(ids, distance, size)
        assert bool(env.obstacles.active[ids].all())

    env.drop_obstacle = spy
    rec = run_setting(env, build_method(MethodSpec("vision"), {"vision": vision}, 2), cfg, "flat", "gaussian", 0.0, 0)
    assert len(calls) == 1
    steps_so_far, ids, distance, size = calls[0]
    assert steps_so_far == 5 and distance == 0.8 and size == [0.2, 0.5, 1.5]
    assert ids == [i for i in range(2) if rec.arrays()["active"][5, i]]  # the robots still in their episode


def test_export_records_batch_and_input_sizes(checkpoints, tmp_path):
    """--export-batch 3: the file runs 3 robots at once and records the sizes a deployer needs."""
    from vbcom.export import exported_meta, load_exported

    path = tmp_path / "vbcom.pt"
    play.main(_args(checkpoints, tmp_path / "out", "--methods", "vision", "--levels", "0", "--export", str(path),
                    "--export-batch", "3"))
    p = 3 + 3 * 20 + 6  # commands, q, qd, ang vel, gravity, last action of G1's 20 joints
    meta = exported_meta(path)
    assert {k: meta[k] for k in ("batch_size", "proprio", "proprio_history", "heightmap", "num_actions", "robot")} == \
        {"batch_size": 3, "proprio": p, "proprio_history": 10 * p, "heightmap": 25 * 15, "num_actions": 20, "robot": "g1"}
    scripted = load_exported(path)
    with torch.no_grad():
        action = scripted(torch.zeros(3, p), torch.zeros(3, 10 * p), torch.zeros(3, 25 * 15))
    assert action.shape == (3, 20)


def test_video_of_a_few_robots_labelled_with_the_acting_policy(checkpoints, tmp_path):
    from envs.render import render_unavailable_reason

    reason = render_unavailable_reason()
    if reason:
        pytest.skip(f"rendering unavailable here: {reason}")
    import imageio.v2 as imageio

    res = play.main(_args(checkpoints, tmp_path / "out", "--methods", "vbcom", "--levels", "1.0",
                          "--video", str(tmp_path / "v.gif"), "--video-robots", "2"))
    frames = imageio.mimread(res["paths"]["video"])
    # 0.4 s episodes at 50 Hz: at most 20 steps; two 320 x 240 robots side by side
    assert 1 <= len(frames) <= 20 and frames[0].shape[:2] == (240, 640)
    # the label band is the acting policy's colour (vision blue, blind orange; GIF quantisation: +-30)
    band = np.asarray(frames[0])[:16, :320, :3].reshape(-1, 3).astype(int)
    near = [np.abs(band - colour).max(axis=1) < 30 for colour in ((40, 110, 220), (230, 120, 30))]
    assert max(m.mean() for m in near) > 0.5


def test_video_needs_a_video_file_name(checkpoints, tmp_path):
    with pytest.raises(ValueError, match="--video .*x.avi: give a .mp4 or .gif file name"):
        play.main(_args(checkpoints, tmp_path / "out", "--video", str(tmp_path / "x.avi")))


def test_a_pair_on_different_reward_scales_is_noted_once_in_the_header(tmp_path, capsys):
    # the vision run's penalties weighted x0.3, the blind run's x0.2: their return estimates are not comparable
    ck = {kind: tiny_checkpoint("g1", kind, tmp_path / f"{kind}.pt", seed,
                                 extra=["env.rewards.regularisation_curriculum.enabled=true",
                                        f"env.rewards.regularisation_curriculum.pin_scale={pin}"])
          for seed, (kind, pin) in enumerate((("vision", 0.3), ("blind", 0.2)))}
    import warnings
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        play.main(_args(ck, tmp_path / "out", "--methods", "vbcom"))
        left = list(warnings.filters)
    printed = capsys.readouterr().out
    note = next(line[len("note: "):] for line in printed.splitlines() if line.startswith("note: the return"))
    # the silencing ends with the call: no filter left behind that would hide the warning from a notebook
    assert not [f for f in left if f[0] == "ignore" and f[1] is not None and f[1].match(note)]
    assert printed.count("note: the return estimators are on different reward scales") == 1
    assert "x0.3, the blind one x0.2" in printed
    assert not [w for w in caught if "reward scales" in str(w.message)]  # said once, not per batch


def test_a_checkpoint_trained_on_another_robot_setting_is_noted_by_name(tmp_path, capsys):
    # vision trained with a doubled action scale (dynamics) and a feet_edge weight (reward only): the
    # evaluation builds today's robot, so the header names the dynamics key and leaves reward weights out
    ck = {"vision": tiny_checkpoint("g1", "vision", tmp_path / "vision.pt", 0,
                                     extra=["robot.action_scale=0.5", "robot.reward_weights.feet_edge=-1.0"]),
          "blind": tiny_checkpoint("g1", "blind", tmp_path / "blind.pt", 1)}
    play.main(_args(ck, tmp_path / "out", "--methods", "vbcom"))
    notes = [line for line in capsys.readouterr().out.splitlines() if "robot differs" in line]
    assert notes == ["note: the vision checkpoint's robot differs from today's cfg/robot/g1.yaml in action_scale; "
                     "the evaluation uses today's file"]
