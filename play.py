"""Evaluate VB-Com and its baselines under perception deficiency (the paper's protocol), or run an ablation.

    python play.py --vision VISION.pt --blind BLIND.pt [--noisy NOISY.pt] [--cfg cfg/eval/paper.yaml]
                   [--methods vbcom,vision,blind,noisy] [--noise gaussian,forward,lateral,floating,zero]
                   [--levels 0,0.3,0.7,1.0] [--terrains gap,hurdle,obstacle] [--repeats 3] [--episodes 10]
                   [--out runs/eval] [--seed 0] [--ablation alpha|period] [--variant "RE(50)=V.pt,B.pt" ...]
                   [--late-obstacle STEP] [--hold both|blind] [--period STEPS] [--confirm STEPS]
                   [--return-margin M] [--backoff F]
                   [--export vbcom.pt]
                   [--calibrate-guard [--write]] [--return-accuracy] [--terrain-levels 0,0.33,0.67,1]

Without --vision/--blind/--noisy it evaluates the shipped checkpoints/<--robot>/{vision,blind,noisy}.pt (ship.py).
Writes table.md (the paper's Table I layout, or an ablation table, or with --terrain-levels goals and
collisions against terrain level), results.json, results.csv and figures/*.png into --out. A seed makes a
run repeatable. `play.main(argv)` is the same from Python.
Every input (options, protocol file, output paths, checkpoints) is checked before any evaluation: a bad
one ends with one line `play.py: error: ...` and exit status 2 (--debug or VBCOM_DEBUG=1: traceback).
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
import warnings
from pathlib import Path

from vbcom.cli import ArgumentParser, check_creatable_dir, check_creatable_file, check_readable_file, run_cli

REPO = Path(__file__).resolve().parent
DEFAULT_CFG = REPO / "cfg" / "eval" / "paper.yaml"
SHIPPED_DIR = REPO / "checkpoints"  # <robot>/{vision,blind,noisy}.pt, written by ship.py
ROLES = ("vision", "blind", "noisy")


def _list(text, cast=str, option: str = ""):
    if text is None:
        return None
    items = [x.strip() for x in text.split(",") if x.strip()]
    try:
        return [cast(x) for x in items]
    except ValueError:
        raise ValueError(f"{option} '{text}': expected a comma list of numbers, e.g. 0,0.3,1.0") from None


def _variant(text: str) -> tuple[str, str, str]:
    if "=" not in text or "," not in text.split("=", 1)[1]:
        raise argparse.ArgumentTypeError(f"--variant must look like LABEL=VISION.pt,BLIND.pt, got '{text}'")
    label, paths = text.split("=", 1)
    vision, blind = paths.split(",", 1)
    return label, vision, blind


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="play.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--vision", help="vision policy checkpoint (none of --vision/--blind/--noisy: the shipped "
                   "checkpoints/<robot>/*.pt)")
    p.add_argument("--blind", help="blind policy checkpoint")
    p.add_argument("--noisy", help="Noisy Perceptive baseline checkpoint")
    p.add_argument("--robot", default="g1", help="whose shipped checkpoints to load when no path is given (g1)")
    p.add_argument("--cfg", default=str(DEFAULT_CFG), help="evaluation protocol YAML (cfg/eval/*.yaml)")
    p.add_argument("--methods", help="comma list of vbcom, vision, blind, noisy, alternating (a control: vision "
                   "and blind handed over every --period steps)")
    p.add_argument("--noise", help="comma list of noise types")
    p.add_argument("--levels", help="comma list of noise levels in [0, 1]")
    p.add_argument("--terrains", help="comma list of gap, hurdle, obstacle, flat")
    p.add_argument("--terrain-levels", help="comma list of terrain levels in [0, 1]: the protocol at each "
                   "(nearest terrain row), goals against level (vbcom/evaluation/level_sweep.py)")
    p.add_argument("--repeats", type=int)
    p.add_argument("--episodes", type=int, help="episodes per setting (= num_envs of the batch)")
    p.add_argument("--max-episode-s", type=float, help="episode length override, s")
    p.add_argument("--seed", type=int)
    p.add_argument("--threads", type=int, help="MuJoCo threads of the evaluation env (default: the protocol's "
                   "physics_threads, else the checkpoint's env.sim.num_threads)")
    p.add_argument("--ablation", choices=["none", "alpha", "period"])
    p.add_argument("--variant", action="append", type=_variant, default=[],
                   help="period ablation: LABEL=VISION.pt,BLIND.pt (repeatable), e.g. RE(5)=v5.pt,b5.pt")
    p.add_argument("--late-obstacle", type=int, metavar="STEP", help="drop an obstacle ahead of every robot at STEP")
    p.add_argument("--alpha", type=float, help="VB-Com threshold alpha (default 0.5)")
    p.add_argument("--no-threshold", action="store_true", help="VB-Com without G_th")
    p.add_argument("--max-joint-speed", type=float, help="VB-Com joint-speed guard, rad/s")
    p.add_argument("--hold", choices=["both", "blind"], help="which switches hold for the period T: both "
                   "(default) or only a switch to blind (vbcom/switching.py)")
    p.add_argument("--period", type=int, metavar="STEPS", help="steps a VB-Com switch holds, and the phase of "
                   "the alternating control (default: the estimators' period T stored in the vision checkpoint, "
                   "50 steps = 1 s for the shipped files)")
    p.add_argument("--confirm", type=int, metavar="STEPS", help="steps in a row the other policy must be wanted "
                   "before a VB-Com switch (default 1: the paper's rule; not in the paper, vbcom/switching.py)")
    p.add_argument("--return-margin", type=float, metavar="M", help="VB-Com goes back from blind to vision only if "
                   "smoothed G_v > G_b + M (default 0: the paper's rule; not in the paper, vbcom/switching.py)")
    p.add_argument("--backoff", type=float, metavar="F", help="the k-th VB-Com switch to blind of an episode holds "
                   "period * F**k steps (default 1: the paper's rule; not in the paper, vbcom/switching.py)")
    p.add_argument("--out", default="runs/eval", help="output folder")
    p.add_argument("--title", default="VB-Com evaluation", help="heading of table.md")
    p.add_argument("--note", default="", help="a line added under the table heading and every figure")
    p.add_argument("--export", help="also write the composite (vision + blind) as one TorchScript file here")
    p.add_argument("--export-batch", type=int, default=1, metavar="N",
                   help="robots the exported composite runs at once (its switching state is per robot; default 1); "
                        "the file records it with the input sizes (vbcom.export.exported_meta)")
    p.add_argument("--video", metavar="PATH", help="also write an MP4 or GIF of a few robots of one setting "
                   "(the first method, terrain and noise type at the highest level), labelled with the acting policy")
    p.add_argument("--video-robots", type=int, default=3, metavar="K", help="robots side by side in --video (3)")
    p.add_argument("--calibrate-guard", action="store_true",
                   help="measure the joint-speed guard (99th percentile of the vision policy's per-step largest "
                        "joint speed on the evaluation terrains, clean perception) and exit")
    p.add_argument("--write", action="store_true", help="with --calibrate-guard: store the value in the vision "
                   "checkpoint's meta, where VBComPolicy finds it by default")
    p.add_argument("--return-accuracy", action="store_true",
                   help="measure how well each given policy's return estimator predicts the return it then collects "
                        "(alone, the protocol's terrains and level; clean perception, or with --noise / --levels "
                        "each of the protocol's noises and levels; vbcom/evaluation/return_accuracy.py) and exit")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--debug", action="store_true", help="show tracebacks (also: VBCOM_DEBUG=1)")
    return p


def _use_shipped(args) -> dict:
    """No --vision/--blind/--noisy/--variant: the shipped checkpoints of --robot that exist (role -> path)."""
    if any(getattr(args, role) for role in ROLES) or args.variant:
        return {}
    folder = SHIPPED_DIR / args.robot
    found = {role: folder / f"{role}.pt" for role in ROLES if (folder / f"{role}.pt").is_file()}
    if not found:
        raise ValueError(f"no --vision/--blind/--noisy given and no shipped checkpoints in {folder} (expected "
                         f"{', '.join(r + '.pt' for r in ROLES)}); pass checkpoint paths, or ship them with ship.py")
    for role, path in found.items():
        setattr(args, role, str(path))
    print(f"using the shipped checkpoints: {', '.join(str(p) for p in found.values())}", flush=True)
    return found


def _load_checkpoints(args) -> dict:
    import robots
    from vbcom.checkpoint import load_policy, robot_drift

    shared = {role: load_policy(getattr(args, role)) for role in ("vision", "blind", "noisy") if getattr(args, role)}
    robots_found = {role: lp.robot for role, lp in shared.items()}
    if len(set(robots_found.values())) > 1:
        raise ValueError(f"checkpoints of different robots: {robots_found}; expected one robot for all")
    for role, lp in shared.items():
        drift = robot_drift(lp)
        if drift:
            print(f"note: the {role} checkpoint's robot differs from today's {robots.ROBOTS[lp.robot]} "
                  f"in {', '.join(drift)}; the evaluation uses today's file", flush=True)
    if "vision" in shared and "blind" in shared:
        from vbcom.vbcom_policy import reward_scale_mismatch

        note = reward_scale_mismatch(shared["vision"], shared["blind"])
        if note:  # said once here, in the header; VBComPolicy would warn again for every batch's composite
            print(f"note: {note}", flush=True)  # (the filter lasts for this main() call only)
            warnings.filterwarnings("ignore", message=re.escape(note))
    return shared


# SwitchCfg option -> the play.py flag that sets it (_rule)
RULE_FLAGS = {"alpha": "--alpha/--no-threshold", "max_joint_speed": "--max-joint-speed", "hold": "--hold",
              "period": "--period", "confirm": "--confirm",
              "return_margin": "--return-margin", "backoff": "--backoff"}


def _rule(args) -> dict:
    if args.alpha is not None and not (math.isfinite(args.alpha) and args.alpha >= 0):
        raise ValueError(f"--alpha {args.alpha}: must be a finite number >= 0 (G_th = mean of G_b over the "
                         "window - alpha); --no-threshold runs VB-Com without G_th")
    if args.max_joint_speed is not None and not (math.isfinite(args.max_joint_speed) and args.max_joint_speed > 0):
        raise ValueError(f"--max-joint-speed {args.max_joint_speed}: must be a positive number of rad/s")
    if args.no_threshold and args.alpha is not None:
        raise ValueError("--alpha and --no-threshold contradict each other; give one of them")
    if args.period is not None and args.period < 1:
        raise ValueError(f"--period {args.period}: must be a whole number of env steps >= 1 "
                         "(leave it out for the checkpoint's T)")
    if args.confirm is not None and args.confirm < 1:
        raise ValueError(f"--confirm {args.confirm}: must be a whole number of env steps >= 1 (1: the paper's rule)")
    if args.return_margin is not None and not (math.isfinite(args.return_margin) and args.return_margin >= 0):
        raise ValueError(f"--return-margin {args.return_margin}: must be a finite number >= 0 (0: the paper's rule)")
    if args.backoff is not None and not (math.isfinite(args.backoff) and args.backoff >= 1):
        raise ValueError(f"--backoff {args.backoff}: must be a finite number >= 1 (1: the paper's rule)")
    rule = {"alpha": None} if args.no_threshold else {}  # --alpha with it is refused above
    for key in RULE_FLAGS:  # SwitchCfg options in the flags' order (the "does not use" line names them so)
        if getattr(args, key) is not None:
            rule[key] = getattr(args, key)
    return rule


def method_specs(cfg, args) -> list:
    """The evaluated variants: the configured methods, or the ablation's VB-Com variants."""
    from vbcom.checkpoint import load_policy
    from vbcom.evaluation.methods import MethodSpec

    if args.variant and cfg.ablation != "period":
        raise ValueError("--variant is only used by --ablation period; add --ablation period or drop --variant")
    if cfg.ablation == "alpha":
        return [MethodSpec("vbcom", label="w/o G_th" if a is None else f"alpha = {a}", rule={**_rule(args), "alpha": a})
                for a in cfg.alphas]
    if cfg.ablation == "period":
        if not args.variant:
            raise ValueError("--ablation period needs --variant LABEL=VISION.pt,BLIND.pt (one per trained period "
                             "T in {1, 5, 50, 100} and one for the MC target)")
        if args.period is not None:
            raise ValueError("--period fixes one switch period for every variant, but --ablation period compares "
                             "each variant at its own trained T; drop --period")
        return [MethodSpec("vbcom", label=label, rule=_rule(args),
                           checkpoints={"vision": load_policy(v), "blind": load_policy(b)})
                for label, v, b in args.variant]
    rules = {"vbcom": _rule(args), "alternating": {"period": args.period} if args.period is not None else {}}
    return [MethodSpec(kind, rule=rules.get(kind, {})) for kind in cfg.methods]


