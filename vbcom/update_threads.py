"""Torch intra-op threads of the PPO update: a fixed count, or `auto`, measured on the machine as it is.

On 2 cores shared with another busy process, 2 update threads made the update 2-5x slower than 1 thread
(OpenMP's threads wait for each other at every op while one of them is descheduled); on an idle 2-core
machine 2 threads were 1.5x faster (3.61 s vs 2.41 s per update, G1 vision, 1024 envs, bf16 on AMX). No
fixed count fits both, so `auto` times whole updates: after one warm-up update it runs one update at
each candidate (1 thread and this process's cores), keeps the faster, and probes again every
`probe_every` updates, so a machine that becomes busy or idle is followed. A probe is a real update (it
trains); its only cost is running one update at the slower count. The candidates are timed on updates of
the same work (`work`: the return estimator's rows, which are 0 in a run's first iterations): a round
whose work changed starts again. More threads win only when they are faster by more than `margin` (1
thread's time above (1 + margin) x theirs), else 1 thread, which degrades gracefully when the load changes.
The margin (train.update_threads_margin, 0.25) sits between what an idle machine and a shared one measure:
G1 blind and vision, 512 envs, float32, on an idle 2-core Zen 3 EPYC took 9.84 s / 5.56 s and 11.42 s /
6.31 s per update on 1 / 2 threads (1.8x); two trainings sharing it logged probes as close as 12.12 s
/ 11.50 s (1.05x: a probe sees one moment of the other process's phase; of nine such probes five chose 2
threads at the old margin 0.05, one at 0.25; tests/test_update_threads.py replays them), and two
trainings on 2 threads each gave 1,236 samples/s against 1,399 on 1 thread each (bench/side_by_side.py).
Under torchrun each process chooses for itself; their updates are synchronised by the gradient
all-reduce, so all of them measure about the same times.

OpenMP's wait policy decides how bad the slower count is: by default GNU OpenMP's idle threads spin
before they sleep, so on busy cores a spinning thread takes the core its partner needs and 2 threads
took 5.5x as long as 1 (11.8 s vs 2.2 s per update, g1 vision, 256 envs, bench/update_threads.py);
with OMP_WAIT_POLICY=PASSIVE they sleep at once and 2 threads took 1.07-1.09x as long as 1. The
variable is read when torch loads OpenMP, so the entry points (train.py, the benches) call
`prefer_passive_openmp()` before they import torch; a value the user set is kept.
"""
from __future__ import annotations

import os
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable, Hashable

AUTO = "auto"
DEFAULT_MARGIN = 0.25  # train.update_threads_margin's default (module docstring: why 0.25)


def available_cores() -> int:
    """This process's cores (its CPU affinity) shared among torchrun's processes of this machine, >= 1."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, cores // max(1, int(os.environ.get("LOCAL_WORLD_SIZE", "1"))))


def prefer_passive_openmp(who: str = "train.py") -> str:
    """Set OMP_WAIT_POLICY=PASSIVE unless the user set it or torch is already loaded (too late then);
    says which, for the training header."""
    import sys

    if "OMP_WAIT_POLICY" in os.environ:
        return f"OMP_WAIT_POLICY={os.environ['OMP_WAIT_POLICY']} (from the environment)"
    if "torch" in sys.modules:
        return "OMP_WAIT_POLICY unset (torch was loaded before it could be set)"
    os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    return f"OMP_WAIT_POLICY=PASSIVE (set by {who})"


def check_update_threads(value) -> None:
    """One clear line for a bad train.update_threads."""
    if value == AUTO or (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
        return
    raise ValueError(f"train.update_threads: got {value!r}; valid: 'auto' (measure 1 thread against all cores "
                     "and keep the faster), 0 (every core of the process) or a thread count >= 1")


def check_update_threads_margin(value) -> None:
    """One clear line for a bad train.update_threads_margin."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and 0.0 <= value < float("inf"):
        return
    raise ValueError(f"train.update_threads_margin: got {value!r}; valid: a number >= 0 (the fraction by which "
                     f"every core must beat 1 thread for auto to choose it; {DEFAULT_MARGIN} by default)")


def resolve_update_threads(requested: int) -> int:
    """Threads for a fixed setting: `requested`, or for 0 `available_cores()`."""
    check_update_threads(requested)
    if requested == AUTO:
        raise ValueError("resolve_update_threads: 'auto' has no fixed count; use UpdateThreadChooser")
    return requested if requested > 0 else available_cores()


