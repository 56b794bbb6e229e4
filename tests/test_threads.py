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


def test_this_process_own_threads_count_as_free(monkeypatch, tmp_path) -> None:
    """Our own torch threads still spinning after a search are not another program: their time is free."""
    stat, own = tmp_path / "stat", tmp_path / "self_stat"
    monkeypatch.setattr(threads, "PROC_STAT", stat)
    monkeypatch.setattr(threads, "PROC_SELF_STAT", own)
    monkeypatch.setattr(threads.os, "cpu_count", lambda: 2)

    def write(user: int, idle: int, own_user: int) -> None:  # the formats of /proc/stat and /proc/self/stat
        stat.write_text(f"cpu  {user} 0 0 {idle} 0 0 0 0 0 0\ncpu0 1 2 3 4 5 6 7 8 9 10\n")
        own.write_text(f"4242 (python (x)) R 1 2 3 4 5 6 7 8 9 10 {own_user} 0 0 0 20 0 3 0\n")

    write(user=1000, idle=1000, own_user=500)
    monkeypatch.setattr(threads.time, "sleep", lambda s: write(user=1200, idle=1000, own_user=600))
    assert threads.free_cores() == 1  # of 200 jiffies, 100 busy with us and 100 with someone else
    write(user=1000, idle=1000, own_user=500)
    monkeypatch.setattr(threads.time, "sleep", lambda s: write(user=1200, idle=1000, own_user=700))
    assert threads.free_cores() == 2  # all the busy time was ours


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


def test_a_block_inside_another_keeps_its_count_without_sampling_again(monkeypatch) -> None:
    samples = iter([1])
    monkeypatch.setattr(threads, "free_cores", lambda: next(samples))  # a second sample would raise StopIteration
    with threads.threads_on_free_cores() as outer:
        with threads.threads_on_free_cores() as inner:
            assert inner == outer == 1 == torch.get_num_threads()
        assert torch.get_num_threads() == 1
    monkeypatch.setattr(threads, "free_cores", lambda: 1)
    with threads.threads_on_free_cores() as again:  # outside every block: a new sample
        assert again == 1
