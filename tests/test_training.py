"""End-to-end training on the real ParkourEnv (tiny flat courses) and, for torchrun, on the fake env."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from vbcom.checkpoint import CheckpointMismatchError, load_checkpoint, load_policy
from vbcom.config import compose, experiment_from_dict
from vbcom.runner import VBComRunner, eta_seconds

REPO = Path(__file__).resolve().parents[1]

# Small and fast: 2 x 2 flat tiles, short courses, 4-step rollouts, small networks.
TINY = [
    "env.terrain.num_rows=2", "env.terrain.num_cols=2", "env.terrain.max_init_level=1",
    "env.terrain.tile_length=8.0", "env.terrain.num_goals=3",
    "train.num_steps_per_env=4", "train.save_interval=100",
    "train.algorithm.num_learning_epochs=2", "train.algorithm.num_mini_batches=2",
    "train.estimators.num_learning_epochs=2",
    "policy.actor_hidden_dims=[32,32]", "policy.critic_hidden_dims=[32,32]",
    "policy.terrain_encoder_dims=[16,8]", "policy.velocity_estimator_dims=[32,16]",
    "policy.return_estimator_dims=[32,32]",
]


def make_runner(robot="g1", policy="vision", log_dir=None, extra=(), num_envs=16, seed=0):
    from envs.parkour_env import ParkourEnv

    resolved = compose(robot, policy, "flat", run={"num_envs": num_envs, "seed": seed}, overrides=TINY + list(extra))
    exp = experiment_from_dict(resolved)
    torch.manual_seed(seed)
    env = ParkourEnv(exp.env, exp.robot, num_envs, device="cpu", seed=seed)
    return VBComRunner(env, resolved, log_dir=log_dir, device="cpu")


def assert_critic_and_return_estimator_copied(runner, source: dict) -> None:
    """After init_from across blind and vision: the networks that see the same observations in both (critic,
    return estimator) hold the source checkpoint's weights exactly."""
    for name in ("critic", "return_estimator"):
        mine = getattr(runner.alg, name).state_dict()
        for key, value in source[f"{name}_state_dict"].items():
            torch.testing.assert_close(mine[key], value)


@pytest.mark.parametrize("policy", ["vision", "blind", "noisy"])
def test_three_iterations_write_a_checkpoint_that_reloads_to_the_same_actions(tmp_path, policy):
    runner = make_runner(policy=policy, log_dir=tmp_path, extra=["policy.obs_normalization=true"])
    runner.learn(3)
    ckpt_path = runner.last_checkpoint()
    assert ckpt_path is not None and ckpt_path.name == "model_3.pt"  # named by completed iterations
    loaded = load_policy(ckpt_path)
    assert (loaded.robot, loaded.policy_type, loaded.iteration) == ("g1", policy, 3)
    assert loaded.cfg["policy"]["type"] == policy and loaded.cfg["run"]["robot"] == "g1"
    obs = runner.env.get_observations()
    assert loaded.obs_dims.proprio_history == obs["proprio_history"].shape[1]
    assert loaded.obs_dims.heightmap == (0 if policy == "blind" else obs["heightmap"].shape[1])
    runner.alg.eval_mode()
    with torch.no_grad():
        expected = runner.alg.actor(obs)
        expected_return = runner.alg.return_estimator(obs["proprio_history"])
        expected_velocity = runner.alg.actor.estimate_velocity(obs["proprio_history"])
    torch.testing.assert_close(loaded.act(obs), expected, rtol=0, atol=0)
    with torch.no_grad():
        torch.testing.assert_close(loaded.return_estimator(obs["proprio_history"]), expected_return, rtol=0, atol=0)
        torch.testing.assert_close(loaded.velocity_estimator(obs["proprio_history"]), expected_velocity, rtol=0, atol=0)
    # the normalisers were trained (not identity) and travel with the checkpoint
    assert loaded.actor.proprio_normalizer.count.item() > 0
    # TorchScript: the exported actor gives the same actions from explicit tensors
    scripted = torch.jit.script(loaded.actor)
    heightmap = obs["heightmap"] if "heightmap" in obs.keys() else torch.zeros(16, 0)
    torch.testing.assert_close(scripted(obs["proprio"], obs["proprio_history"], heightmap), expected)
    scripted_return = torch.jit.script(loaded.return_estimator)
    torch.testing.assert_close(scripted_return(obs["proprio_history"]), expected_return)


def _adam_state(opt):
    return [(k, v.clone()) for s in opt.state.values() for k, v in sorted(s.items()) if torch.is_tensor(v)]