def estimator_runs(specs: list) -> dict:
    """policy type -> run folder of the period ablation's variant files written by train.py --estimators-only
    (<run>/variants/<slug>.pt), for the figure of their training losses; variants from elsewhere are skipped."""
    runs = {}
    for spec in specs:
        for role, loaded in spec.checkpoints.items():
            run = Path(loaded.path).resolve().parent.parent
            if "estimator_variant" in (loaded.meta or {}) and any(run.glob("events.out.tfevents.*")):
                runs.setdefault(loaded.policy_type, run)
    return runs


def _env_factory(shared: dict, specs: list, cfg, num_envs: int | None = None):
    """make_env() for the protocol: `num_envs` robots (default: one setting's episodes)."""
    import robots
    from envs.parkour_env import ParkourEnv
    from vbcom.evaluation.runner import eval_env_cfg

    pool = [shared.get(r) for r in ("vision", "noisy", "blind")] + [s.checkpoints.get("vision") for s in specs]
    source = next((lp for lp in pool if lp is not None), None)
    if source is None:
        raise ValueError("no checkpoint given: pass --vision and/or --blind (and --noisy for the noisy baseline)")
    env_cfg = eval_env_cfg(source.cfg, cfg)
    robot = robots.load(source.robot)
    n = cfg.episodes if num_envs is None else num_envs
    return (lambda: ParkourEnv(env_cfg, robot, num_envs=n, device="cpu", seed=cfg.seed)), env_cfg


