"""Tiny untrained checkpoints written by the real runner, for tests that load, compose and evaluate policies
in seconds (play.py, ship.py, the README's commands), and a spy on the evaluation's runs."""
import torch

SMALL = ["policy.actor_hidden_dims=[32,32]", "policy.critic_hidden_dims=[32]", "policy.terrain_encoder_dims=[16,8]",
         "policy.velocity_estimator_dims=[16]", "policy.return_estimator_dims=[16]",
         "env.terrain.num_rows=2", "env.terrain.num_cols=4", "env.terrain.max_init_level=1",
         "env.terrain.terrain_proportions={gap: 0.25, hurdle: 0.25, obstacle: 0.25, flat: 0.25}"]


def tiny_checkpoint(robot, kind, path, seed, extra=()):
    """An untrained checkpoint written by the real runner (iteration 0)."""
    from envs.parkour_env import ParkourEnv
    from vbcom.config import compose, experiment_from_dict
    from vbcom.runner import VBComRunner

    resolved = compose(robot, kind, run={"num_envs": 2}, overrides=SMALL + list(extra))
    exp = experiment_from_dict(resolved)
    torch.manual_seed(seed)
    VBComRunner(ParkourEnv(exp.env, exp.robot, num_envs=2, seed=0), resolved, log_dir=None).save(path)
    return path


def play_args(ck, out, *extra):
    """play.py's arguments for the smoke protocol on a tiny pair ({"vision": path, "blind": path}), cut to
    0.4 s episodes and one repeat."""
    return ["--vision", str(ck["vision"]), "--blind", str(ck["blind"]), "--cfg", "cfg/eval/smoke.yaml",
            "--max-episode-s", "0.4", "--repeats", "1", "--out", str(out), "--no-progress", *extra]


def spy_on_runs(monkeypatch, on_run):
    """Replace runner.run_setting (for this test) by one that calls on_run(env, cfg, terrain, noise, level,
    seed, recorder) after each real run."""
    from vbcom.evaluation import runner

    real = runner.run_setting

    def spy(env_, method, cfg_, terrain, noise, level, seed):
        rec = real(env_, method, cfg_, terrain, noise, level, seed)
        on_run(env_, cfg_, terrain, noise, level, seed, rec)
        return rec

    monkeypatch.setattr(runner, "run_setting", spy)
