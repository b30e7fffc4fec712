"""Env throughput against raw physics on the same compiled model, side by side in one run.

  python bench/env_throughput.py --robot g1 --num-envs 512 --threads 2 [--steps K] [--env-only]
      [--repeats R] [--compare-backends] [--profile] [--sections] [--terrain-compare]

(a) raw physics: a `mujoco.batch.Batch` of the env's own model (robot + terrain + obstacle), the same
    number of sims and threads, `step(nstep=decimation)` only, replaying each env step right after it
    from the env's pre-step state with its PD targets (same states, contacts, controls); env steps/s =
    sims * calls / s.
(b) the full `ParkourEnv.step` (observations, rewards, resets, heightmaps) with random actions
    (`--env-only` times only this one: the last line is then `ratio=nan`).
Repeats are interleaved (raw, env, raw, env, ...) and medians reported; thread scaling runs both at 1
thread and at --threads. The last line is exactly `ratio=<env/raw>` (3 decimals) at --threads.
`--compare-backends` also times the alternatives to the batch (a Python ThreadPoolExecutor over per-sim
mj_step, and mujoco.rollout); `--profile` prints where the env step's time goes (cProfile);
`--sections` splits the env step into its parts (physics, state read, heightmaps, perception,
observations, rewards, commands, resets): wall and main-thread CPU ms per step, the CPU figure being
the robust one on a shared machine. `--terrain-compare` instead times the same robot, sims and threads on
the parkour terrain with per-course collision (the default), with the whole terrain colliding in every
simulation (before), and on a single flat floor, side by side.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import statistics
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import batch as mjbatch

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))
from vbcom.precision import cpu_model  # noqa: E402
from physics_alternatives import compare_backends, reference_h1_rate  # noqa: E402  (bench/, beside this file)
_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)


def build_env(robot_name: str, num_envs: int, threads: int, seed: int = 0, terrain: dict | None = None):
    """The ParkourEnv from cfg/env/base.yaml with `threads` physics threads (and `terrain` overrides), or
    (None, reason)."""
    try:
        import torch  # noqa: F401
        import robots
        from envs.config import load_env_cfg
        from envs.parkour_env import ParkourEnv
    except ImportError as err:
        return None, f"ParkourEnv not importable ({err})"
    cfg = load_env_cfg(overrides={"sim": {"num_threads": threads}, **({"terrain": terrain} if terrain else {})})
    env = ParkourEnv(cfg, robots.load(robot_name), num_envs, "cpu", seed)
    env.reset()
    return env, ""


class RawPhysics:
    """`Batch.step(nstep=decimation)` only, on the env's model, sims and threads.

    `replay` runs it on exactly the physics the env just ran: the env's full integration state before
    its step (positions, velocities, warm start, mocap obstacles) and the PD targets of its actions,
    so both sides step the same states, contacts and controls (bit-identical results)."""

    def __init__(self, model: mujoco.MjModel, num_envs: int, threads: int, decimation: int):
        self.batch = mjbatch.Batch(model, num_envs, threads, persistent=True)
        self.ctrl = self.batch.bind("ctrl")
        self.decimation = decimation
        self.num_envs = num_envs

    def copy_model_fields(self, source: mjbatch.Batch) -> None:
        """Take over the source batch's per-simulation model fields (domain randomisation, obstacle sizes)."""
        setconst = False
        for name in sorted(mjbatch.MODEL_FIELDS):
            values = source.expanded(name)
            if values is not None:
                self.batch.expand(name)[:] = values
                setconst |= name in mujoco.MjModel._setconst_inputs  # noqa: SLF001
        if setconst:
            self.batch.set_const()

    def replay(self, state: np.ndarray, ctrl: np.ndarray) -> float:
        """Seconds of one Batch.step from `state` (N, nstate) with `ctrl` (N, nu)."""
        self.batch.state[:] = state
        self.ctrl[:] = ctrl
        t0 = time.perf_counter()
        try:
            self.batch.step(nstep=self.decimation, stage=_STAGE_VEL)
        except mjbatch.SimulationError:
            pass  # an unstable sim keeps its state; throughput is what is measured here
        return time.perf_counter() - t0


def _targets(env, actions) -> np.ndarray:
    """The PD targets ParkourEnv.step writes for `actions` (default + scale * clipped action)."""
    import torch

    clip = env.cfg.clip_actions
    a = torch.clamp(actions, -clip, clip)
    return (env.default_joint_pos + env.action_scale * a).double().cpu().numpy()


