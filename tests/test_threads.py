"""The search's thread count: the cores free when it starts."""

import os

import torch

from paak import threads


def test_free_cores_counts_the_idle_share_of_the_cores(monkeypatch) -> None:
    monkeypatch.setattr(threads.os, "cpu_count", lambda: 4)
    samples = iter([(1000.0, 4000.0), (1050.0, 4100.0)])  # idle half the time over the sample: 2 of 4 cores
    monkeypatch.setattr(threads, "_cpu_times", lambda: next(samples))
    assert threads.free_cores(0.0) == 2
    samples = iter([(1000.0, 4000.0), (1000.0, 4100.0)])  # every core busy: still one thread
    assert threads.free_cores(0.0) == 1
    monkeypatch.setattr(threads, "_cpu_times", lambda: None)  # no /proc/stat: every core
    assert threads.free_cores(0.0) == 4


def test_the_real_count_is_within_the_cores() -> None:
    assert 1 <= threads.free_cores() <= (os.cpu_count() or 1)


def test_threads_on_free_cores_never_exceeds_torch_and_restores_it(monkeypatch) -> None:
    previous = torch.get_num_threads()
    monkeypatch.setattr(threads, "free_cores", lambda: 64)
    with threads.threads_on_free_cores() as count:
        assert count == previous == torch.get_num_threads()
    monkeypatch.setattr(threads, "free_cores", lambda: 1)
    with threads.threads_on_free_cores() as count:
        assert count == 1 == torch.get_num_threads()
    assert torch.get_num_threads() == previous
