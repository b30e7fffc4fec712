"""Training throughput: samples/s of a full PPO iteration (collection + update), float32 vs bf16 side by side.

  python bench/train_throughput.py [--robot g1] [--policy vision] [--terrain parkour] [--num-envs 1024]
      [--steps 24] [--threads 2] [--update-threads 0] [--iterations 3] [--warmup 1]
      [--precisions float32 bf16] [--set train.estimators.num_learning_epochs=2 ...]

One env (cfg/env/base.yaml, the paper's networks from cfg/policy/<p>.yaml), one runner per precision,
the same calls as OnPolicyRunner.learn (act / env.step / process_env_step for `--steps` steps,
compute_returns, update), timed separately: collection, learning (and the estimators' share of it), total.
Collection runs on the env's torch threads (env.torch_threads, 1), the update on train.update_threads. Env-only samples/s (random
actions, no policy) is measured in the same run for the SPEC target "a full iteration at least half
the env-only samples/s". Medians over `--iterations` after `--warmup`. Not a test: prints figures.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from vbcom.config import compose, experiment_from_dict  # noqa: E402
from vbcom.runner import VBComRunner  # noqa: E402


def build(args, precision: str, env=None):
    from envs.parkour_env import ParkourEnv

    overrides = [f"train.num_steps_per_env={args.steps}", f"train.precision={precision}",
                 f"env.sim.num_threads={args.threads}", f"train.update_threads={args.update_threads}",
                 *args.overrides]
    resolved = compose(args.robot, args.policy, args.terrain, run={"num_envs": args.num_envs}, overrides=overrides)
    exp = experiment_from_dict(resolved)
    if env is None:
        env = ParkourEnv(exp.env, exp.robot, args.num_envs, device=args.device, seed=0)
    return env, VBComRunner(env, resolved, log_dir=None, device=args.device)


def time_estimators(alg) -> list[float]:
    """Wrap alg.update_estimators to record its wall time per call (the estimators' share of the update)."""
    times: list[float] = []
    inner = alg.update_estimators

    def timed():
        t0 = time.perf_counter()
        out = inner()
        times.append(time.perf_counter() - t0)
        return out

    alg.update_estimators = timed
    return times


def one_iteration(runner: VBComRunner, obs):
    alg, env = runner.alg, runner.env
    t0 = time.perf_counter()
    with torch.inference_mode():
        for _ in range(runner.cfg["num_steps_per_env"]):
            actions = alg.act(obs)
            obs, rewards, dones, extras = env.step(actions)
            alg.process_env_step(obs, rewards, dones, extras)
        alg.compute_returns(obs)
    t1 = time.perf_counter()
    alg.update()
    t2 = time.perf_counter()
    return obs, t1 - t0, t2 - t1


def env_only(env, steps: int) -> float:
    actions = torch.zeros(env.num_envs, env.num_actions)
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(actions.uniform_(-1.0, 1.0))
    return env.num_envs * steps / (time.perf_counter() - t0)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robot", default="g1")
    p.add_argument("--policy", default="vision", choices=["vision", "blind", "noisy"])
    p.add_argument("--terrain", default="parkour")
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--steps", type=int, default=24)
    p.add_argument("--threads", type=int, default=2, help="physics threads")
    p.add_argument("--update-threads", type=int, default=0, help="torch threads of the update (0: all cores)")
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--precisions", nargs="+", default=["float32", "bf16"], choices=["float32", "bf16"])
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--device", default="cpu", help="torch device of env and learning (cuda: add "
                   "--set env.sim.backend=mjwarp for the physics on the GPU too)")
    args = p.parse_args(argv)

    env, runner = None, None
    results = {}
    for precision in args.precisions:
        env, runner = build(args, precision, env)
        runner.alg.train_mode()
        estimator_times = time_estimators(runner.alg)
        obs = env.get_observations()
        collect, learn = [], []
        for i in range(args.warmup + args.iterations):
            obs, c, l = one_iteration(runner, obs)
            if i >= args.warmup:
                collect.append(c)
                learn.append(l)
        results[precision] = (statistics.median(collect), statistics.median(learn),
                              statistics.median(estimator_times[args.warmup:]))
    env_sps = env_only(env, args.steps)

    samples = args.num_envs * args.steps
    print(f"{args.robot} {args.policy} on {args.terrain}: {args.num_envs} envs x {args.steps} steps = {samples} "
          f"samples/iteration, {args.threads} physics threads, update on {runner.alg.update_threads} torch threads, "
          f"median of {args.iterations}" + (f", --set {' '.join(args.overrides)}" if args.overrides else ""))
    print(f"env only (random actions): {env_sps:,.0f} samples/s")
    print(f"{'precision':>10} {'collect s':>10} {'learn s':>9} {'(estim. s)':>10} {'total s':>8} {'samples/s':>10} "
          f"{'learn %':>8} {'vs env':>7}")
    for precision, (c, l, e) in results.items():
        sps = samples / (c + l)
        print(f"{precision:>10} {c:>10.2f} {l:>9.2f} {e:>10.2f} {c + l:>8.2f} {sps:>10,.0f} {100 * l / (c + l):>7.0f}% "
              f"{sps / env_sps:>7.2f}")
    env.close()


if __name__ == "__main__":
    main()