def side_by_side(env, raw: RawPhysics, calls: int, gen) -> tuple[float, float]:
    """(env steps/s, raw env-steps/s) over `calls` env steps, each replayed at once by the raw batch."""
    import torch

    shape = (env.num_envs, env.num_actions)
    t_env = t_raw = 0.0
    for _ in range(calls):
        actions = torch.rand(shape, generator=gen) * 2.0 - 1.0
        before = env.backend.batch.state.copy()
        raw.copy_model_fields(env.backend.batch)  # resets redraw motor strength and obstacle sizes
        t0 = time.perf_counter()
        env.step(actions)
        t_env += time.perf_counter() - t0
        t_raw += raw.replay(before, _targets(env, actions))
    n = env.num_envs * calls
    return n / t_env, n / t_raw


def run_env(env, calls: int) -> float:
    import torch

    gen = torch.Generator().manual_seed(0)
    shape = (env.num_envs, env.num_actions)
    t0 = time.perf_counter()
    for _ in range(calls):
        env.step(torch.rand(shape, generator=gen) * 2.0 - 1.0)
    return env.num_envs * calls / (time.perf_counter() - t0)


def physics_share(env, calls: int) -> tuple[float, float]:
    """(seconds per env step, seconds of it inside backend.step), measured by wrapping the backend."""
    backend = env.backend
    inner = backend.step
    spent = [0.0]

    def timed(nstep):
        t = time.perf_counter()
        inner(nstep)
        spent[0] += time.perf_counter() - t

    backend.step = timed
    try:
        t0 = time.perf_counter()
        run_env(env, calls)
        total = time.perf_counter() - t0
    finally:
        del backend.step
    return total / calls, spent[0] / calls


def profile_env(env, calls: int, top: int = 25) -> str:
    prof = cProfile.Profile()
    prof.enable()
    run_env(env, calls)
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(top)
    return out.getvalue()


SECTIONS = {  # label: (attribute path on the env, method)
    "physics (backend.step)": ("backend", "step"),
    "state read (_read_state)": ("", "_read_state"),
    "heightmaps (_heightmaps)": ("", "_heightmaps"),
    "perception (Perception.apply)": ("perception", "apply"),
    "observation groups (ObservationBuilder.build)": ("obs_builder", "build"),
    "rewards (RewardComputer.compute)": ("reward_computer", "compute"),
    "goal commands (GoalCommands.update)": ("commands", "update"),
    "resets (reset_idx)": ("", "reset_idx"),
}


def section_times(env, calls: int) -> tuple[dict[str, tuple[float, float]], tuple[float, float]]:
    """({section: (wall s, main-thread CPU s) per env step}, (wall, CPU) of the whole step), measured by
    wrapping the env's methods for `calls` random-action steps. Sections nest (resets include a state
    read), so they do not add up to the step; the step minus physics is the env's own work."""
    spent: dict[str, list[float]] = {label: [0.0, 0.0] for label in SECTIONS}
    wrapped = []
    for label, (owner, name) in SECTIONS.items():
        obj = getattr(env, owner) if owner else env
        inner = getattr(obj, name)

        def timed(*args, _inner=inner, _acc=spent[label], **kwargs):
            w, c = time.perf_counter(), time.thread_time()
            try:
                return _inner(*args, **kwargs)
            finally:
                _acc[0] += time.perf_counter() - w
                _acc[1] += time.thread_time() - c

        setattr(obj, name, timed)
        wrapped.append((obj, name))
    try:
        w, c = time.perf_counter(), time.thread_time()
        run_env(env, calls)
        total = ((time.perf_counter() - w) / calls, (time.thread_time() - c) / calls)
    finally:
        for obj, name in wrapped:
            delattr(obj, name)
    return {label: (v[0] / calls, v[1] / calls) for label, v in spent.items()}, total


def measure(robot: str, num_envs: int, thread_counts: list[int], steps: int, repeats: int, env_only: bool):
    """{threads: (raw median or None, env median)} and the envs (one per thread count)."""
    import torch

    results, envs = {}, {}
    for threads in thread_counts:
        env, why = build_env(robot, num_envs, threads)
        if env is None:
            raise SystemExit(f"cannot build the env: {why}")
        envs[threads] = env
    gen = torch.Generator().manual_seed(0)
    raws = {t: RawPhysics(env.model, num_envs, t, env.decimation) for t, env in envs.items()}
    rates = {t: ([], []) for t in envs}
    for t, env in envs.items():
        run_env(env, 2)  # warm-up: first-call allocations
    for _ in range(repeats):  # interleaved: every thread count in every repeat
        for t, env in envs.items():
            if env_only:
                rates[t][1].append(run_env(env, steps))
            else:
                env_rate, raw_rate = side_by_side(env, raws[t], steps, gen)
                rates[t][0].append(raw_rate)
                rates[t][1].append(env_rate)
    for t, (raw_rates, env_rates) in rates.items():
        results[t] = (statistics.median(raw_rates) if raw_rates else None, statistics.median(env_rates))
    return results, envs


