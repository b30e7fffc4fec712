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
