"""Return-estimator accuracy: the realised targets against a naive re-implementation of their definition,
the masks, the statistics, and play.py --return-accuracy end to end on tiny untrained checkpoints."""
import json
import math

import pytest
import torch

import play
from vbcom.evaluation import return_accuracy as ra
from tiny_checkpoint import play_args as _args


def test_discounted_returns_cut_after_a_done():
    rewards = torch.tensor([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0]])
    dones = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
    g = ra.discounted_returns(rewards, dones, 0.5)
    # robot 0: step 1 ends its episode, so step 0 sees 1 + 0.5 * 2 and step 2 starts afresh
    assert g[:, 0].tolist() == [2.0, 2.0, 3.0]
    assert g[:, 1].tolist() == [1.75, 1.5, 1.0]
    with pytest.raises(ValueError, match="time-major"):
        ra.discounted_returns(rewards, dones[:2], 0.5)


def test_tail_steps_is_where_the_discount_falls_below_the_bound():
    k = next(k for k in range(1, 10_000) if 0.99 ** k <= 0.05)
    assert ra.tail_steps(0.99, 0.05) == k == 299
    with pytest.raises(ValueError, match="0 < gamma < 1"):
        ra.tail_steps(1.0, 0.05)


def test_valid_steps_drop_the_tail_before_a_cut_end_and_later_episodes():
    first = torch.zeros(10, 2, dtype=torch.bool)
    first[:8, 0] = True  # robot 0: first episode steps 0..7, ended by a time-out at 7
    first[:4, 1] = True  # robot 1: steps 0..3, ended by a failure at 3 (its return is complete)
    cut = torch.zeros(10, 2, dtype=torch.bool)
    cut[7, 0] = True
    cut[9, 1] = True  # a later episode's time-out: outside the first episode, ignored
    valid = ra.valid_steps(first, cut, tail=3)
    assert valid[:, 0].nonzero().flatten().tolist() == [0, 1, 2, 3, 4]
    assert valid[:, 1].nonzero().flatten().tolist() == [0, 1, 2, 3]


def test_accuracy_stats_of_a_linear_estimator():
    g = torch.linspace(-2.0, 4.0, 50).reshape(10, 5)
    e = 0.5 * g + 1.0
    mask = torch.ones_like(g, dtype=torch.bool)
    mask[0] = False
    s = ra.accuracy_stats(e, g, mask)
    kept = g[1:]
    assert s["steps"] == 45
    assert s["slope"] == pytest.approx(0.5) and s["correlation"] == pytest.approx(1.0)
    assert s["realised"] == pytest.approx(float(kept.mean()))
    assert s["bias"] == pytest.approx(float((0.5 * kept + 1.0 - kept).mean()))
    assert math.isnan(ra.accuracy_stats(e, g, torch.zeros_like(mask))["bias"])


def _naive_targets(rewards, dones, gamma, horizon, lam, target):
    """The definitions, term by term. td_lambda: G_n to the episode's end, then the lambda-weighted mean of
    G_t..G_{t+T} within the episode and the rollout; mc: sum_{k<=T} gamma^k r_{t+k} within the episode."""
    length, n = rewards.shape
    out = torch.zeros(length, n, dtype=torch.float64)
    if target == "mc":
        for j in range(n):
            for t in range(length):
                for k in range(min(horizon + 1, length - t)):
                    out[t, j] += gamma ** k * float(rewards[t + k, j])
                    if dones[t + k, j]:
                        break
        return out
    for j in range(n):
        g = [0.0] * length
        for t in range(length):
            total, k = 0.0, 0
            while t + k < length:
                total += gamma ** k * float(rewards[t + k, j])
                if dones[t + k, j]:
                    break
                k += 1
            g[t] = total
        for t in range(length):
            num = den = 0.0
            for k in range(horizon + 1):
                if t + k >= length:
                    break
                num += lam ** k * g[t + k]
                den += lam ** k
                if dones[t + k, j]:
                    break
            out[t, j] = num / den
    return out


