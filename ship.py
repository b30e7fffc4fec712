"""Ship trained policies: slim checkpoints, learning curves, the joint-speed guard and the model cards.

    python ship.py [--vision RUN/model_N.pt] [--blind RUN/model_N.pt] [--noisy RUN/model_N.pt]
                   [--out checkpoints/<robot>] [--logs ROLE=RUN_DIR ...] [--machine TEXT]
                   [--guard-cfg cfg/eval/paper.yaml] [--no-guard] [--history ROLE=TEXT ...]

For every policy given, writes <out>/<role>.pt (a slim checkpoint, vbcom.shipping: no optimiser state,
at most 10 MB, loadable with weights_only=True) with its model card in meta["card"] and
<out>/<role>_curve.png (the learning curve from the run's TensorBoard logs: the checkpoint's folder, or
the --logs folders, one per session of a resumed run). A shipped vision policy gets its joint-speed guard
calibrated first (`play.py --calibrate-guard`, protocol --guard-cfg) and stored in its meta, unless
--no-guard. Then <out>/../README.md is rewritten from the cards of every shipped checkpoint. --machine
names the machine that trained (default: this one's CPU model); --history adds what the configuration
cannot say (a setting changed mid-run, e.g. --action-std on a resume) to the history row of the role's card.
A run resumed from a shipped file continues that file's card (vbcom.card_lineage): its iterations, samples,
hours, curve and history carry on, and --logs need only name this run's own folders.
A later checkpoint of the run the shipped file came from (same run folder) keeps that file's history.
Every input is checked before any file is written; a bad one ends with one line `ship.py: error: ...` and exit status 2.
"""
from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from vbcom.cli import ArgumentParser, check_creatable_dir, check_readable_file, run_cli

REPO = Path(__file__).resolve().parent
ROLES = ("vision", "blind", "noisy")


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="ship.py", description=__doc__.split("\n\n")[0])
    for role in ROLES:
        p.add_argument(f"--{role}", metavar="CKPT", help=f"the {role} policy's training checkpoint to ship")
    p.add_argument("--out", help="folder of the shipped files (default: checkpoints/<robot of the checkpoints>)")
    p.add_argument("--logs", action="append", default=[], metavar="ROLE=RUN_DIR",
                   help="TensorBoard run folder of a role (repeatable, one per session; default: the checkpoint's folder)")
    p.add_argument("--machine", help="the machine that trained, for the model card (default: this CPU model)")
    p.add_argument("--guard-cfg", default=str(REPO / "cfg" / "eval" / "paper.yaml"),
                   help="evaluation protocol of the guard calibration (default cfg/eval/paper.yaml)")
    p.add_argument("--history", action="append", default=[], metavar="ROLE=TEXT",
                   help="a line on how the run was trained, for the role's model card (repeatable)")
    p.add_argument("--no-guard", action="store_true", help="ship a vision policy without calibrating its guard")
    p.add_argument("--debug", action="store_true", help="show tracebacks (also: VBCOM_DEBUG=1)")
    return p


def _logs(args, given: dict) -> dict[str, list[Path]]:
    """role -> run folders with its TensorBoard logs."""
    logs: dict[str, list[Path]] = {}
    for text in args.logs:
        role, sep, folder = text.partition("=")
        if not sep or role not in ROLES:
            raise ValueError(f"--logs '{text}': expected ROLE=RUN_DIR with ROLE one of {list(ROLES)}")
        if role not in given:
            raise ValueError(f"--logs '{text}': no --{role} checkpoint is shipped")
        if not Path(folder).is_dir():
            raise ValueError(f"--logs '{text}': {folder} is not a directory")
        logs.setdefault(role, []).append(Path(folder))
    return {role: logs.get(role, [Path(path).parent]) for role, path in given.items()}


def _history(args, given: dict) -> dict[str, str]:
    """role -> the --history lines of that role, joined."""
    found: dict[str, list[str]] = {}
    for text in args.history:
        role, sep, line = text.partition("=")
        if not sep or role not in ROLES or not line.strip():
            raise ValueError(f"--history '{text}': expected ROLE=TEXT with ROLE one of {list(ROLES)} and a text")
        if role not in given:
            raise ValueError(f"--history '{text}': no --{role} checkpoint is shipped")
        found.setdefault(role, []).append(line.strip())
    return {role: " ".join(lines) for role, lines in found.items()}


