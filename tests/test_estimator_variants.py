"""train.py --estimators-only: return-estimator variants on a frozen policy (vbcom.estimator_variants)."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # train.py lives at the repository root

import train  # noqa: E402
from test_training import TINY  # noqa: E402
from vbcom.checkpoint import load_checkpoint, load_policy  # noqa: E402
from vbcom.estimator_variants import EstimatorVariant, parse_variants  # noqa: E402
from vbcom.vbcom_policy import VBComPolicy, checkpoint_period  # noqa: E402

STEPS, MINIBATCHES, EPOCHS = 4, 2, 2  # TINY's rollout length, minibatches and estimator epochs


def _sets(overrides):
    return [arg for o in overrides for arg in ("--set", o)]


COMMON = ["--robot", "g1", "--terrain", "parkour", "--num-envs", "8"]
# TINY's learning settings on a small parkour terrain with every course type, so that play.py can evaluate
SMALL_PARKOUR = ["env.terrain.num_rows=2", "env.terrain.num_cols=4", "env.terrain.max_init_level=1",
                 "env.terrain.terrain_proportions={gap: 0.25, hurdle: 0.25, obstacle: 0.25, flat: 0.25}"]


def test_variant_lists_parse_to_targets_and_periods():
    variants = parse_variants("1, 5,50,100,mc", default_period=50)
    assert [v.label for v in variants] == ["RE(1)", "RE(5)", "RE(50)", "RE(100)", "MC(50)"]
    assert variants[-1] == EstimatorVariant("mc", 50) and variants[0] == EstimatorVariant("td_lambda", 1)
    assert parse_variants("MC20,3", default_period=50) == [EstimatorVariant("mc", 20), EstimatorVariant("td_lambda", 3)]
    assert [v.slug for v in parse_variants("5,mc", 7)] == ["re5", "mc7"]


@pytest.mark.parametrize("text, message", [("0", "'0' is not a variant"), ("5,x", "'x' is not a variant"),
                                           ("mc0", "'mc0' is not a variant"), ("5,,1", "an empty item"),
                                           ("5,mc,5", "RE(5) given more than once"), ("", "an empty item")])
def test_bad_variant_lists_are_named(text, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        parse_variants(text, 50)


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    """A vision and a blind policy trained 1 iteration (with observation normalisers), the vision one with
    a calibrated guard in its meta as a shipped file has."""
    out = tmp_path_factory.mktemp("src")
    paths = {}
    for policy in ("vision", "blind"):
        paths[policy] = train.main([*COMMON, "--policy", policy, "--max-iterations", "1", "--run-dir",
                                    str(out / policy), *_sets(TINY + SMALL_PARKOUR + ["policy.obs_normalization=true"])])
    ckpt = torch.load(paths["vision"], weights_only=False)
    ckpt["meta"]["guard"] = {"max_joint_speed": 12.5, "iteration": 1}
    torch.save(ckpt, paths["vision"])
    return paths


def _adam_steps(state: dict) -> int:
    return int(state["state"][0]["step"])


def test_variants_train_on_the_frozen_policy_and_export_policy_checkpoints(sources, tmp_path, capsys):
    run = tmp_path / "est"
    last = train.main([*COMMON, "--policy", "vision", "--estimators-only", "1,5,mc3", "--init-from",
                       str(sources["vision"]), "--max-iterations", "3", "--run-dir", str(run)])
    out = capsys.readouterr().out
    assert "return-estimator variants RE(1), RE(5), MC(3) (fresh)" in out
    assert last == run / "model_3.pt"
    src, ckpt = load_checkpoint(sources["vision"]), load_checkpoint(last)
    # nothing of the policy moved: actor (with velocity estimator and normalisers) and critic exactly as loaded
    for name in ("actor_state_dict", "critic_state_dict", "return_estimator_state_dict"):
        assert src[name].keys() == ckpt[name].keys()
        for key, value in src[name].items():
            assert torch.equal(ckpt[name][key], value), (name, key)
    # the source's own training options came with it (TINY's rollouts), not cfg/'s defaults
    assert ckpt["config"]["train"]["num_steps_per_env"] == STEPS
    # each variant learns once its first window [t, t + T] is complete: T = 1 and 3 from the first 4-step
    # rollout, T = 5 from the second; every fit is EPOCHS x MINIBATCHES Adam steps
    steps = [_adam_steps(s) for s in ckpt["variant_optimizer_state_dicts"]]
    assert steps == [3 * EPOCHS * MINIBATCHES, 2 * EPOCHS * MINIBATCHES, 3 * EPOCHS * MINIBATCHES]
    # one policy checkpoint per variant: the frozen policy, the variant's estimator and its T for the switch
    for index, (slug, target, period) in enumerate([("re1", "td_lambda", 1), ("re5", "td_lambda", 5), ("mc3", "mc", 3)]):
        path = run / "variants" / f"{slug}.pt"
        loaded, raw = load_policy(path), load_checkpoint(path)
        assert checkpoint_period(loaded) == period and loaded.cfg["train"]["estimators"]["return_target"] == target
        assert loaded.iteration == 1 and loaded.policy_type == "vision"  # the policy's own training iterations
        assert raw["meta"]["estimator_variant"]["estimator_iterations"] == 3
        assert raw["meta"]["estimator_variant"]["source"] == str(sources["vision"])
        for key, value in src["actor_state_dict"].items():
            assert torch.equal(raw["actor_state_dict"][key], value)
        for key, value in ckpt["variant_estimator_state_dicts"][index].items():
            assert torch.equal(raw["return_estimator_state_dict"][key], value)
        assert "optimizer_state_dict" not in raw
    # the variants start fresh: their estimators are not the source's
    first = next(iter(src["return_estimator_state_dict"]))
    assert not torch.equal(ckpt["variant_estimator_state_dicts"][0][first], src["return_estimator_state_dict"][first])

    # resume: the count continues and the variants keep their optimisers
    again = train.main([*COMMON, "--policy", "vision", "--estimators-only", "1,5,mc3", "--resume", str(last),
                        "--max-iterations", "1", "--run-dir", str(tmp_path / "est2")])
    assert again == tmp_path / "est2" / "model_4.pt"
    resumed = load_checkpoint(again)
    # the carried windows are not saved: after a resume T = 5 waits for a second rollout again
    assert [_adam_steps(s) for s in resumed["variant_optimizer_state_dicts"]] == [
        s + EPOCHS * MINIBATCHES if i != 1 else s for i, s in enumerate(steps)]
    assert resumed["meta"]["estimators_of"]["path"] == str(sources["vision"])


def test_variants_may_start_as_the_policys_own_estimator(sources, tmp_path, capsys):
    """variant_init=source: each variant is a copy of the source's estimator (weights and normaliser) that
    then learns on; RE(5) has no complete window after one 4-step rollout, so only its normaliser moved."""
    run = tmp_path / "warm"
    last = train.main([*COMMON, "--policy", "vision", "--estimators-only", "5", "--init-from", str(sources["vision"]),
                       "--max-iterations", "1", "--run-dir", str(run), "--set", "train.estimators.variant_init=source"])
    assert "return-estimator variants RE(5) (each from the policy's own estimator)" in capsys.readouterr().out
    src, ckpt = load_checkpoint(sources["vision"])["return_estimator_state_dict"], load_checkpoint(last)
    variant = ckpt["variant_estimator_state_dicts"][0]
    assert not ckpt["variant_optimizer_state_dicts"][0]["state"]  # no Adam step yet
    for key, value in src.items():
        if key.startswith("mlp."):
            assert torch.equal(variant[key], value), key
    # the normaliser carries on from the source's count: one more rollout of 8 robots x 4 steps
    assert int(variant["normalizer.count"]) == int(src["normalizer.count"]) + 8 * STEPS
    assert ckpt["meta"]["estimators_of"]["variant_init"] == "source"


def test_variant_pairs_compose_with_each_variants_period_and_the_source_guard(sources, tmp_path):
    for policy in ("vision", "blind"):
        train.main([*COMMON, "--policy", policy, "--estimators-only", "2,mc", "--init-from", str(sources[policy]),
                    "--max-iterations", "1", "--run-dir", str(tmp_path / policy)])
    pair = [tmp_path / p / "variants" / "re2.pt" for p in ("vision", "blind")]
    composite = VBComPolicy.from_checkpoints(*pair)
    assert composite.rule.period == 2 and composite.rule.max_joint_speed == pytest.approx(12.5)
    mc = VBComPolicy.from_checkpoints(*[tmp_path / p / "variants" / "mc50.pt" for p in ("vision", "blind")])
    assert mc.rule.period == 50  # mc without a period: the source's switch period
    # the period ablation evaluates the variant files and plots the losses their runs logged
    import play
    from tiny_checkpoint import play_args

    out = tmp_path / "ablation"
    play.main(play_args(sources, out, "--ablation", "period", "--levels", "1.0", "--variant", "RE(2)={},{}".format(*pair),
                        "--variant", "MC(50)={},{}".format(*[tmp_path / p / "variants" / "mc50.pt" for p in ("vision", "blind")])))
    table = (out / "table.md").read_text()
    assert "| RE(2) |" in table and "| MC(50) |" in table
    assert (out / "figures" / "estimator_losses.png").stat().st_size > 10_000


@pytest.mark.parametrize("extra, message", [
    ([], "--estimators-only needs one of --init-from CKPT"),
    (["--init-from", "{vision}", "--action-std", "0.3"], "--action-std with --estimators-only"),
    (["--init-from", "{blind}"], "policy_type 'blind', expected 'vision'"),
    (["--init-from", "{vision}", "--terrain", "flat"], "was trained with --terrain parkour"),
    (["--resume", "{vision}"], "a policy-training checkpoint; start the variants' run with --init-from"),
    (["--init-from", "{vision}", "--set", "train.estimators.lam=2"], "--set train.estimators.lam=2: "),
    (["--init-from", "{vision}", "--set", "train.estimators.variant_init=warm"],
     "variant_init: 'warm' is not one of ['fresh', 'source']"),
    (["--init-from", "{vision}", "--set", "train.nonsense=1"], "^--set train.nonsense=1: unknown key 'train.nonsense'"),
])
def test_bad_estimator_runs_are_refused_before_any_work(sources, tmp_path, extra, message):
    args = [*COMMON, "--policy", "vision", "--estimators-only", "1,5", "--max-iterations", "1",
            "--run-dir", str(tmp_path / "x")] + [a.format(**{k: str(v) for k, v in sources.items()}) for a in extra]
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        train.main(args)
    assert not (tmp_path / "x").exists()


def test_an_invalid_checkpoint_configuration_is_named_and_a_set_may_mend_it(sources):
    """The error names the checkpoint's own configuration when it is invalid before any --set, once (not
    'configuration: configuration:'), and a --set that makes the whole valid is accepted."""
    config = load_checkpoint(sources["vision"])["config"]
    config["train"]["algorithm"]["gamma"] = 1.5  # as a hand-edited or older checkpoint might hold
    args = train.parse_args([*COMMON, "--policy", "vision", "--estimators-only", "1", "--init-from", "x.pt"])
    with pytest.raises(ValueError, match=r"^the checkpoint's configuration: train\.algorithm: "
                       r"algorithm\.gamma must lie in \(0, 1\], got 1\.5$") as err:
        train.resolve(args, config)
    assert "configuration: configuration" not in str(err.value)
    mended = train.parse_args([*COMMON, "--policy", "vision", "--estimators-only", "1", "--init-from", "x.pt",
                               "--set", "train.algorithm.gamma=0.98", "--max-iterations", "3"])
    resolved = train.resolve(mended, config)
    assert resolved["train"]["algorithm"]["gamma"] == 0.98 and resolved["train"]["max_iterations"] == 3


def test_an_estimator_run_resumes_only_with_its_own_variants(sources, tmp_path):
    last = train.main([*COMMON, "--policy", "blind", "--estimators-only", "1", "--init-from", str(sources["blind"]),
                       "--max-iterations", "1", "--run-dir", str(tmp_path / "a")])
    for extra, message in [(["--estimators-only", "1,5"], "trained 1; resume it with --estimators-only 1"),
                           ([], "a checkpoint of a --estimators-only run"),
                           (["--estimators-only", "1", "--init-from", str(last)], "--resume it, or --init-from")]:
        args = [*COMMON, "--policy", "blind", "--max-iterations", "1", "--run-dir", str(tmp_path / "b"), *extra]
        if "--init-from" not in extra:
            args += ["--resume", str(last)]
        with pytest.raises(ValueError, match=message):
            train.main(args)


def test_a_handover_partner_drives_and_the_variants_learn_only_the_frozen_policys_own_windows(sources, tmp_path):
    from types import SimpleNamespace

    from vbcom.estimator_variants import EstimatorOnlyPPO
    from vbcom.return_window import ReturnWindow

    # one env, T = 2, 4-step rollouts; the partner drove step 0 of the first rollout. After the first push
    # the windows [0, 2] and [1, 3] are complete; only [1, 3] holds no partner step.
    window = ReturnWindow("mc", 2, 4, 1, 1, lam=0.95, gamma=0.99)
    history = torch.arange(4.0).view(4, 1, 1)
    zeros = torch.zeros(4, 1)
    window.push(history, zeros, torch.ones(4, 1), zeros, torch.tensor([[True], [False], [False], [False]]))
    rows, targets = EstimatorOnlyPPO._own_windows(SimpleNamespace(handover=object()), window)
    assert rows.flatten().tolist() == [1.0]  # the state right after the partner's stretch is learnt
    assert targets.tolist() == pytest.approx([1 + 0.99 + 0.99 ** 2])  # rewards of steps 1..3, the policy's own
    everything, _ = EstimatorOnlyPPO._own_windows(SimpleNamespace(handover=None), window)
    assert everything.flatten().tolist() == [0.0, 1.0]

    # the run: the blind partner drives stretches of the frozen vision policy's episodes, nothing of it moves.
    # The source predates handover training (its configuration has no train.handover): today's default fills it.
    old = torch.load(sources["vision"], weights_only=False)
    del old["config"]["train"]["handover"]
    torch.save(old, tmp_path / "old_vision.pt")
    run = tmp_path / "est_ho"
    last = train.main([*COMMON, "--policy", "vision", "--estimators-only", "1", "--init-from", str(tmp_path / "old_vision.pt"),
                       "--max-iterations", "2", "--run-dir", str(run), "--set", f"train.handover.partner={sources['blind']}",
                       "--set", "train.handover.partner_share=0.5", "--set", "train.handover.mean_partner_steps=2"])
    src, ckpt = load_checkpoint(sources["vision"]), load_checkpoint(last)
    for key, value in src["actor_state_dict"].items():
        assert torch.equal(ckpt["actor_state_dict"][key], value)
    assert _adam_steps(ckpt["variant_optimizer_state_dicts"][0]) > 0
    assert load_policy(run / "variants" / "re1.pt").policy_type == "vision"
