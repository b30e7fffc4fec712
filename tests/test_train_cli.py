"""train.py: composition, printing, --set overrides and their errors, and a tiny end-to-end run."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # train.py lives at the repository root

import train  # noqa: E402
from robots.configclass import ConfigError  # noqa: E402
from test_training import TINY  # noqa: E402
from test_source_weights import git_blob  # noqa: E402
from vbcom.checkpoint import load_policy  # noqa: E402


def _sets(overrides):
    return [arg for o in overrides for arg in ("--set", o)]


def test_main_trains_and_returns_a_loadable_checkpoint(tmp_path, capsys):
    run_dir = tmp_path / "run"
    ckpt = train.main(["--robot", "h1", "--policy", "blind", "--terrain", "flat", "--num-envs", "16",
                       "--max-iterations", "2", "--seed", "3", "--run-dir", str(run_dir), *_sets(TINY)])
    assert ckpt == run_dir / "model_2.pt"
    printed = capsys.readouterr().out.splitlines()
    # a short header (not the whole configuration, which is in config.yaml)
    assert printed[0] == ("VB-Com training: robot h1, policy blind, terrain flat, 16 envs, device cpu, precision "
                          "auto, 2 iterations, seed 3")
    # what `auto` resolved to on this machine, and why
    assert any(line.startswith("precision: bf16 (") or line.startswith("precision: float32 (") for line in printed)
    assert printed[1] == f"run folder: {run_dir} (resolved configuration: {run_dir / 'config.yaml'})"
    assert not any("switch_period" in line for line in printed)
    saved = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert saved["run"] == {"robot": "h1", "terrain": "flat", "num_envs": 16, "device": "cpu", "seed": 3,
                            "run_dir": str(run_dir)}
    assert saved["env"]["terrain"]["num_rows"] == 2 and saved["env"]["heightmap_enabled"] is False
    policy = load_policy(ckpt)
    assert (policy.robot, policy.policy_type, policy.iteration) == ("h1", "blind", 2)
    assert policy.cfg == saved


def test_resolved_configuration_composes_every_layer():
    args = train.parse_args(["--robot", "g1", "--policy", "noisy", "--terrain", "flat",
                             "--set", "train.estimators.return_target=mc", "--set", "train.precision=float32"])
    resolved = train.resolve(args)
    assert resolved["robot"]["name"] == "g1"
    assert resolved["env"]["perception"]["mode"] == "noisy_curriculum"
    assert resolved["env"]["terrain"]["terrain_proportions"] == {"flat": 1.0}
    assert resolved["train"]["estimators"]["return_target"] == "mc"
    assert resolved["train"]["precision"] == "float32"
    assert resolved["train"]["algorithm"]["num_learning_epochs"] == 5
    assert resolved["policy"]["actor_hidden_dims"] == [512, 256, 128]


@pytest.mark.parametrize(
    "override, message",
    [
        ("train.estimators.horizon=5", "unknown key 'train.estimators.horizon'"),
        ("env.terrain.numrows=3", "unknown key 'env.terrain.numrows'"),
        ("bogus=1", "unknown key 'bogus'"),
        ("train.precision=fp8", "'fp8' is not one of ['auto', 'float32', 'bf16']"),
        ("train.estimators.switch_period=-1", "switch_period must be >= 0"),
        ("policy.type=blind", "contradicts the policy 'vision'"),
    ],
)
def test_bad_overrides_are_named(override, message):
    args = train.parse_args(["--robot", "g1", "--policy", "vision", "--set", override])
    with pytest.raises(ConfigError) as err:
        train.resolve(args)
    assert message in str(err.value)


def test_unknown_terrain_lists_the_valid_ones():
    with pytest.raises(ConfigError, match=r"unknown terrain 'lava'.*'flat', 'parkour'"):
        train.resolve(train.parse_args(["--robot", "g1", "--policy", "vision", "--terrain", "lava"]))


def test_command_line_reports_an_unknown_key_and_fails():
    proc = subprocess.run([sys.executable, "train.py", "--robot", "g1", "--policy", "vision",
                           "--set", "train.num_step_per_env=8"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "unknown key 'train.num_step_per_env'" in proc.stderr
    assert "num_steps_per_env" in proc.stderr  # the suggestion / valid keys


@pytest.mark.parametrize("policy", ["vision", "blind", "noisy"])
def test_policy_files_start_the_actor_at_the_small_action_noise(policy):
    # rsl-rl's std 1.0 made every clipped step reward 0 on a 29-joint humanoid (cfg/policy comments)
    import torch

    from vbcom.config import PolicyCfg
    from vbcom.networks import ObsDims, VBComActor, build_core

    resolved = train.resolve(train.parse_args(["--robot", "g1", "--policy", policy]))
    assert resolved["policy"]["init_noise_std"] == PolicyCfg().init_noise_std == 0.3
    dims = ObsDims(proprio=4, proprio_history=8, heightmap=0 if policy == "blind" else 5, critic=6, num_actions=3)
    cfg = PolicyCfg(type=policy, actor_hidden_dims=[8], terrain_encoder_dims=[4], velocity_estimator_dims=[8])
    actor = VBComActor(build_core(cfg, dims), 3, cfg.init_noise_std)
    torch.testing.assert_close(actor.distribution.std_param.detach(), torch.full((3,), 0.3))


def test_resume_from_the_command_line_continues_the_count(tmp_path, capsys):
    common = ["--robot", "g1", "--policy", "blind", "--terrain", "flat", "--num-envs", "8", *_sets(TINY)]
    first = train.main([*common, "--max-iterations", "1", "--run-dir", str(tmp_path / "a")])
    assert first == tmp_path / "a" / "model_1.pt"
    second = train.main([*common, "--max-iterations", "2", "--run-dir", str(tmp_path / "b"), "--resume", str(first)])
    assert second == tmp_path / "b" / "model_3.pt"  # 1 + 2 completed iterations
    assert load_policy(second).iteration == 3
    assert "resuming from" in capsys.readouterr().out


def test_init_from_starts_a_new_run_from_another_policy_types_weights(tmp_path, capsys):
    """The Noisy Perceptive baseline from vision weights: iteration 0, the source's weights exactly, and the
    source named in every checkpoint's meta (the model card's 'initialised from' row)."""
    import torch

    from vbcom.checkpoint import load_checkpoint

    common = ["--robot", "g1", "--terrain", "flat", "--num-envs", "8", *_sets(TINY)]
    vision = train.main([*common, "--policy", "vision", "--max-iterations", "1", "--run-dir", str(tmp_path / "v")])
    src = load_checkpoint(vision)
    noisy_dir = tmp_path / "n"
    # --max-iterations 1 with a huge save interval: only the final checkpoint, which we compare after 1 update
    # another seed than the source's: without --init-from its networks would start elsewhere (the control below)
    noisy = train.main([*common, "--policy", "noisy", "--max-iterations", "1", "--run-dir", str(noisy_dir),
                        "--seed", "7", "--init-from", str(vision)])
    out = capsys.readouterr().out
    assert f"initialised from {vision} (vision policy, 1 iterations)" in out
    assert noisy == noisy_dir / "model_1.pt"  # a new count: 0 + 1, not 1 + 1
    ckpt = load_checkpoint(noisy)
    assert ckpt["meta"]["policy_type"] == "noisy"
    assert ckpt["meta"]["init_from"] == {"path": str(vision), "policy_type": "vision", "iterations": 1,
                                         "blob": git_blob(vision)}
    # one PPO update moved the weights from the source's, but only a little: started from them, not at random
    for key, before in src["actor_state_dict"].items():
        after = ckpt["actor_state_dict"][key]
        assert after.shape == before.shape
        if before.is_floating_point() and before.numel() > 1:
            assert (after - before).abs().max() < 0.05, key
    fresh = train.main([*common, "--policy", "noisy", "--max-iterations", "1", "--run-dir", str(tmp_path / "f"),
                        "--seed", "7"])
    weights = [k for k, v in src["actor_state_dict"].items() if k.endswith("weight") and v.dim() == 2]
    far = max(float((load_checkpoint(fresh)["actor_state_dict"][k] - src["actor_state_dict"][k]).abs().max())
              for k in weights)
    assert far > 0.05  # the same run without --init-from is nowhere near the source's weights


def test_action_std_restarts_the_learnt_noise_of_a_resumed_run(tmp_path, capsys):
    import torch

    from vbcom.checkpoint import load_checkpoint

    common = ["--robot", "g1", "--policy", "blind", "--terrain", "flat", "--num-envs", "8", *_sets(TINY)]
    first = train.main([*common, "--max-iterations", "1", "--run-dir", str(tmp_path / "a"),
                        "--set", "policy.init_noise_std=0.8"])
    learnt = load_checkpoint(first)["actor_state_dict"]["distribution.std_param"]
    assert (learnt - 0.8).abs().max() < 0.01  # one update moves it by about the learning rate per step
    second = train.main([*common, "--max-iterations", "1", "--run-dir", str(tmp_path / "b"), "--resume", str(first),
                         "--action-std", "0.2"])
    assert "action noise std set to 0.2 for every joint" in capsys.readouterr().out
    std = load_checkpoint(second)["actor_state_dict"]["distribution.std_param"]
    assert std.shape == learnt.shape and (std - 0.2).abs().max() < 0.01
    assert torch.all(std < 0.5)
    # the restart is named in the meta (for the model card) and carried by a later resume
    assert load_checkpoint(second)["meta"]["action_std_resets"] == [{"iteration": 1, "std": 0.2}]
    third = train.main([*common, "--max-iterations", "1", "--run-dir", str(tmp_path / "c"), "--resume", str(second),
                        "--action-std", "0.3"])
    assert load_checkpoint(third)["meta"]["action_std_resets"] == [{"iteration": 1, "std": 0.2},
                                                                   {"iteration": 2, "std": 0.3}]


def test_passive_openmp_is_set_before_a_resume_checkpoint_loads_torch(tmp_path):
    """--resume and --init-from read their checkpoint (torch) while validating: OMP_WAIT_POLICY must be set
    before that, or the update's OpenMP threads spin on shared cores (the issue-10 collapse)."""
    import os

    common = ["--robot", "g1", "--policy", "blind", "--terrain", "flat", "--num-envs", "8", *_sets(TINY)]
    first = train.main([*common, "--max-iterations", "1", "--run-dir", str(tmp_path / "a")])
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    for option in ("--resume", "--init-from"):
        out = subprocess.run([sys.executable, str(REPO / "train.py"), *common, "--max-iterations", "1",
                              "--run-dir", str(tmp_path / option.strip("-")), option, str(first)],
                             capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
        assert out.returncode == 0, out.stderr[-2000:]
        assert "OMP_WAIT_POLICY=PASSIVE (set by train.py)" in out.stdout, option


def test_init_from_a_blind_run_starts_a_vision_run(tmp_path, capsys):
    """train.py --policy vision --init-from BLIND.pt (vbcom.vision_init): accepted by the input checks, the
    source named on the console and in the meta; the unfolding itself is tested in test_vision_init.py."""
    from vbcom.checkpoint import load_checkpoint

    common = ["--robot", "g1", "--terrain", "flat", "--num-envs", "8", "--max-iterations", "1", *_sets(TINY)]
    blind = train.main([*common, "--policy", "blind", "--run-dir", str(tmp_path / "b")])
    vision = train.main([*common, "--policy", "vision", "--run-dir", str(tmp_path / "v"), "--init-from", str(blind)])
    assert f"initialised from {blind} (blind policy, 1 iterations)" in capsys.readouterr().out
    ckpt = load_checkpoint(vision)
    assert ckpt["meta"]["policy_type"] == "vision" and ckpt["meta"]["obs_dims"]["heightmap"] > 0
    assert ckpt["meta"]["init_from"] == {"path": str(blind), "policy_type": "blind", "iterations": 1,
                                         "blob": git_blob(blind)}
