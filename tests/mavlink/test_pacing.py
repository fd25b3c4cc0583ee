"""esm.rigs.mavlink.pacing on the wall clock: a missed deadline is an overrun when the tick used more
than a period of the thread's CPU (esm's own cost), else a late wake-up (the host's); the bench's host
baseline runs the same pacer with nothing to do."""

from __future__ import annotations

import time

from esm.rigs.mavlink.pacing import Pacer
from tests.reliability.test_scheduling import fifo_competitor, needs_fifo
from tools.bench_mavlink import _IdleLink, host_baseline

DT_S = 0.004


def _busy(cpu_s: float) -> None:
    end = time.thread_time() + cpu_s
    while time.thread_time() < end:
        pass


def test_misses_are_attributed_overrun_or_late_wakeup() -> None:
    link = _IdleLink()
    try:
        pacer = Pacer("realtime", link)
        pacer.wait(DT_S)  # starts the clock
        for _ in range(3):
            pacer.wait(DT_S)
        _busy(3 * DT_S)  # the tick's own work took three periods of CPU: an overrun
        pacer.wait(DT_S)
        pacer.wait(DT_S)
        time.sleep(3 * DT_S)  # the work fitted, the thread was away: a late wake-up
        pacer.wait(DT_S)
    finally:
        link.close()
    st = pacer.stats()
    assert st["ticks"] == 6 and st["overruns"] >= 1 and st["late_wakeups"] >= 1
    assert st["deadline_misses"] == st["overruns"] + st["late_wakeups"]


def test_host_baseline_counts_what_the_pacer_alone_misses() -> None:
    got = host_baseline(50, DT_S)
    # no work, so any miss is the host's; on a VM even an "overrun" can be (host time billed to the
    # thread as CPU: 2 of 50 ticks in one fresh-clone CI run, docs/performance.md) -- so the
    # baseline is checked for its accounting, not for a miss-free host
    assert got["ticks"] == 50 and got["max_late_ms"] >= 0.0
    assert got["deadline_misses"] == got["overruns"] + got["late_wakeups"] <= got["ticks"]


@needs_fifo
def test_a_late_tick_that_waited_on_the_run_queue_is_preempted() -> None:
    """A real competitor at SCHED_FIFO 1 on the pacer's CPU: the pacer's thread (normal policy)
    wakes on time but waits on the run queue -- a late wake-up, counted as preempted."""
    link = _IdleLink()
    try:
        pacer = Pacer("realtime", link)
        pacer.wait(DT_S)
        with fifo_competitor() as proc:
            end = time.perf_counter() + 10.0  # until the competitor is gone, however slowly it started
            while proc.poll() is None and time.perf_counter() < end:
                pacer.wait(DT_S)
            for _ in range(3):
                pacer.wait(DT_S)
    finally:
        link.close()
    st = pacer.stats()
    assert st["preempted"] >= 1 and st["late_wakeups"] >= st["preempted"], st
