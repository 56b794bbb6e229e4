"""How many threads the search's torch kernels use: the cores free when it starts, not every core.

torch's OpenMP threads spin while they wait for each other at every parallel step. When another program holds
one of the cores, a thread that lost its core stalls all the others: on this 2-core machine a two-thread
placement of a demo clip took 23-27 s beside one spinning process against 6.6-10.3 s on the free core alone, and
50-100 s beside a test suite (``benchmarks/bench_speed.py``, ``docs/placement.md``). So the search runs with as
many threads as there are cores free of other programs when it starts, sampled from ``/proc/stat``, never more
than torch was given.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

import torch

SAMPLE_S = 0.05  # how long the idle share of the cores is sampled
PROC_STAT = Path("/proc/stat")
PROC_SELF_STAT = Path("/proc/self/stat")


def _cpu_times() -> tuple[float, float] | None:
    """(free, total) jiffies of all cores since boot, free being idle or used by this process (whose own torch
    threads may still spin after a previous search), or None where /proc is not available."""
    try:
        fields = PROC_STAT.read_text().split("\n", 1)[0].split()
        own = PROC_SELF_STAT.read_text().rsplit(")", 1)[1].split()  # after "pid (name)"
    except OSError:
        return None
    values = [float(v) for v in fields[1:]]
    return values[3] + values[4] + float(own[11]) + float(own[12]), sum(values[:8])  # idle, iowait, utime, stime


def free_cores(sample_s: float = SAMPLE_S) -> int:
    """How many cores other programs left free over the next ``sample_s`` seconds (rounded, at least 1); all of
    them where the operating system does not say."""
    cores = os.cpu_count() or 1
    before = _cpu_times()
    if before is None:
        return cores
    time.sleep(sample_s)
    after = _cpu_times()
    if after is None or after[1] <= before[1]:
        return cores
    idle_share = (after[0] - before[0]) / (after[1] - before[1])
    return max(1, min(cores, round(idle_share * cores)))


@contextmanager
def torch_threads(count: int) -> Iterator[int]:
    """Run the block with torch on ``count`` threads, and give the count back."""
    previous = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield count
    finally:
        torch.set_num_threads(previous)


_chosen: ContextVar[int | None] = ContextVar("paak_threads_chosen", default=None)  # inside threads_on_free_cores


@contextmanager
def threads_on_free_cores() -> Iterator[int]:
    """Run the block with torch on the free cores (at most the threads torch had), and give the count back.

    Inside another such block it keeps the count chosen there without sampling again (a placement's search and
    its metrics are one piece of work, and a sample costs ``SAMPLE_S``)."""
    outer = _chosen.get()
    if outer is not None:
        yield outer
        return
    with torch_threads(min(torch.get_num_threads(), free_cores())) as count:
        token = _chosen.set(count)
        try:
            yield count
        finally:
            _chosen.reset(token)
