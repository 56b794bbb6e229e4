"""How the placement uses the cores: torch on the cores free when it starts, and independent pieces of work on
a pool of threads, torch on one thread in each.

torch's OpenMP threads split each operation between them and wait for each other at its end. When another
program holds one of the cores, a thread that lost its core stalls all the others: on this 2-core machine a
two-thread placement of a demo clip took 23-27 s beside one spinning process against 6.6-10.3 s on the free
core alone, and 50-100 s beside a test suite (``benchmarks/bench_speed.py``, ``docs/placement.md``). So torch's
own threads are as many as there are cores free of other programs when the placement starts, sampled from
``/proc/stat``, never more than torch was given: the refinement's many small steps run that way.

Work that splits into large independent pieces (candidates scored in chunks, a clip's frames measured in
pieces) runs on a pool of as many threads as torch was given, each piece a whole computation with torch on
one thread: a thread that is done takes the next piece and none waits for another, so a core another program
takes slows that work by its share and no more, and a busy core still does part of it. The pieces do not
depend on the number of threads, so neither do the results. (The refinement's steps in groups of seeds on
the pool were slower: 0.58 s against 0.44 s on an idle machine, its threads waiting for Python's GIL between
torch's small calls.)
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import torch

SAMPLE_S = 0.05  # how long the idle share of the cores is sampled
PROC_STAT = Path("/proc/stat")
PROC_SELF_STAT = Path("/proc/self/stat")

Item = TypeVar("Item")
Result = TypeVar("Result")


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


@dataclass(frozen=True)
class _Block:
    """What a ``threads_on_free_cores`` block chose: torch's threads in its thread, and a pool for ``in_pieces``."""

    count: int
    pool: ThreadPoolExecutor


_block: ContextVar[_Block | None] = ContextVar("paak_threads_block", default=None)


@contextmanager
def threads_on_free_cores() -> Iterator[int]:
    """Run the block with torch on the free cores (at most the threads torch had) and a pool of as many threads
    as torch had for ``in_pieces``; give the count of torch's threads back.

    Inside another such block it keeps what was chosen there without sampling again (a placement's search and
    its metrics are one piece of work, and a sample costs ``SAMPLE_S``)."""
    outer = _block.get()
    if outer is not None:
        yield outer.count
        return
    given = torch.get_num_threads()
    # torch's thread count is each thread's own: the pool's threads set theirs to one as they start
    pool = ThreadPoolExecutor(given, "paak-piece", initializer=torch.set_num_threads, initargs=(1,))
    with pool, torch_threads(min(given, free_cores())) as count:
        token = _block.set(_Block(count, pool))
        try:
            yield count
        finally:
            _block.reset(token)


def in_pieces(function: Callable[[Item], Result], items: Iterable[Item]) -> Iterator[Result]:
    """``function(item)`` for each item, in order, on the pool of the enclosing ``threads_on_free_cores`` block
    (in this thread outside one). A piece's exception is raised here, and the pieces not started are dropped."""
    block = _block.get()
    if block is None:
        return map(function, items)
    return block.pool.map(function, items)