def main(argv=None) -> dict:
    """Evaluate (or calibrate, export, render); warning filters set on the way end with the call."""
    with warnings.catch_warnings():
        return _main(argv)


def _main(argv=None) -> dict:
    args = build_parser().parse_args(argv)  # before torch and matplotlib load: argument errors are instant

    from vbcom import plots
    from vbcom.evaluation.protocol import load_eval_cfg
    from vbcom.evaluation.report import write_reports
    from vbcom.evaluation.runner import evaluate

    # every check before any work: options, protocol, output paths, checkpoints
    if args.write and not args.calibrate_guard:
        raise ValueError("--write stores the joint-speed guard: use it with --calibrate-guard")
    if args.return_accuracy and args.calibrate_guard:
        raise ValueError("--return-accuracy and --calibrate-guard are separate runs; give one of them")
    measuring = "--calibrate-guard" if args.calibrate_guard else "--return-accuracy" if args.return_accuracy else None
    if measuring:  # it measures and exits: the evaluation's own outputs would never be made
        unused = [flag for flag, given in (("--export", args.export), ("--video", args.video),
                                           ("--ablation", args.ablation not in (None, "none")),
                                           ("--variant", args.variant), ("--late-obstacle", args.late_obstacle is not None),
                                           ("--terrain-levels", args.terrain_levels))
                  if given]
        if unused:
            raise ValueError(f"{measuring} measures and exits, so {', '.join(unused)} would be ignored; "
                             "run the evaluation separately")
    shipped = _use_shipped(args)
    overrides = {"methods": _list(args.methods), "noises": _list(args.noise),
                 "levels": _list(args.levels, float, "--levels"), "terrains": _list(args.terrains),
                 "terrain_levels": _list(args.terrain_levels, float, "--terrain-levels"),
                 "repeats": args.repeats, "episodes": args.episodes, "seed": args.seed, "ablation": args.ablation,
                 "late_obstacle_step": args.late_obstacle, "max_episode_s": args.max_episode_s,
                 "physics_threads": args.threads}
    sources = {"methods": "--methods", "noises": "--noise", "levels": "--levels", "terrains": "--terrains",
               "terrain_levels": "--terrain-levels",
               "repeats": "--repeats", "episodes": "--episodes", "seed": "--seed", "ablation": "--ablation",
               "late_obstacle_step": "--late-obstacle", "max_episode_s": "--max-episode-s",
               "physics_threads": "--threads"}
    cfg = load_eval_cfg(check_readable_file(args.cfg, "--cfg"), overrides, sources)
    # with the shipped files and no --methods: only the methods that are shipped (calibrations use any role)
    if shipped and args.methods is None and not (args.calibrate_guard or args.return_accuracy):
        from vbcom.evaluation.methods import ROLES as METHOD_ROLES

        kept = [m for m in cfg.methods if all(r in shipped for r in METHOD_ROLES[m])]
        if kept != cfg.methods:
            print(f"not shipped: {sorted(set(cfg.methods) - set(kept))}; evaluating {kept}", flush=True)
            cfg = load_eval_cfg(args.cfg, {**overrides, "methods": kept}, sources)
    rule = _rule(args)
    uses_rule = args.export or (not measuring and ("vbcom" in cfg.methods or cfg.ablation != "none"))
    schedule = not measuring and "alternating" in cfg.methods and set(rule) <= {"period"}  # --period only
    if rule and not uses_rule and not schedule:
        rule_flags = [RULE_FLAGS[key] for key in rule]
        raise ValueError(f"{', '.join(rule_flags)} set VB-Com's switching rule, which this run does not use "
                         f"({measuring or 'methods ' + ', '.join(cfg.methods)}); add vbcom to --methods or drop them")
    out = check_creatable_dir(args.out, "--out")
    if args.export:
        check_creatable_file(args.export, "--export")
        if args.export_batch < 1:
            raise ValueError(f"--export-batch {args.export_batch}: must be >= 1 (robots per call)")
        if not (args.vision and args.blind):
            raise ValueError("--export needs --vision and --blind")
    if args.video and cfg.terrain_levels:
        raise ValueError("--video records one setting at one terrain level; run it without --terrain-levels")
    if args.video:
        if Path(args.video).suffix.lower() not in (".mp4", ".gif"):
            raise ValueError(f"--video {args.video}: give a .mp4 or .gif file name")
        check_creatable_file(args.video, "--video")
        if args.video_robots < 1:
            raise ValueError(f"--video-robots {args.video_robots}: must be >= 1")
        from envs.render import render_unavailable_reason

        reason = render_unavailable_reason()
        if reason:
            raise ValueError(f"--video {args.video}: {reason}")
    for role in ("vision", "blind", "noisy"):
        if getattr(args, role):
            check_readable_file(getattr(args, role), f"--{role}")
    shared = _load_checkpoints(args)
    if args.calibrate_guard:
        from vbcom.evaluation.guard import calibrate_guard
        from vbcom.evaluation.runner import batch_size

        make_env, _ = _env_factory(shared, [], cfg, batch_size(cfg))
        result = calibrate_guard(make_env, shared, cfg, out, not args.no_progress)
        print(json.dumps(result, indent=2))
        if args.write:
            from vbcom.shipping import store_guard

            store_guard(args.vision, result)
            print(f"stored max_joint_speed {result['max_joint_speed_p99']:.3f} rad/s in {args.vision}", flush=True)
            if Path(args.vision).resolve().parent.parent == SHIPPED_DIR.resolve():  # keep the model card true
                from vbcom.model_card import write_readme

                print(f"updated {write_readme(SHIPPED_DIR)}", flush=True)
        return {"guard": result}
    if args.return_accuracy:
        from vbcom.evaluation import return_accuracy

        # clean maps unless --noise / --levels ask for the protocol's noises (nothing given is ignored)
        settings = return_accuracy.noise_settings(cfg, explicit=args.noise is not None or args.levels is not None)
        results = [r for role, lp in shared.items()
                   for r in return_accuracy.measure_settings(lp, role, cfg, settings, progress=not args.no_progress)]
        paths = return_accuracy.write_report(results, out)
        print(paths["accuracy_md"].read_text())
        print("wrote " + ", ".join(str(p) for p in paths.values()))
        return {"return_accuracy": results, "paths": paths}
    specs = method_specs(cfg, args)
    paths = {}
    if args.export:
        from vbcom.export import export_vbcom
        from vbcom.vbcom_policy import VBComPolicy

        vision = shared["vision"]
        dims = vision.obs_dims
        meta = {"robot": vision.robot, "proprio": dims.proprio, "proprio_history": dims.proprio_history,
                "heightmap": dims.heightmap, "num_actions": dims.num_actions,
                "vision_checkpoint": str(vision.path), "blind_checkpoint": str(shared["blind"].path)}
        policy = VBComPolicy.from_loaded(vision, shared["blind"], num_envs=args.export_batch, **rule)
        paths["export"] = export_vbcom(policy, args.export, meta)
    from vbcom.evaluation.runner import batch_size

    make_env, env_cfg = _env_factory(shared, specs, cfg, batch_size(cfg))
    header = f"# {args.title}" + (f"\n\n**{args.note}**" if args.note else "")
    plots.set_note(args.note)
    if cfg.terrain_levels:
        from vbcom.evaluation import level_sweep

        by_level = level_sweep.evaluate_levels(cfg, specs, shared, make_env, progress=not args.no_progress)
        num_goals = env_cfg.terrain.num_goals
        paths.update(level_sweep.write_level_reports(by_level, out, num_goals, header))
        paths["fig_terrain_levels"] = plots.plot_terrain_levels(level_sweep.level_stats(by_level, num_goals),
                                                                out / "figures" / "terrain_levels.png")
        print((out / "table.md").read_text())
        print("wrote " + ", ".join(str(p) for p in paths.values()))
        return {"paths": paths, "results": by_level}
    results = evaluate(cfg, specs, shared, make_env, progress=not args.no_progress)
    num_goals = env_cfg.terrain.num_goals
    ablation = cfg.ablation if cfg.ablation != "none" else None
    paths.update(write_reports(results, out, num_goals, header, ablation))
    figs = out / "figures"
    dt = env_cfg.policy_dt
    if ablation:
        paths["fig_ablation"] = plots.plot_ablation(results, figs / f"ablation_{ablation}.png", num_goals,
                                                    f"ablation: {ablation}")
        runs = estimator_runs(specs) if ablation == "period" else {}
        fig = plots.plot_estimator_losses(runs, figs / "estimator_losses.png") if runs else None
        if fig is not None:
            paths["fig_estimator_losses"] = fig
    else:
        paths["fig_noise"] = plots.plot_noise_levels(results, figs / "noise_levels.png", num_goals)
        paths["fig_terrains"] = plots.plot_terrains(results, figs / "terrains.png", num_goals)
    if args.video:
        from vbcom.evaluation.video import record_setting

        level = max(cfg.levels)
        one_setting, _ = _env_factory(shared, specs, cfg)  # the video's batch: one setting's episodes
        paths["video"] = record_setting(one_setting, specs[0], shared, cfg, cfg.terrains[0], cfg.noises[0], level,
                                        args.video, robots=min(args.video_robots, cfg.episodes))
    fig = plots.plot_returns(results, figs / "returns.png", cfg.trace_steps, dt)
    if fig is not None:
        paths["fig_returns"] = fig
    print((out / "table.md").read_text())
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return {"paths": paths, "results": results}


if __name__ == "__main__":
    run_cli("play.py", main, sys.argv[1:])