@contextmanager
def torch_threads(count: int):
    """Run a block with `count` torch intra-op threads, then restore the previous setting (also on error)."""
    import torch  # here: the config validation imports this module and must not load torch

    previous = torch.get_num_threads()
    if count != previous:
        torch.set_num_threads(count)
    try:
        yield
    finally:
        if torch.get_num_threads() != previous:
            torch.set_num_threads(previous)


@dataclass(frozen=True)
class Probe:
    """The outcome of one probe round: seconds per update at each candidate, the choice, whether it changed."""

    times: dict[int, float]
    threads: int
    changed: bool

    def describe(self) -> str:
        measured = ", ".join(f"{t} thread{'s' if t > 1 else ''} {s:.2f} s" for t, s in sorted(self.times.items()))
        return f"update threads: {self.threads} (auto; measured {measured})"


class UpdateThreadChooser:
    """Which thread count the next update runs on, and what the timed updates taught (module docstring).

    `setting`: 'auto' or a fixed count (0 = available_cores()); `clock` is injectable for tests."""

    def __init__(self, setting: int | str = AUTO, probe_every: int = 50, margin: float = DEFAULT_MARGIN,
                 cores: int | None = None, clock: Callable[[], float] = time.perf_counter) -> None:
        check_update_threads(setting)
        check_update_threads_margin(margin)
        if probe_every < 1:
            raise ValueError(f"update threads: probe_every must be >= 1, got {probe_every}")
        self.auto = setting == AUTO
        cores = available_cores() if cores is None else cores
        self.candidates = tuple(sorted({1, cores})) if self.auto else (setting or cores,)
        self.probe_every, self.margin, self.clock = probe_every, margin, clock
        self.threads = self.candidates[0]  # the choice between probes (1 until measured)
        self.decided = not self.probing_possible
        self.last_probe: Probe | None = None  # the latest completed round, until take_probe()
        self.ran_on: int | None = None  # threads of the last update
        self._warmup = 1 if self.probing_possible else 0  # the first update pays one-off costs: not timed
        self._pending: list[int] = list(self.candidates) if self.probing_possible else []
        self._times: dict[int, float] = {}
        self._work: Hashable = None
        self._since = 0

    @property
    def probing_possible(self) -> bool:
        return len(self.candidates) > 1

    @property
    def probing(self) -> bool:
        return bool(self._pending)

    def describe(self) -> str:
        """For the training header."""
        if not self.auto:
            return f"{self.threads} torch thread(s)"
        if not self.probing_possible:
            return "auto: 1 torch thread (1 core available, nothing to compare)"
        if not self.decided:
            return (f"auto: probing {' vs '.join(map(str, self.candidates))} torch threads, then every "
                    f"{self.probe_every} updates")
        return f"auto: {self.threads} torch thread(s), probed every {self.probe_every} updates"

    def next_threads(self) -> int:
        return self._pending[0] if self._pending and not self._warmup else self.threads

    def record(self, threads: int, seconds: float, work: Hashable = None) -> Probe | None:
        """Account one update that ran on `threads` and took `seconds`; the Probe when a round completed."""
        if self._warmup:
            self._warmup -= 1
            return None
        if not self._pending:
            self._since += 1
            if self.probing_possible and self._since >= self.probe_every:
                self._pending, self._times, self._work = list(self.candidates), {}, None
            return None
        if threads != self._pending[0]:
            raise RuntimeError(f"update threads: the update ran on {threads} threads, the probe asked for "
                               f"{self._pending[0]}")
        if self._times and work != self._work:  # not comparable: the round starts again with this update
            self._pending, self._times = list(self.candidates), {}
        self._work = work
        self._times[threads] = seconds
        self._pending.remove(threads)
        if self._pending:
            return None
        fewest = min(self._times)
        best = min(self._times, key=self._times.get)
        choice = fewest if self._times[fewest] <= self._times[best] * (1.0 + self.margin) else best
        changed = choice != self.threads or not self.decided
        self.threads, self.decided, self._since = choice, True, 0
        self.last_probe = Probe(dict(self._times), choice, changed)
        return self.last_probe

    def take_probe(self) -> Probe | None:
        """The round completed since the last call (for the logger), or None."""
        probe, self.last_probe = self.last_probe, None
        return probe

    @contextmanager
    def update(self, work: Hashable = None):
        """Run one update on the chosen (or probed) thread count, timed; yields the count."""
        threads = self.next_threads()
        with torch_threads(threads):
            start = self.clock()
            yield threads
            seconds = self.clock() - start
        self.ran_on = threads
        self.record(threads, seconds, work)
