"""Work on a thread per core, in pieces: the grids' and the self-check's exact queries (numpy, Open3D, libigl)."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

CHUNK = 65_536  # query points per Open3D or libigl call: bounded temporaries, work for every core

Item = TypeVar("Item")
Result = TypeVar("Result")


def map_on_threads(function: Callable[[Item], Result], items: Sequence[Item]) -> list[Result]:
    """``[function(item) for item in items]`` on a thread per core.

    numpy's work on large arrays releases the GIL, so one slab's numpy work overlaps another's; Open3D's and
    libigl's calls hold it but use every core inside (docs/architecture.md, Threads). Many small pieces share
    the cores that are free, with no thread waiting for another: a core taken by another program slows the
    work down by its share and no more (torch's spinning threads would stall)."""
    if len(items) <= 1:
        return [function(item) for item in items]
    with ThreadPoolExecutor(max_workers=min(len(items), os.cpu_count() or 1)) as pool:
        return list(pool.map(function, items))


def chunks(count: int) -> list[slice]:
    """Consecutive slices of at most CHUNK of range(count)."""
    return [slice(s, min(s + CHUNK, count)) for s in range(0, count, CHUNK)]
