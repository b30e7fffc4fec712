"""Train one VB-Com policy (vision, blind or noisy perceptive) with its velocity and return estimators.

    python train.py --robot g1 --policy vision [--terrain parkour] [--num-envs 4096] [--max-iterations 3000]
                    [--device cpu|cuda] [--seed 1] [--run-dir runs/g1_vision] [--resume CKPT | --init-from CKPT]
                    [--set train.estimators.switch_period=5 --set env.terrain.num_rows=4 ...]

The configuration is composed from cfg/ (env/base + terrain/<t> + robot/<r> + train/base + policy/<p>),
`--set` overrides are applied to the resolved dict and the result is validated again (an unknown key
is an error naming it); the resolved configuration is saved as <run dir>/config.yaml and inside every
checkpoint. The console shows a short header and one compact line per iteration (the full block every
--full-log-every iterations, or always with --verbose). Every input is checked before any work: a bad
one ends with one line `train.py: error: ...` and exit status 2 (--debug or VBCOM_DEBUG=1 for the
traceback). `--max-iterations` counts iterations of this call (a resumed run continues its iteration
count from the checkpoint). `--init-from` starts a new run (iteration 0, fresh optimisers) from another
run's weights, of the same policy type or of one with the same observations: the Noisy Perceptive
baseline fine-tuned from the vision policy (`--policy noisy --init-from runs/g1_vision/model_N.pt`)
learns the noise curriculum without first relearning to walk. A blind run may start from a perceptive
policy (`--policy blind --init-from checkpoints/g1/vision.pt`): its terrain latent of flat ground is folded
into the blind actor's first layer (vbcom.blind_init), so the blind policy starts by walking as the vision
policy does on flat ground; a vision run may start from a blind policy (`--policy vision --init-from
runs/g1_blind/model_N.pt`): zero weights for the terrain latent (vbcom.vision_init), so it starts acting as
the blind policy and learns what the heightmap adds. `--action-std` restarts the action noise
of a resumed or initialised run (recorded in its checkpoints' meta; the model card lists the restarts).
`--estimators-only 1,5,50,100,mc --init-from CKPT` trains no policy: fresh return estimators, one per
variant (switch period T, or the Monte-Carlo target), on the rollouts of the frozen trained policy CKPT,
on that policy's own configuration (its rewards and terrain; --set still applies), for the paper's
return-estimator ablation (vbcom.estimator_variants); each save also writes <run dir>/variants/<slug>.pt
for `play.py --ablation period`; `--resume` continues such a run (with the same --estimators-only). With
`--set train.handover.partner=OTHER.pt` the other policy drives stretches of the episodes and the estimators
learn the frozen policy's return from the states it is handed (vbcom.estimator_variants).
Multi-process: `torchrun --nproc_per_node K train.py ...` (gloo on CPU, nccl with --device cuda); every
process owns its own batch of --num-envs robots.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

import robots  # light (YAML and numpy): torch is imported only after every check
from vbcom.cli import ArgumentParser, check_creatable_dir, run_cli
from robots.configclass import ConfigError
from vbcom.config import POLICY_TYPES

REPO_ROOT = Path(__file__).resolve().parent


def _int_at_least(minimum: int):
    """An argparse `type`: an integer >= `minimum`; the error names the value and the bound."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got '{text}'") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {value}")
        return value

    return parse


_positive_int, _non_negative_int = _int_at_least(1), _int_at_least(0)