def test_resume_continues_iteration_count_and_optimizer_state(tmp_path):
    short_window = ["train.estimators.switch_period=3"]  # carried windows complete in the first 4-step rollout
    first = make_runner(log_dir=tmp_path / "a", extra=short_window)
    first.learn(2)
    ckpt = first.last_checkpoint()
    assert load_checkpoint(ckpt)["iter"] == 2
    resumed = make_runner(log_dir=tmp_path / "b", seed=1, extra=short_window)
    resumed.load(ckpt)
    assert resumed.current_learning_iteration == 2
    for name in ("optimizer", "velocity_optimizer", "return_optimizer"):
        a, b = _adam_state(getattr(first.alg, name)), _adam_state(getattr(resumed.alg, name))
        assert len(a) == len(b) > 0, name
        for (ka, va), (kb, vb) in zip(a, b):
            assert ka == kb and torch.equal(va, vb), name
    assert resumed.alg.learning_rate == first.alg.learning_rate
    resumed.learn(1)
    final = resumed.last_checkpoint()
    assert final.name == "model_3.pt"  # 3 iterations completed
    assert load_checkpoint(final)["iter"] == 3
    # Adam's step counter went on from the checkpoint's (2 iterations x 2 epochs x 2 minibatches) to 3 x 4
    steps = [s["step"].item() for s in resumed.alg.return_optimizer.state.values()]
    assert steps and all(step == 3 * 2 * 2 for step in steps)


def test_resume_restores_the_command_curriculum_progress(tmp_path, capsys):
    on = ["env.commands.curriculum.enabled=true"]
    first = make_runner(log_dir=tmp_path / "a", extra=on)
    first.env.commands.curriculum.load_state_dict({"progress": 0.3, "advances": 3})
    first.train_cfg.save_interval = 1  # the interval save (inside learn) and the final one carry it
    first.learn(2)
    # the console's compact line shows the top command: 0.5 + 0.3 x (1.0 - 0.5)
    compact = [line for line in capsys.readouterr().out.splitlines() if line.startswith("it ")]
    assert compact and "v_c <= 0.65" in compact[0]
    assert load_checkpoint(first.last_checkpoint().with_name("model_1.pt"))["infos"]["env_curriculum"]
    ckpt = first.last_checkpoint()
    assert load_checkpoint(ckpt)["infos"]["env_curriculum"]["command_curriculum"]["advances"] == 3
    resumed = make_runner(log_dir=tmp_path / "b", seed=1, extra=on)
    assert resumed.env.commands.curriculum.progress == 0.0
    resumed.load(ckpt)
    assert resumed.env.commands.curriculum.progress == pytest.approx(0.3)
    assert resumed.env.commands.speed_range == pytest.approx((0.2 + 0.3 * 0.3, 0.5 + 0.3 * 0.5))
    # a run started from these weights (--init-from: the Noisy Perceptive baseline) goes on from them too
    noisy = make_runner(policy="noisy", log_dir=tmp_path / "n", seed=1, extra=on)
    noisy.init_from(ckpt)
    assert noisy.env.commands.curriculum.progress == pytest.approx(0.3) and noisy.current_learning_iteration == 0
    # switched off on resume: the saved progress is ignored and v_c ~ U(lin_vel_range)
    off = make_runner(log_dir=tmp_path / "c", seed=1)
    off.load(ckpt)
    assert off.env.commands.curriculum is None and off.env.commands.speed_range == (0.5, 1.0)


def test_resume_puts_every_robot_back_on_its_terrain_row(tmp_path, capsys):
    """The terrain curriculum goes on: same robots -> same rows, placed on their tiles at once; another
    number of robots -> rows drawn from the saved ones; another grid -> not restored, with a console line."""
    three = ["env.terrain.num_rows=3", "env.terrain.max_init_level=0"]
    first = make_runner(log_dir=tmp_path / "a", extra=three)
    rows = torch.tensor([2, 1] * 8)
    first.env.terrain_rows = rows.clone()
    first.save(tmp_path / "rows.pt")
    assert load_checkpoint(tmp_path / "rows.pt")["infos"]["env_curriculum"]["terrain_rows"] == rows.tolist()
    same = make_runner(log_dir=tmp_path / "b", seed=1, extra=three)
    assert same.env.terrain_rows.tolist() == [0] * 16  # max_init_level 0: everyone starts on row 0
    same.load(tmp_path / "rows.pt")
    env = same.env
    assert env.terrain_rows.tolist() == rows.tolist()
    spawn = env.spawn_table[env.terrain_rows, env.terrain_cols][:, :2]  # the tiles' start points
    assert float(torch.linalg.vector_norm(env.base_pos[:, :2] - spawn, dim=1).max()) < 0.5
    more = make_runner(log_dir=tmp_path / "c", num_envs=32, extra=three)
    more.load(tmp_path / "rows.pt")
    assert set(more.env.terrain_rows.tolist()) <= {1, 2} and len(set(more.env.terrain_rows.tolist())) == 2
    other_grid = make_runner(log_dir=tmp_path / "d", seed=1)  # 2 rows
    capsys.readouterr()
    other_grid.load(tmp_path / "rows.pt")
    assert "terrain rows not restored: the checkpoint's grid has 3 rows, this one 2" in capsys.readouterr().out
    assert set(other_grid.env.terrain_rows.tolist()) <= {0, 1}