@pytest.mark.parametrize("target", ["td_lambda", "mc"])
def test_measure_matches_the_definition_on_a_replayed_rollout(checkpoints, tmp_path, target):  # noqa: F811
    """The realised target follows the checkpoint's own estimator target (the paper's or the MC ablation's)."""
    from tiny_checkpoint import tiny_checkpoint
    from vbcom.checkpoint import load_policy
    from vbcom.evaluation.methods import MethodSpec, build_method
    from vbcom.evaluation.protocol import EvalCfg
    from vbcom.evaluation.runner import reseed, terrain_batches

    path = checkpoints["blind"] if target == "td_lambda" else tiny_checkpoint(
        "g1", "blind", tmp_path / "mc.pt", 1, extra=["train.estimators.return_target=mc"])
    blind = load_policy(path)
    cfg = EvalCfg(methods=["blind"], terrains=["hurdle", "obstacle"], repeats=1, episodes=2, max_episode_s=0.4,
                  physics_threads=1)
    env_cfg = ra.env_cfg_at_training_weight(blind, cfg)
    rc = env_cfg.rewards.regularisation_curriculum
    assert rc.enabled and rc.pin_scale == pytest.approx(blind.regularisation_scale)  # the estimator's units
    res = ra.measure(blind, "blind", cfg, tail_discount=0.9)
    assert res["return_target"] == target
    tail = ra.tail_steps(0.99, 0.9)
    # replay the same batch and compute the realised targets from the definition
    env = ra.training_reward_env(blind, cfg, 4)
    method = build_method(MethodSpec("blind"), {"blind": blind}, env.num_envs)
    terrain, seed = terrain_batches(cfg)[0]
    env.perception.set_noise("gaussian", 0.0)
    reseed(env, seed)
    env.set_eval_mode(level=cfg.terrain_level, terrain_type=terrain)
    obs, rewards, dones, ests, ends = env.get_observations(), [], [], [], []
    with torch.no_grad():
        for t in range(env.max_episode_length + 1):
            ests.append(blind.return_estimator(obs["proprio_history"]).reshape(-1))
            obs, r, d, extras = env.step(method.act(obs))
            rewards.append(r)
            dones.append(d.bool())
            ends.append(extras["time_outs"].bool() & d.bool())
            if torch.stack(dones).any(dim=0).all():
                break
    rewards, dones, ends, ests = torch.stack(rewards), torch.stack(dones), torch.stack(ends), torch.stack(ests)
    realised = _naive_targets(rewards, dones, 0.99, 50, 0.95, target)
    # pooled over the kept steps of both robots of a terrain
    for kind in ("hurdle", "obstacle"):
        cols = [j for j, k in enumerate(terrain) if k == kind]
        est_vals, tgt_vals = [], []
        for j in cols:
            end = int(dones[:, j].nonzero()[0])
            last = end - tail if ends[end, j] else end
            est_vals += ests[: last + 1, j].tolist()
            tgt_vals += realised[: last + 1, j].tolist()
        assert res[kind]["steps"] == len(tgt_vals)
        assert res[kind]["realised"] == pytest.approx(sum(tgt_vals) / len(tgt_vals), rel=1e-5, abs=1e-6)
        assert res[kind]["estimate"] == pytest.approx(sum(est_vals) / len(est_vals), rel=1e-5, abs=1e-6)
    assert res["all"]["steps"] == res["hurdle"]["steps"] + res["obstacle"]["steps"]


def test_the_reward_is_the_checkpoints_own(tmp_path):
    """Reward weights set for the run (`--set robot.reward_weights.*`) are paid, not the robot YAML's."""
    from tiny_checkpoint import tiny_checkpoint
    from vbcom.checkpoint import load_policy
    from vbcom.evaluation.protocol import EvalCfg

    path = tiny_checkpoint("g1", "blind", tmp_path / "b.pt", 0, extra=["robot.reward_weights.tracking_yaw=0.5",
                                                                        "robot.reward_weights.feet_edge=-1.0"])
    env = ra.training_reward_env(load_policy(path), EvalCfg(max_episode_s=0.4), 2)
    weights = env.robot.reward_weights
    assert weights["tracking_yaw"] == 0.5 and weights["feet_edge"] == -1.0  # cfg/robot/g1.yaml: 2.0 and 0.0