def _positive_float(text: str) -> float:
    """An argparse `type`: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got '{text}'") from None
    if not 0.0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {value:g}")
    return value


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = ArgumentParser(prog="train.py", description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--robot", required=True, choices=robots.available())
    p.add_argument("--policy", required=True, choices=POLICY_TYPES)
    p.add_argument("--terrain", default="parkour", help="cfg/terrain/<name>.yaml (parkour, flat)")
    p.add_argument("--num-envs", type=_positive_int, default=None, help="robots per process (default: run.num_envs)")
    p.add_argument("--max-iterations", type=_positive_int, default=None,
                   help="iterations of this call (train.max_iterations)")
    p.add_argument("--device", default=None, choices=["cpu", "cuda"], help="default: run.device (cpu)")
    p.add_argument("--seed", type=_non_negative_int, default=None, help="default: run.seed; rank r of torchrun adds r")
    p.add_argument("--run-dir", default=None, help="output folder (default runs/<robot>_<policy>_<time>)")
    p.add_argument("--resume", default=None, help="checkpoint to continue from (models, optimisers, iteration)")
    p.add_argument("--init-from", default=None, metavar="CKPT",
                   help="start from another run's weights (iteration 0, fresh optimisers); vision -> noisy, "
                        "vision or noisy -> blind (folded), blind -> vision (unfolded) allowed")
    p.add_argument("--action-std", type=_positive_float, default=None, metavar="STD",
                   help="start this call's Gaussian action noise at STD (after --resume/--init-from, which keep the "
                        "learnt one; a new run starts at policy.init_noise_std)")
    p.add_argument("--estimators-only", default=None, metavar="VARIANTS",
                   help="train only return-estimator variants on a frozen policy (--init-from it), e.g. 1,5,50,100,mc: "
                        "periods T and mc (Monte-Carlo over train.estimators.switch_period) or mcT")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override any resolved key, e.g. --set train.precision=bf16 (repeatable)")
    p.add_argument("--verbose", action="store_true", help="print rsl-rl's full block every iteration")
    p.add_argument("--full-log-every", type=_positive_int, default=50, metavar="N",
                   help="print the full block every N iterations, one compact line otherwise (default 50)")
    p.add_argument("--debug", action="store_true", help="show tracebacks (also: VBCOM_DEBUG=1)")
    return p.parse_args(argv)


def resolve(args: argparse.Namespace, base: dict | None = None) -> dict:
    """The validated, resolved experiment dict of the command line: composed from cfg/, or, with `base` (a
    checkpoint's configuration, --estimators-only), that configuration with the command line's settings."""
    from vbcom.config import compose, recompose

    run = {k: v for k, v in {"num_envs": args.num_envs, "device": args.device, "seed": args.seed,
                             "run_dir": args.run_dir}.items() if v is not None}
    overrides = list(args.overrides)
    if args.max_iterations is not None:
        overrides.append(f"train.max_iterations={args.max_iterations}")
    if base is None:
        return _validated(lambda given: compose(args.robot, args.policy, args.terrain, run=run, overrides=given),
                          overrides, args, source=None)
    for name, given in (("robot", args.robot), ("terrain", args.terrain)):
        if base["run"][name] != given:
            raise ValueError(f"--{name} {given}: the policy given to --estimators-only was trained with "
                             f"--{name} {base['run'][name]}, and its estimators train on its own task")
    run = {"run_dir": None, **run}  # never the source's own run folder
    return _validated(lambda given: recompose(base, run, given), overrides, args,
                      source="the checkpoint's configuration")


def _validated(build, overrides: list[str], args: argparse.Namespace, source: str | None) -> dict:
    """build(overrides), validated in every section. When it is invalid, the error names the first override
    after which build(overrides[:k]) is (or `source`, when build([]) already is) rather than a section only.
    An unknown key fails in build itself, whose error names its --set already."""
    from vbcom.config import experiment_from_dict

    resolved = build(overrides)
    try:
        experiment_from_dict(resolved, "configuration after --set")
        return resolved
    except ConfigError:
        for k in range(len(overrides) + 1):
            try:
                experiment_from_dict(build(overrides[:k]), "configuration")
            except ConfigError as inner:
                reason = str(inner).removeprefix("configuration: ")
                if k == 0:
                    if source is None:
                        raise
                    raise ConfigError(f"{source}: {reason}") from None
                option = (f"--set {overrides[k - 1]}" if k - 1 < len(args.overrides)
                          else f"--max-iterations {args.max_iterations}")
                raise ConfigError(f"{option}: {reason}") from None
        raise


def header(exp, run_dir: Path, resume: str | None, init_from: str | None = None) -> str:
    """The few lines a person needs before iteration 0 (the whole configuration is in config.yaml)."""
    lines = [f"VB-Com training: robot {exp.run.robot}, policy {exp.policy.type}, terrain {exp.run.terrain}, "
             f"{exp.run.num_envs} envs, device {exp.run.device}, precision {exp.train.precision}, "
             f"{exp.train.max_iterations} iterations, seed {exp.run.seed}",
             f"run folder: {run_dir} (resolved configuration: {run_dir / 'config.yaml'})"]
    if resume:
        lines.append(f"resuming from {resume}")
    if init_from:
        lines.append(f"initialised from the weights of {init_from}")
    return "\n".join(lines)


def validate(args: argparse.Namespace) -> tuple[dict, object, Path, dict | None]:
    """Every check that needs no environment: configuration, device, run folder, resume checkpoint."""
    from vbcom.config import experiment_from_dict

    source = _estimators_source(args) if args.estimators_only is not None else None
    resolved = resolve(args, source["config"] if source is not None else None)
    exp = experiment_from_dict(resolved)
    args.variants = _variants(args, exp, source) if source is not None else None
    if exp.train.handover.enabled:
        from vbcom.handover import check_partner

        check_partner(exp.train.handover.partner, exp.run.robot, exp.env.heightmap_enabled)
    if exp.run.device.startswith("cuda"):
        import torch

        if not torch.cuda.is_available():
            raise ValueError(f"--device {exp.run.device}: CUDA is not available on this machine "
                             f"(torch {torch.__version__}); use --device cpu")
    kind = f"{exp.policy.type}_estimators" if source is not None else exp.policy.type
    run_dir = Path(exp.run.run_dir or REPO_ROOT / "runs" / f"{exp.run.robot}_{kind}_{time.strftime('%Y%m%d-%H%M%S')}")
    check_creatable_dir(run_dir, "--run-dir")
    resume = None
    if args.resume and args.init_from:
        raise ValueError("--resume and --init-from exclude each other: --resume continues a run (its iteration "
                         "count and optimisers), --init-from starts a new one from another run's weights")
    given = args.resume or args.init_from
    if given:
        from vbcom.checkpoint import check_init_source, check_kind, check_networks, load_checkpoint

        from vbcom.estimator_variants import VARIANTS_KEY

        ckpt = source if source is not None else load_checkpoint(given)
        if args.resume and VARIANTS_KEY in ckpt and source is None:
            raise ValueError(f"--resume {given}: a checkpoint of a --estimators-only run (it trained no policy); "
                             f"continue it with --estimators-only {_variant_list(ckpt)}")
        # --resume: the same robot and policy type; --init-from: also a type with the same observations
        (check_kind if args.resume else check_init_source)(ckpt, exp.run.robot, exp.policy.type, given)
        check_networks(ckpt, resolved["policy"], given)
        resume = ckpt if args.resume else None
    resolved["run"]["run_dir"] = str(run_dir)
    return resolved, exp, run_dir, resume


def _estimators_source(args: argparse.Namespace) -> dict:
    """The checkpoint an --estimators-only run starts from (--init-from: a trained policy) or continues (--resume)."""
    from vbcom.checkpoint import check_kind, load_checkpoint
    from vbcom.estimator_variants import VARIANTS_KEY

    if args.action_std is not None:
        raise ValueError("--action-std with --estimators-only: the frozen policy acts with the action noise it learnt; "
                         "drop --action-std")
    given = args.init_from or args.resume
    if given is None or (args.init_from and args.resume):
        raise ValueError("--estimators-only needs one of --init-from CKPT (the trained policy whose return-estimator "
                         "variants to train) or --resume CKPT (a checkpoint of such a run)")
    ckpt = load_checkpoint(given)
    check_kind(ckpt, args.robot, args.policy, given)  # the policy itself: same robot, same type
    if args.init_from and VARIANTS_KEY in ckpt:
        raise ValueError(f"--init-from {given}: a checkpoint of a --estimators-only run; --resume it, or --init-from "
                         f"the trained policy it froze")
    if args.resume and VARIANTS_KEY not in ckpt:
        raise ValueError(f"--resume {given} --estimators-only: a policy-training checkpoint; start the variants' run "
                         f"with --init-from {given}")
    return ckpt


def _variant_list(ckpt: dict) -> str:
    from vbcom.estimator_variants import VARIANTS_KEY

    return ",".join(str(p) if t == "td_lambda" else f"mc{p}" for t, p in ckpt[VARIANTS_KEY])


def _variants(args: argparse.Namespace, exp, source: dict) -> list:
    """The parsed --estimators-only list; a resumed run must name the variants it trained."""
    from vbcom.estimator_variants import VARIANTS_KEY, EstimatorVariant, parse_variants

    variants = parse_variants(args.estimators_only, exp.train.estimators.switch_period)
    if args.resume:
        stored = [EstimatorVariant(t, p) for t, p in source[VARIANTS_KEY]]
        if stored != variants:
            raise ValueError(f"--estimators-only {args.estimators_only}: {args.resume} trained "
                             f"{_variant_list(source)}; resume it with --estimators-only {_variant_list(source)}")
    return variants


def main(argv: list[str] | None = None) -> Path:
    """Train; returns the path of the last checkpoint written (its folder is the run folder)."""
    import yaml

    args = parse_args(argv)
    from vbcom.update_threads import prefer_passive_openmp

    # before torch loads OpenMP (vbcom/update_threads.py): validate() loads torch for --resume/--init-from
    openmp = prefer_passive_openmp()
    resolved, exp, run_dir, resume = validate(args)
    import torch

    from envs.parkour_env import ParkourEnv
    from vbcom.distributed import device_for_rank, dist_info
    from vbcom.runner import VBComRunner

    info = dist_info()
    device = device_for_rank(exp.run.device)
    created = info.is_main and not run_dir.exists()
    try:
        if info.is_main:
            run_dir.mkdir(parents=True, exist_ok=True)
            (run_dir / "config.yaml").write_text(yaml.safe_dump(resolved, sort_keys=False))
            print(header(exp, run_dir, args.resume, args.init_from), flush=True)
        seed = exp.run.seed + info.global_rank  # each process its own robots and noise
        torch.manual_seed(seed)
        env = ParkourEnv(exp.env, exp.robot, exp.run.num_envs, device=device, seed=seed)
        if info.is_main:
            print(f"simulation: {env.backend.describe()}; learning on {device}", flush=True)
        kwargs = dict(log_dir=run_dir if info.is_main else None, device=device, verbose=args.verbose,
                      full_log_every=args.full_log_every)
        if args.variants:
            from vbcom.estimator_runner import EstimatorRunner

            runner = EstimatorRunner(env, resolved, args.variants, **kwargs)
        else:
            runner = VBComRunner(env, resolved, **kwargs)
        if info.is_main:
            print(f"precision: {runner.precision[0]} ({runner.precision[1]}); update on "
                  f"{runner.alg.thread_chooser.describe()} ({openmp}), physics on {exp.env.sim.num_threads} thread(s)",
                  flush=True)
        if resume is not None:
            from vbcom.checkpoint import has_optimizers

            runner.load(args.resume)
            how = ("" if has_optimizers(resume) else " from a slim checkpoint (no optimiser state): fresh "
                   f"optimisers, learning rate {runner.alg.learning_rate:g}")
            print(f"resumed at iteration {runner.current_learning_iteration}{how}", flush=True)
        if args.init_from is not None and args.variants:
            src = runner.freeze_from(args.init_from)
            start = "fresh" if src["variant_init"] == "fresh" else "each from the policy's own estimator"
            print(f"return-estimator variants {', '.join(v.label for v in args.variants)} ({start}) on the rollouts of "
                  f"{src['path']} ({src['iterations']} iterations), frozen: no policy, critic or velocity-estimator "
                  f"update; variant files in {run_dir / 'variants'}", flush=True)
        elif args.init_from is not None:
            src = runner.init_from(args.init_from)
            from vbcom.blind_init import fold_note

            print(f"initialised from {src['path']} ({src['policy_type']} policy, {src['iterations']} iterations"
                  f"{fold_note(src)}): fresh optimisers, learning rate {runner.alg.learning_rate:g}, iteration 0", flush=True)
        if args.action_std is not None:
            runner.set_action_std(args.action_std)
            print(f"action noise std set to {args.action_std:g} for every joint", flush=True)
    except BaseException:
        if created:  # nothing was trained: leave no half-made run folder behind
            shutil.rmtree(run_dir, ignore_errors=True)
        raise
    runner.learn(exp.train.max_iterations, init_at_random_ep_len=True)
    env.close()
    return runner.last_checkpoint() if info.is_main else run_dir


if __name__ == "__main__":
    run_cli("train.py", main, sys.argv[1:])