def test_checkpoints_every_save_interval_named_by_completed_iterations(tmp_path):
    """5 iterations at save_interval 2: after 2 and 4 completed iterations, and the final one; no model_0."""
    runner = make_runner(log_dir=tmp_path, extra=["train.save_interval=2"])
    runner.learn(5)
    names = sorted(p.name for p in tmp_path.glob("model_*.pt"))
    assert names == ["model_2.pt", "model_4.pt", "model_5.pt"]
    for n in (2, 4, 5):
        assert load_checkpoint(tmp_path / f"model_{n}.pt")["iter"] == n


def test_final_checkpoint_on_an_interval_is_written_once(tmp_path, capsys):
    runner = make_runner(log_dir=tmp_path, extra=["train.save_interval=2"])
    runner.learn(4)
    assert sorted(p.name for p in tmp_path.glob("model_*.pt")) == ["model_2.pt", "model_4.pt"]
    # console: a compact line per iteration, rsl-rl's full block only for the last (full_log_every 50)
    out = capsys.readouterr().out
    assert out.count("Learning iteration") == 1
    compact = [line for line in out.splitlines() if line.startswith("it ")]
    assert [line.split()[1] for line in compact] == ["1/4", "2/4", "3/4"] and all("ETA" in line for line in compact)


def test_eta_ignores_one_long_iteration():
    """A run paused mid-iteration (SIGSTOP during a benchmark) has one iteration of 80 min among 10 s ones;
    the ETA follows the usual 10 s, not the mean (968 s/it here, which said "20 days" for a day's run)."""
    assert eta_seconds([10.0, 10.0, 4800.0, 10.0, 10.0], 100) == pytest.approx(1000.0)
    assert eta_seconds([12.0], 3) == pytest.approx(36.0)
    assert eta_seconds([], 5) == 0.0


@pytest.fixture(scope="module")
def g1_vision_checkpoint(tmp_path_factory):
    runner = make_runner(log_dir=tmp_path_factory.mktemp("g1v"))
    runner.learn(1)
    return runner.last_checkpoint()


@pytest.mark.parametrize(
    "robot, policy, extra, expected",
    [
        ("g1", "blind", [], ["policy_type: expected 'blind', found 'vision'", "obs size 'heightmap': expected 0"]),
        ("h1", "vision", [], ["robot: expected 'h1', found 'g1'", "obs size 'num_actions'"]),
        ("g1", "vision", ["env.observations.history_length=5"], ["obs size 'proprio_history'"]),
    ],
)
def test_mismatched_checkpoint_names_expected_and_found(g1_vision_checkpoint, robot, policy, extra, expected):
    runner = make_runner(robot=robot, policy=policy, extra=extra)
    with pytest.raises(CheckpointMismatchError) as err:
        runner.load(g1_vision_checkpoint)
    for text in expected:
        assert text in str(err.value)


DIST_SCRIPT = """
import sys, torch
sys.path[:0] = [{tests!r}, {repo!r}]  # this checkout's packages, not whichever copy is installed
from fake_env import FakeParkourEnv
from vbcom.config import PolicyCfg, TrainCfg, learning_dict
from vbcom.distributed import dist_info
from vbcom.runner import VBComRunner

info = dist_info()
torch.manual_seed(100 + info.global_rank)  # different initial weights: the broadcast must align them
env = FakeParkourEnv(num_envs=8, seed=info.global_rank)
policy = PolicyCfg(actor_hidden_dims=[16], critic_hidden_dims=[16], terrain_encoder_dims=[8],
                   velocity_estimator_dims=[16], return_estimator_dims=[16], obs_normalization=True)
resolved = learning_dict(TrainCfg(num_steps_per_env=4), policy, robot="fake", num_envs=8)
runner = VBComRunner(env, resolved, log_dir={log!r} if info.is_main else None)
runner.learn(2)
params = torch.cat([p.detach().flatten() for m in (runner.alg.actor, runner.alg.critic, runner.alg.return_estimator)
                    for p in list(m.parameters()) + list(m.buffers()) if p.is_floating_point()])
torch.save(params, {out!r} + f"/params_{{info.global_rank}}.pt")
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_torchrun_two_processes_on_cpu_stay_in_sync(tmp_path):
    script = tmp_path / "dist_train.py"
    script.write_text(DIST_SCRIPT.format(tests=str(REPO / "tests"), repo=str(REPO), log=str(tmp_path / "run"), out=str(tmp_path)))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_port", str(_free_port()),
         str(script)],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=240,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    p0, p1 = torch.load(tmp_path / "params_0.pt"), torch.load(tmp_path / "params_1.pt")
    # different envs and seeds per process, yet identical weights and normalisers after training
    torch.testing.assert_close(p0, p1)
    assert (tmp_path / "run" / "model_2.pt").is_file()  # only rank 0 writes checkpoints