def main(argv=None) -> dict:
    args = build_parser().parse_args(argv)
    given = {role: getattr(args, role) for role in ROLES if getattr(args, role)}
    if not given:
        raise ValueError("nothing to ship: give --vision, --blind and/or --noisy CKPT")
    for role, path in given.items():
        check_readable_file(path, f"--{role}")
    logs = _logs(args, given)
    history = _history(args, given)
    if "vision" in given and not args.no_guard:
        check_readable_file(args.guard_cfg, "--guard-cfg")

    from vbcom.checkpoint import load_checkpoint
    from vbcom.card_lineage import carry_history, join_history
    from vbcom.model_card import card_facts, plot_curve, write_readme
    from vbcom.shipping import guard_record, shipped_path, write_slim

    ckpts = {role: load_checkpoint(path) for role, path in given.items()}
    for role, ckpt in ckpts.items():
        if ckpt["meta"]["policy_type"] != role:
            raise ValueError(f"--{role} {given[role]}: a '{ckpt['meta']['policy_type']}' checkpoint, expected '{role}'")
    robots_found = {ckpt["meta"]["robot"] for ckpt in ckpts.values()}
    if len(robots_found) > 1:
        raise ValueError(f"checkpoints of different robots {sorted(robots_found)}: ship one robot at a time")
    out = Path(args.out) if args.out else REPO / "checkpoints" / robots_found.pop()
    check_creatable_dir(out, "--out")

    guard = None
    if "vision" in given and not args.no_guard:  # measured on the source file (same weights), before any write
        import play

        with tempfile.TemporaryDirectory() as tmp:
            result = play.main(["--vision", str(given["vision"]), "--calibrate-guard", "--cfg", args.guard_cfg,
                                "--out", tmp, "--no-progress"])["guard"]
        guard = guard_record(result, int(ckpts["vision"]["iter"]))
    written = {}
    for role, ckpt in ckpts.items():
        dest = shipped_path(out, role)
        shown = dest.resolve().relative_to(REPO) if dest.resolve().is_relative_to(REPO) else dest.resolve()
        card, scalars = card_facts(ckpt, logs[role], shown, given[role], args.machine)
        carry_history(card, load_checkpoint(dest)["meta"].get("card") if dest.is_file() else None)
        join_history(card, history.get(role))  # after what the resumed file's (or same run's) card carries
        path = write_slim(given[role], dest, card, guard if role == "vision" else None)
        curve = plot_curve(scalars, out / f"{role}_curve.png",
                           f"{card['robot']} {role}: {card['iterations']} iterations, {card['samples']:,} samples")
        written[role] = path
        hours = "?" if card["wall_clock_hours"] is None else f"{card['wall_clock_hours']:.2f}"
        print(f"wrote {path} ({path.stat().st_size / 2**20:.2f} MiB, iteration {card['iterations']}, "
              f"{card['samples']:,} samples, {hours} h; weights, normalisers, configuration, no optimiser state) "
              f"and {curve} ({curve.stat().st_size // 1024} KiB)", flush=True)
    if guard is not None:
        print(f"stored the joint-speed guard {guard['max_joint_speed']:.3f} rad/s (99th percentile) in "
              f"{written['vision']}", flush=True)
    elif "vision" in written:
        print(f"no joint-speed guard stored in {written['vision']} (--no-guard): VBComPolicy uses SwitchCfg's "
              f"default until `python play.py --vision {written['vision']} --calibrate-guard --write`", flush=True)
    note = _pair_note(out)
    if note:
        print(f"note: {note}", flush=True)
    readme = write_readme(out.parent)
    print(f"wrote {readme}", flush=True)
    return {"paths": written, "readme": readme, "pair_note": note}


def _pair_note(folder: Path) -> str | None:
    """The shipped vision and blind pair's reward-scale mismatch, if they are both there and disagree."""
    from vbcom.checkpoint import load_policy
    from vbcom.shipping import shipped_checkpoints
    from vbcom.vbcom_policy import reward_scale_mismatch

    found = shipped_checkpoints(folder)
    if not {"vision", "blind"} <= set(found):
        return None
    return reward_scale_mismatch(load_policy(found["vision"]), load_policy(found["blind"]))


if __name__ == "__main__":
    run_cli("ship.py", main, sys.argv[1:])
