"""What bench/env_throughput.py sets the env's physics against: other ways to step the same batch of
simulations (`--compare-backends`: mujoco.batch.Batch, a ThreadPoolExecutor over per-sim mj_step,
mujoco.rollout) and Unitree's own H1 scene as a machine sanity figure."""
from __future__ import annotations

import statistics
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import mujoco
import numpy as np
from mujoco import batch as mjbatch

REFERENCE_H1 = Path(__file__).resolve().parents[2] / "shared" / "reference" / "unitree" / "h1" / "scene.xml"
_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)


def reference_h1_rate(num_envs: int, threads: int, calls: int, nstep: int = 4) -> float | None:
    """Physics steps/s of Unitree's own H1 scene (motors at zero torque), a machine sanity figure."""
    if not REFERENCE_H1.is_file():
        return None
    model = mujoco.MjModel.from_xml_path(str(REFERENCE_H1))
    b = mjbatch.Batch(model, num_envs, threads, persistent=True)
    b.step(nstep=nstep)
    t0 = time.perf_counter()
    for _ in range(calls):
        b.step(nstep=nstep)
    return num_envs * nstep * calls / (time.perf_counter() - t0)


def compare_backends(model: mujoco.MjModel, state: np.ndarray, threads: int, calls: int, nstep: int,
                     repeats: int) -> dict[str, float]:
    """Median env steps/s of three ways to step the same states (`state`: (N, nstate) integration
    state rows, as Batch.state holds them): Batch, a ThreadPoolExecutor over per-sim mj_step, and
    mujoco.rollout. Every repeat restarts each from `state`; the methods alternate within a repeat."""
    from mujoco import rollout

    n = state.shape[0]
    integ = int(mujoco.mjtState.mjSTATE_INTEGRATION)
    full = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)

    b = mjbatch.Batch(model, n, threads, persistent=True)
    b.bind("xpos")  # one output gathered per call, as the alternatives below gather it

    def run_batch():
        b.state[:] = state
        b.forward(stage=_STAGE_VEL)
        t0 = time.perf_counter()
        for _ in range(calls):
            b.step(nstep=nstep, stage=_STAGE_VEL)
        return time.perf_counter() - t0

    datas = [mujoco.MjData(model) for _ in range(n)]
    chunks = np.array_split(np.arange(n), threads)

    def step_chunk(idx):
        for i in idx:
            for _ in range(nstep):
                mujoco.mj_step(model, datas[i])

    def load_datas():
        for d, row in zip(datas, state):
            mujoco.mj_setState(model, d, row, integ)
            mujoco.mj_forward(model, d)

    def run_pool(pool):
        load_datas()
        t0 = time.perf_counter()
        for _ in range(calls):
            list(pool.map(step_chunk, chunks))
            np.stack([d.qpos for d in datas]), np.stack([d.xpos for d in datas])  # gather, as the env needs
        return time.perf_counter() - t0

    thread_datas = [mujoco.MjData(model) for _ in range(threads)]

    def run_rollout(ro):
        load_datas()
        x = np.zeros((n, mujoco.mj_stateSize(model, full)))
        for i, d in enumerate(datas):
            mujoco.mj_getState(model, d, x[i], full)
        ctrl = np.stack([d.ctrl for d in datas])[:, None, :]
        t0 = time.perf_counter()
        for _ in range(calls):
            out, _ = ro.rollout(model, thread_datas, x, ctrl, nstep=nstep)
            x = np.ascontiguousarray(out[:, -1])  # states only: the env would still need a forward pass
        return time.perf_counter() - t0

    times = {"mujoco.batch.Batch": [], "ThreadPoolExecutor + mj_step": [], "mujoco.rollout": []}
    with ThreadPoolExecutor(threads) as pool, rollout.Rollout(nthread=threads) as ro:
        for _ in range(repeats):
            times["mujoco.batch.Batch"].append(run_batch())
            times["ThreadPoolExecutor + mj_step"].append(run_pool(pool))
            times["mujoco.rollout"].append(run_rollout(ro))
    return {name: n * calls / statistics.median(t) for name, t in times.items()}