def test_play_return_accuracy_writes_the_report(checkpoints, tmp_path):  # noqa: F811
    out = tmp_path / "acc"
    res = play.main(_args(checkpoints, out, "--return-accuracy"))
    roles = [r["role"] for r in res["return_accuracy"]]
    assert roles == ["vision", "blind"]
    saved = json.loads((out / "return_accuracy.json").read_text())
    assert [r["role"] for r in saved] == roles and saved[0]["period"] == 50
    md = (out / "return_accuracy.md").read_text()
    assert "| Policy | Map | Terrain | Estimate | Realised | Bias |" in md and "| blind (x1) | no map |" in md
    assert (out / "figures" / "return_accuracy.png").is_file()
    with pytest.raises(ValueError, match="--return-accuracy and --calibrate-guard are separate runs"):
        play.main(_args(checkpoints, out, "--return-accuracy", "--calibrate-guard"))
    for mode in ("--return-accuracy", "--calibrate-guard"):  # nothing silently ignored
        with pytest.raises(ValueError, match=f"{mode} measures and exits, so --video, --late-obstacle would be ignored"):
            play.main(_args(checkpoints, out, mode, "--video", str(tmp_path / "v.gif"), "--late-obstacle", "5"))


def test_measure_pools_batches_by_terrain(checkpoints):  # noqa: F811
    """batch: setting runs one batch per terrain x repeat (padded side by side): each terrain's figures are
    those of a run on that terrain alone, which reseeds the same batches."""
    from vbcom.checkpoint import load_policy
    from vbcom.evaluation.protocol import EvalCfg

    blind = load_policy(checkpoints["blind"])
    common = dict(methods=["blind"], repeats=2, episodes=2, max_episode_s=0.4, physics_threads=1, batch="setting")
    both = ra.measure(blind, "blind", EvalCfg(terrains=["hurdle", "obstacle"], **common), tail_discount=0.9)
    for terrain in ("hurdle", "obstacle"):
        alone = ra.measure(blind, "blind", EvalCfg(terrains=[terrain], **common), tail_discount=0.9)
        assert both[terrain]["steps"] == alone[terrain]["steps"] > 0
        for stat in ("estimate", "realised", "bias"):
            assert both[terrain][stat] == pytest.approx(alone[terrain][stat], rel=1e-6, abs=1e-9)
    assert both["all"]["steps"] == both["hurdle"]["steps"] + both["obstacle"]["steps"]


def test_noisy_maps_are_measured_on_the_same_courses(checkpoints, tmp_path):  # noqa: F811
    """--return-accuracy with --noise / --levels: one row per map for a map-reading policy, on the same
    courses (a 0-level noise is the clean map), and a single 'no map' row for the blind policy."""
    from vbcom.checkpoint import load_policy
    from vbcom.evaluation.protocol import EvalCfg

    cfg = EvalCfg(methods=["vision"], terrains=["hurdle"], noises=["forward"], levels=[0.0, 1.0], repeats=1,
                  episodes=2, max_episode_s=0.4, physics_threads=1)
    vision = load_policy(checkpoints["vision"])
    clean = ra.measure(vision, "vision", cfg, tail_discount=0.9)
    assert clean["hurdle"]["steps"] > 0
    rows = ra.measure_settings(vision, "vision", cfg, ra.noise_settings(cfg, explicit=True), tail_discount=0.9)
    assert [(r["noise"], r["level"]) for r in rows] == [("forward", 0.0), ("forward", 1.0)]
    assert [ra.map_label(r) for r in rows] == ["clean", "forward 1"]
    for stat in ("estimate", "realised", "steps"):
        assert rows[0]["hurdle"][stat] == pytest.approx(clean["hurdle"][stat], rel=1e-6, abs=1e-9)
    # the noise reaches the policy: its map changes its actions, so the robots' states and estimates differ
    assert rows[1]["hurdle"]["estimate"] != pytest.approx(rows[0]["hurdle"]["estimate"], rel=1e-4, abs=1e-6)
    assert ra.noise_settings(cfg, explicit=False) == [("gaussian", 0.0)]
    blind = ra.measure_settings(load_policy(checkpoints["blind"]), "blind", cfg, ra.noise_settings(cfg, True),
                                tail_discount=0.9)
    assert len(blind) == 1 and ra.map_label(blind[0]) == "no map"
    out = tmp_path / "acc"
    play.main(_args(checkpoints, out, "--return-accuracy", "--noise", "forward", "--levels", "0,1"))
    md = (out / "return_accuracy.md").read_text()
    assert "| vision (x" in md and "| clean | hurdle |" in md and "| forward 1 | hurdle |" in md
    assert "| no map | hurdle |" in md
