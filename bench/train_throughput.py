"""Training throughput: samples/s of a full PPO iteration (collection + update), configurations side by side.

  python bench/train_throughput.py [--robot g1] [--policy vision] [--terrain parkour] [--num-envs 1024]
      [--steps 24] [--threads 2] [--iterations 3] [--warmup 1]
      [--configs default 1t 2t f32-1t bf16-1t before before-f32-1t before-bf16-1t] [--set train.estimators.num_learning_epochs=2 ...]

One env and one runner per configuration (CONFIGS: today's defaults, the defaults before issue 10 --
whole terrain colliding in every simulation, bf16, update on every core -- and its explicit 1-thread
variants; 1t and 2t: today's defaults with a fixed update thread count, against `auto` in default,
which spends its first updates probing: a warm-up on 1 thread, one on 1 and one on every core, then the
faster, so give it --warmup 3 to time its choice), the same calls as OnPolicyRunner.learn (act / env.step / process_env_step for `--steps` steps,
compute_returns, update), timed separately: collection, learning (and the estimators' share of it),
total; the configurations take turns within every iteration, so a busy machine slows all of them alike.
Collection runs on the env's torch threads (env.torch_threads, 1), the update on train.update_threads.
Env-only samples/s (random actions, no policy) of each configuration's env is measured after them.
Medians over `--iterations` after `--warmup`. Not a test: prints figures.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from vbcom.update_threads import prefer_passive_openmp  # noqa: E402

OPENMP = prefer_passive_openmp("bench/train_throughput.py")  # as train.py does, before torch loads OpenMP
import torch  # noqa: E402

from vbcom.config import compose, experiment_from_dict  # noqa: E402
from vbcom.runner import VBComRunner  # noqa: E402
from vbcom.precision import cpu_model  # noqa: E402


# --configs: named settings measured side by side (each its own env: the terrain collision differs)
CONFIGS = {
    "default": [],  # today's defaults: per-course terrain collision, precision auto, update threads auto
    "1t": ["train.update_threads=1"],  # today's defaults with a fixed update thread count
    "2t": ["train.update_threads=2"],
    "f32-1t": ["train.precision=float32", "train.update_threads=1"],  # today's terrain, explicit precision:
    "bf16-1t": ["train.precision=bf16", "train.update_threads=1"],  # what auto should choose between
    "before": ["env.terrain.collision=global", "train.precision=bf16", "train.update_threads=0"],  # defaults before issue 10
    "before-f32-1t": ["env.terrain.collision=global", "train.precision=float32", "train.update_threads=1"],
    "before-bf16-1t": ["env.terrain.collision=global", "train.precision=bf16", "train.update_threads=1"],
}


def build(args, config: str, env=None):
    from envs.parkour_env import ParkourEnv

    overrides = [f"train.num_steps_per_env={args.steps}", f"env.sim.num_threads={args.threads}",
                 *CONFIGS[config], *args.overrides]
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
    p.add_argument("--iterations", type=int, default=3)
    p.add_argument("--warmup", type=int, default=1)
    p.add_argument("--configs", nargs="+", default=["default", "before", "before-f32-1t", "before-bf16-1t"],
                   choices=list(CONFIGS))
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--device", default="cpu", help="torch device of env and learning (cuda: add "
                   "--set env.sim.backend=mjwarp for the physics on the GPU too)")
    args = p.parse_args(argv)

    runners, results, envs = {}, {}, {}
    for config in args.configs:
        env, runner = build(args, config)
        runner.alg.train_mode()
        runners[config] = (env, runner, time_estimators(runner.alg), [env.get_observations()], [], [])
    for i in range(args.warmup + args.iterations):  # interleaved: every configuration in every iteration
        for config, (env, runner, _, obs, collect, learn) in runners.items():
            obs[0], c, l = one_iteration(runner, obs[0])
            if i >= args.warmup:
                collect.append(c)
                learn.append(l)
    for config, (env, runner, est, _, collect, learn) in runners.items():
        chooser = runner.alg.thread_chooser
        threads = f"auto:{chooser.threads}" if chooser.auto else str(chooser.threads)
        results[config] = (statistics.median(collect), statistics.median(learn), statistics.median(est[args.warmup:]),
                           runner.precision[0], threads, env.cfg.terrain.collision)
        envs[config] = env_only(env, args.steps)

    samples = args.num_envs * args.steps
    print(f"{cpu_model()}; {args.robot} {args.policy} on {args.terrain}: {args.num_envs} envs x {args.steps} steps = "
          f"{samples} samples/iteration, {args.threads} physics threads, median of {args.iterations}, configurations "
          f"interleaved, {OPENMP}" + (f", --set {' '.join(args.overrides)}" if args.overrides else ""))
    print(f"{'config':>15} {'collision':>9} {'precision':>9} {'upd thr':>7} {'env-only/s':>10} {'collect s':>9} "
          f"{'learn s':>8} {'(estim.)':>8} {'samples/s':>9} {'vs env':>6} {'vs before':>9}")
    base = results.get("before")
    for config, (c, l, e, prec, thr, coll) in results.items():
        sps = samples / (c + l)
        rel = f"{sps / (samples / (base[0] + base[1])):9.2f}" if base else f"{'-':>9}"
        print(f"{config:>15} {coll:>9} {prec:>9} {thr:>7} {envs[config]:>10,.0f} {c:>9.2f} {l:>8.2f} {e:>8.2f} "
              f"{sps:>9,.0f} {sps / envs[config]:>6.2f} {rel}")
    for env, *_ in runners.values():
        env.close()


if __name__ == "__main__":
    main()
