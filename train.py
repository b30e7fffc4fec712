"""Train one VB-Com policy (vision, blind or noisy perceptive) with its velocity and return estimators.

    python train.py --robot g1 --policy vision [--terrain parkour] [--num-envs 4096] [--max-iterations 3000]
                    [--device cpu|cuda] [--seed 1] [--run-dir runs/g1_vision] [--resume CKPT]
                    [--set train.estimators.switch_period=5 --set env.terrain.num_rows=4 ...]

The configuration is composed from cfg/ (env/base + terrain/<t> + robot/<r> + train/base + policy/<p>),
`--set` overrides are applied to the resolved dict and the result is validated again (an unknown key
is an error naming it); the resolved configuration is printed and saved as <run dir>/config.yaml and
inside every checkpoint. `--max-iterations` counts iterations of this call (a resumed run continues
its iteration count from the checkpoint). Multi-process: `torchrun --nproc_per_node K train.py ...`
(gloo on CPU, nccl with --device cuda); every process owns its own batch of --num-envs robots.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch
import yaml

from robots.configclass import ConfigError
from vbcom.config import POLICY_TYPES, compose, experiment_from_dict
from vbcom.distributed import device_for_rank, dist_info

REPO_ROOT = Path(__file__).resolve().parent


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    import robots

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--robot", required=True, choices=robots.available())
    p.add_argument("--policy", required=True, choices=POLICY_TYPES)
    p.add_argument("--terrain", default="parkour", help="cfg/terrain/<name>.yaml (parkour, flat)")
    p.add_argument("--num-envs", type=int, default=None, help="robots per process (default: run.num_envs)")
    p.add_argument("--max-iterations", type=int, default=None, help="iterations of this call (train.max_iterations)")
    p.add_argument("--device", default=None, choices=["cpu", "cuda"], help="default: run.device (cpu)")
    p.add_argument("--seed", type=int, default=None, help="default: run.seed; rank r of torchrun adds r")
    p.add_argument("--run-dir", default=None, help="output folder (default runs/<robot>_<policy>_<time>)")
    p.add_argument("--resume", default=None, help="checkpoint to continue from (models, optimisers, iteration)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override any resolved key, e.g. --set train.precision=bf16 (repeatable)")
    return p.parse_args(argv)


def resolve(args: argparse.Namespace) -> dict:
    """The validated, resolved experiment dict of the command line."""
    run = {k: v for k, v in {"num_envs": args.num_envs, "device": args.device, "seed": args.seed,
                             "run_dir": args.run_dir}.items() if v is not None}
    overrides = list(args.overrides)
    if args.max_iterations is not None:
        overrides.append(f"train.max_iterations={args.max_iterations}")
    resolved = compose(args.robot, args.policy, args.terrain, run=run, overrides=overrides)
    experiment_from_dict(resolved, "configuration after --set")  # re-validate every section
    return resolved


def main(argv: list[str] | None = None) -> Path:
    """Train; returns the path of the last checkpoint written (its folder is the run folder)."""
    from envs.parkour_env import ParkourEnv
    from vbcom.runner import VBComRunner

    args = parse_args(argv)
    resolved = resolve(args)
    exp = experiment_from_dict(resolved)
    info = dist_info()
    device = device_for_rank(exp.run.device)
    run_dir = Path(exp.run.run_dir or REPO_ROOT / "runs" / f"{exp.run.robot}_{exp.policy.type}_{time.strftime('%Y%m%d-%H%M%S')}")
    resolved["run"]["run_dir"] = str(run_dir)
    if info.is_main:
        print(yaml.safe_dump(resolved, sort_keys=False), flush=True)
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "config.yaml").write_text(yaml.safe_dump(resolved, sort_keys=False))

    seed = exp.run.seed + info.global_rank  # each process its own robots and noise
    torch.manual_seed(seed)
    env = ParkourEnv(exp.env, exp.robot, exp.run.num_envs, device=device, seed=seed)
    if info.is_main:
        print(f"simulation: {env.backend.describe()}; learning on {device}", flush=True)
    runner = VBComRunner(env, resolved, log_dir=run_dir if info.is_main else None, device=device)
    if info.is_main:
        print(f"precision: {runner.precision[0]} ({runner.precision[1]}); update on {runner.alg.update_threads} "
              f"torch thread(s), physics on {exp.env.sim.num_threads} thread(s)", flush=True)
    if args.resume:
        runner.load(args.resume)
        print(f"resumed from {args.resume} at iteration {runner.current_learning_iteration}", flush=True)
    runner.learn(exp.train.max_iterations, init_at_random_ep_len=True)
    env.close()
    return runner.last_checkpoint() if info.is_main else run_dir


if __name__ == "__main__":
    try:
        main(sys.argv[1:])
    except ConfigError as err:
        sys.exit(f"configuration error: {err}")
