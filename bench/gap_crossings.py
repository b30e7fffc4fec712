"""How a policy crosses gaps: crossings survived and the pelvis height on the way, per terrain level.

  python bench/gap_crossings.py [--policy vision|blind] [--checkpoint CKPT] [--levels 0.22,0.44,0.67]
      [--episodes 20] [--threads 1]

Why: every method keeps 0-2 % of the gap goals at TL 1 (0.6-0.8 m gaps). From the G1 geometry a walking
step with straight legs and the pelvis at its 0.728 m target bridges at most ~0.37 m; wider gaps need the
pelvis lower (0.66 m for 0.6 m, 0.56 m for 0.8 m) or a flight phase (README, Known limitations). This
measures whether the policy lowers its pelvis where it crosses: the policy alone on the evaluation's gap
courses of each level (clean map, the evaluation's command and settings: `play.py --cfg` with one
setting), and per step the pelvis height over the course floor and whether a gap lies within 0.5 m of the
base (`ParkourEnv.near_feature`). A crossing is a run of such steps; it ends in a fall when the episode
fails before FALL_WINDOW steps after it. Prints, per level (the terrain row nearest it, as play.py): the
gap widths of that row, crossings, the share survived, the pelvis while walking (median and 5th percentile
of the steps away from gaps), the lowest pelvis of each survived crossing (median and 10th percentile), and
the longest airborne stretch (steps on which no foot touched the ground) of each survived crossing next to
the airborne stretches of the gait away from gaps: a leap shows as a crossing's stretch longer than the
gait's. Not a test: prints figures.
"""
from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
from pathlib import Path

import numpy as np

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

import play  # noqa: E402
import vbcom.evaluation.runner as runner  # noqa: E402
from envs.terrain.config import TerrainCfg  # noqa: E402
from envs.terrain.curriculum import nearest_row  # noqa: E402

FALL_WINDOW = 25  # steps (0.5 s) after a crossing in which a failure still counts as the crossing's
POLICIES = ("vision", "blind")


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, end) of each run of consecutive True values of a 1-D bool array, end exclusive."""
    padded = np.concatenate([[False], np.asarray(mask, bool), [False]])
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return list(zip(edges[::2].tolist(), edges[1::2].tolist()))


def run_lengths(mask: np.ndarray) -> list[int]:
    """Lengths of the runs of consecutive True values of a 1-D bool array."""
    return [end - start for start, end in runs(mask)]


def crossings(height: np.ndarray, at_gap: np.ndarray, done: np.ndarray, failed: np.ndarray,
              flight: np.ndarray | None = None, window: int = FALL_WINDOW) -> dict:
    """(S, N) per-step pelvis height, at-gap flag, done and failed flags of one episode per robot (column),
    and optionally whether no foot touched the ground at the step (`flight`). Returns the lowest pelvis
    height of every survived crossing ("survived") and of every crossing followed by a fall ("fell"), the
    heights of the steps away from gaps ("walking"), and with `flight`: per survived crossing its longest
    airborne stretch in steps ("survived_flight", 0 without one) and the lengths of the airborne stretches of
    the steps away from gaps, cut where a crossing begins or ends ("walking_flight"). A robot's episode ends
    at its first done step (that step's state is the next episode's, so it is left out); a crossing falls
    when the episode fails at a step in [start, end + window)."""
    steps, robots = height.shape
    survived, fell, walking, survived_flight, walking_flight = [], [], [], [], []
    for n in range(robots):
        ends = np.nonzero(done[:, n])[0]
        last = int(ends[0]) if len(ends) else steps  # first step not of this episode's state
        fail_step = int(ends[0]) if len(ends) and failed[ends[0], n] else None
        h, g = height[:last, n], at_gap[:last, n]
        walking.append(h[~g])
        if flight is not None:
            walking_flight += run_lengths(flight[:last, n] & ~g)
        for s, e in runs(g):
            low = float(h[s:e].min())
            if fail_step is not None and s <= fail_step < e + window:
                fell.append(low)
            else:
                survived.append(low)
                if flight is not None:
                    survived_flight.append(max(run_lengths(flight[s:e, n]), default=0))
    out = {"survived": survived, "fell": fell, "walking": np.concatenate(walking) if walking else np.zeros(0)}
    if flight is not None:
        out["survived_flight"], out["walking_flight"] = survived_flight, walking_flight
    return out


class GapProbe(runner.StepProbe):
    """The evaluation's step probe plus the pelvis height, the at-gap flag and the flight flag of every step:
    no foot in contact by the env's own feet_air_time bookkeeping (`env.air_time.last_contact`, this step's
    contacts; a done robot's is reset, but its done step is not of its episode, `crossings`)."""
    log: list = []
    row_levels = None  # the terrain's TL per row, for the row the evaluation used

    def __init__(self, env, features: bool = False):
        super().__init__(env, features)
        GapProbe.row_levels = env.terrain.levels

    def before(self) -> None:
        super().before()
        self.at_gap = self.env.near_feature().cpu().numpy()

    def after(self, rewards, dones, extras) -> dict:
        out = super().after(rewards, dones, extras)
        env = self.env
        GapProbe.log.append((env.base_height_over_floor.cpu().numpy().copy(), self.at_gap,
                             out["done"].cpu().numpy(), out["failed"].cpu().numpy(),
                             (~env.air_time.last_contact.any(dim=1)).cpu().numpy()))
        return out