# --terrain-compare: the same robot, sims and threads on three terrains
TERRAINS = {
    "parkour, collision: course (default)": {"collision": "course"},
    "parkour, collision: global (before)": {"collision": "global"},
    "single flat floor": {"collision": "global", "num_rows": 1, "num_cols": 1, "border": 0.0, "max_init_level": 0,
                          "terrain_proportions": {"flat": 1.0}},
}


def terrain_compare(robot: str, num_envs: int, threads: int, steps: int, repeats: int) -> dict[str, tuple]:
    """{terrain: (physics env-steps/s, env steps/s, ngeom)}: `backend.step` alone and the full env step, each
    env in turn within every repeat (interleaved), medians."""
    envs = {}
    for name, overrides in TERRAINS.items():
        env, why = build_env(robot, num_envs, threads, terrain=overrides)
        if env is None:
            raise SystemExit(f"cannot build the env: {why}")
        envs[name] = env
        run_env(env, 2)  # warm-up; robots settle on their courses
    rates = {name: ([], []) for name in envs}
    for _ in range(repeats):
        for name, env in envs.items():
            t0 = time.perf_counter()
            for _ in range(steps):
                env.backend.step(env.decimation)
            rates[name][0].append(num_envs * steps / (time.perf_counter() - t0))
            rates[name][1].append(run_env(env, steps))
    return {name: (statistics.median(p), statistics.median(e), envs[name].model.ngeom) for name, (p, e) in rates.items()}


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--robot", default="g1")
    p.add_argument("--num-envs", type=int, default=512)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--steps", type=int, default=25, help="env steps (policy steps) per timed repeat")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--env-only", action="store_true", help="skip the env: raw physics and its scaling only")
    p.add_argument("--compare-backends", action="store_true")
    p.add_argument("--profile", action="store_true", help="cProfile of the env step at --threads")
    p.add_argument("--sections", action="store_true", help="wall and CPU ms of each part of the env step")
    p.add_argument("--terrain-compare", action="store_true",
                   help="only: physics and env steps/s on parkour (course vs global collision) and a flat floor")
    p.add_argument("--backend", default="mujoco_batch", choices=["mujoco_batch", "mjwarp"],
                   help="simulation backend (mjwarp: MuJoCo Warp, the env and physics on --device)")
    p.add_argument("--device", default="cpu", help="torch device of the env (cuda for mjwarp on a GPU)")
    args = p.parse_args(argv)
    if args.backend != "mujoco_batch":
        return device_rates(args)
    if args.num_envs < 1 or args.threads < 1 or args.steps < 1 or args.repeats < 1:
        p.error("--num-envs, --threads, --steps and --repeats must be >= 1")
    if args.terrain_compare:
        print(f"{cpu_model()}; robot {args.robot}, {args.num_envs} sims, {args.threads} physics threads, "
              f"{args.steps} steps x {args.repeats} repeats, interleaved (medians)")
        res = terrain_compare(args.robot, args.num_envs, args.threads, args.steps, args.repeats)
        flat_phys, flat_env, _ = res["single flat floor"]
        print(f"{'terrain':>38} | {'ngeom':>5} | {'physics env-steps/s':>19} | {'vs flat':>7} | {'env steps/s':>11} | {'vs flat':>7}")
        for name, (phys, rate, ngeom) in res.items():
            print(f"{name:>38} | {ngeom:>5} | {phys:19.0f} | {phys / flat_phys:7.2f} | {rate:11.0f} | {rate / flat_env:7.2f}")
        return

    thread_counts = sorted({1, args.threads})
    results, envs = measure(args.robot, args.num_envs, thread_counts, args.steps, args.repeats, args.env_only)
    env = envs[args.threads]
    m = env.model
    print(f"robot {args.robot}: nq={m.nq} nv={m.nv} nu={m.nu} ngeom={m.ngeom}; {args.num_envs} sims; "
          f"dt={m.opt.timestep} decimation={env.decimation}; {args.steps} steps x {args.repeats} repeats (medians)")
    if args.env_only:
        print("--env-only: raw physics, the reference H1 and the ratio skipped")
    print(f"{'threads':>7} | {'raw env-steps/s':>15} | {'env steps/s':>11} | {'env/raw':>7}")
    for threads, (raw, rate) in results.items():
        raw_txt = f"{raw:15.0f}" if raw is not None else f"{'-':>15}"
        ratio_txt = f"{rate / raw:7.3f}" if raw is not None else f"{'-':>7}"
        print(f"{threads:>7} | {raw_txt} | {rate:11.0f} | {ratio_txt}")
    if len(thread_counts) > 1:
        lo, hi = results[thread_counts[0]], results[thread_counts[-1]]
        print(f"scaling 1 -> {args.threads} threads: env x{hi[1] / lo[1]:.2f}"
              + (f", raw x{hi[0] / lo[0]:.2f}" if hi[0] is not None else ""))
    per_step, in_physics = physics_share(env, args.steps)
    print(f"env step: {per_step * 1e3:.1f} ms, of which backend.step {in_physics * 1e3:.1f} ms "
          f"({100 * in_physics / per_step:.0f} %); the rest is the env's own work")
    h1 = None if args.env_only else reference_h1_rate(args.num_envs, args.threads, max(5, args.steps // 2))
    if args.env_only:
        pass
    elif h1 is None:
        print("reference H1 (../shared/reference/unitree/h1/scene.xml) not found: sanity figure skipped")
    else:
        print(f"reference Unitree H1 scene: {h1:.0f} physics steps/s ({args.num_envs} sims, {args.threads} threads)")
    if args.compare_backends:
        rates = compare_backends(m, env.backend.batch.state.copy(), args.threads, args.steps, env.decimation,
                                 args.repeats)
        for name, rate in rates.items():
            print(f"backend alternative {name:>30}: {rate:9.0f} env-steps/s")
    if args.profile:
        print(profile_env(env, args.steps))
    if args.sections:
        parts, (wall, cpu) = section_times(env, args.steps)
        print(f"{'env step section':>46} | {'wall ms':>7} | {'CPU ms':>7}  (main thread, per env step)")
        for label, (w, c) in parts.items():
            print(f"{label:>46} | {w * 1e3:7.2f} | {c * 1e3:7.2f}")
        phys_w, phys_c = parts["physics (backend.step)"]
        print(f"{'whole step':>46} | {wall * 1e3:7.2f} | {cpu * 1e3:7.2f}")
        print(f"{'env own work (step - physics)':>46} | {(wall - phys_w) * 1e3:7.2f} | {(cpu - phys_c) * 1e3:7.2f}")
    raw, rate = results[args.threads]
    print(f"ratio={rate / raw:.3f}" if raw is not None else "ratio=nan")


def device_rates(args) -> None:
    """env-steps/s of the whole env and of backend.step alone on a device backend (MuJoCo Warp), side by side."""
    import torch

    import robots
    from envs.config import load_env_cfg
    from envs.parkour_env import ParkourEnv

    cfg = load_env_cfg(overrides={"sim": {"backend": args.backend, "num_threads": args.threads}})
    t0 = time.perf_counter()
    env = ParkourEnv(cfg, robots.load(args.robot), args.num_envs, args.device, 0)
    env.reset()
    sync = torch.cuda.synchronize if env.device.type == "cuda" else (lambda: None)
    run_env(env, 2)  # first steps: kernel load / CUDA graph capture
    sync()
    start_s = time.perf_counter() - t0
    env_rates, phys_rates = [], []
    for _ in range(args.repeats):
        t = time.perf_counter()
        run_env(env, args.steps)
        sync()
        env_rates.append(args.num_envs * args.steps / (time.perf_counter() - t))
        t = time.perf_counter()
        for _ in range(args.steps):
            env.backend.step(env.decimation)
        sync()
        phys_rates.append(args.num_envs * args.steps / (time.perf_counter() - t))
    m = env.model
    print(f"{env.backend.describe()}")
    print(f"robot {args.robot}: nq={m.nq} nv={m.nv} ngeom={m.ngeom}; {args.num_envs} worlds; decimation "
          f"{env.decimation}; {args.steps} steps x {args.repeats} repeats (medians); start incl. compile {start_s:.1f} s")
    env_sps, phys_sps = statistics.median(env_rates), statistics.median(phys_rates)
    print(f"env steps/s {env_sps:.0f} | backend.step env-steps/s {phys_sps:.0f} | env/physics {env_sps / phys_sps:.3f}")


if __name__ == "__main__":
    main()