def measure(policy: str, checkpoint: str | None, level: float, episodes: int, threads: int) -> dict:
    GapProbe.log = []
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "gaps.yaml"
        cfg.write_text(f"methods: [{policy}]\nnoises: [forward]\nlevels: [0.0]\nterrains: [gap]\n"
                       f"repeats: 1\nepisodes: {episodes}\nterrain_level: {level}\n")
        argv = ["--cfg", str(cfg), "--threads", str(threads), "--no-progress", "--out", str(Path(tmp) / "out")]
        if checkpoint:
            argv += [f"--{policy}", checkpoint]
        saved, runner.StepProbe = runner.StepProbe, GapProbe
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                play.main(argv)
        finally:
            runner.StepProbe = saved
    height, at_gap, done, failed, flight = (np.stack(column) for column in zip(*GapProbe.log))
    result = crossings(height, at_gap, done, failed, flight)
    result["row_tl"] = float(GapProbe.row_levels[nearest_row(GapProbe.row_levels, level)])
    return result


def _spread(values: list[int]) -> str:
    """'median / 90th percentile' of a list of step counts, '-' when empty."""
    return f"{np.median(values):.0f} / {np.percentile(values, 90):.0f}" if len(values) else "-"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--policy", default="vision", choices=POLICIES)
    ap.add_argument("--checkpoint", default=None, help="the policy's file (default: the shipped G1 one)")
    ap.add_argument("--levels", default="0.22,0.44,0.67", help="comma list of terrain levels in [0, 1]")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args(argv)
    try:
        levels = [float(v) for v in args.levels.split(",")]
    except ValueError:
        ap.error(f"--levels must be a comma list of numbers in [0, 1], got {args.levels!r}")
    if not all(0.0 <= v <= 1.0 for v in levels) or args.episodes < 1:
        ap.error(f"--levels must lie in [0, 1] and --episodes be >= 1, got {args.levels!r} and {args.episodes}")
    print(f"# gap crossings: {args.policy} {args.checkpoint or '(shipped)'}, {args.episodes} episodes per level, "
          f"clean map; pelvis height over the course floor, m")
    print("| TL | gap width (m) | crossings | survived (%) | pelvis walking, median / 5th pct | "
          "lowest pelvis of a survived crossing, median / 10th pct | longest airborne stretch of a survived crossing, "
          "median / 90th pct (steps) | airborne stretches away from gaps, median / 90th pct (steps) |")
    print("|---|---|---|---|---|---|---|---|")
    width = TerrainCfg().gap.width
    for level in levels:
        r = measure(args.policy, args.checkpoint, level, args.episodes, args.threads)
        n = len(r["survived"]) + len(r["fell"])
        low = np.array(r["survived"])
        lows = f"{np.median(low):.3f} / {np.percentile(low, 10):.3f}" if len(low) else "-"
        walk = r["walking"]
        tl = r["row_tl"]  # the evaluation's gaps are the paper's, TerrainCfg's defaults, at the row used
        low_w, high_w = (a + b * tl for a, b in (width.low, width.high))
        print(f"| {tl:.2f} | {low_w:.2f}-{high_w:.2f} | {n} | "
              f"{100.0 * len(low) / max(n, 1):.1f} | {np.median(walk):.3f} / {np.percentile(walk, 5):.3f} | {lows} | "
              f"{_spread(r['survived_flight'])} | {_spread(r['walking_flight'])} |", flush=True)


if __name__ == "__main__":
    main()
