"""Engine clocks. Timeouts (`after:`) read the engine clock, never wall-clock threads.

`SimClock` advances as fast as the host allows (deterministic); `RealTimeClock` paces ticks at
the control rate and accounts for missed deadlines and jitter (the real-vehicle case).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol

from esm.scheduling import ThreadSchedStat, in_force


class Clock(Protocol):
    dt_s: float
    ticks: int

    @property
    def now_s(self) -> float:
        """Engine time [s]."""

    def tick(self) -> float:
        """Advance one control period; return the new engine time [s]."""


@dataclass
class SimClock:
    """Simulated time: `now_s = ticks * dt_s` exactly (no drift from repeated addition)."""

    dt_s: float
    ticks: int = 0

    @property
    def now_s(self) -> float:
        return self.ticks * self.dt_s

    def tick(self) -> float:
        self.ticks += 1
        return self.now_s


#: PR_SET_TIMERSLACK (<linux/prctl.h>) and the slack asked for: 1 µs instead of Linux's default
#: 50 µs, by which every sleep may otherwise wake late (the lateness median was ~0.1 ms)
PR_SET_TIMERSLACK, TIMER_SLACK_NS = 29, 1_000


def tight_timer_slack() -> bool:
    """Ask Linux to wake this thread's sleeps within 1 µs of their deadline (per thread, no
    privilege needed); False where that is not available."""
    import sys

    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        return int(ctypes.CDLL(None, use_errno=True).prctl(PR_SET_TIMERSLACK, TIMER_SLACK_NS)) == 0
    except (OSError, AttributeError):
        return False


@dataclass
class RealTimeClock:
    """Fixed-rate wall-clock pacing with deadline accounting (the real-vehicle case).

    The schedule starts at the first `tick()` (the first control period after rig and engine
    set-up, so set-up time is never counted as lateness): tick k is due at `anchor + k * dt_s`.
    Each tick sleeps until it is due and records its lateness (how long after its deadline it
    started). A tick later than one period is one deadline miss, and the schedule re-anchors at
    that tick: the following ticks keep the period instead of running back to back to catch up.

    Each miss is attributed: an *overrun* when the work since the previous tick (rig step,
    guards, transitions, observers) used more than a period of this thread's CPU time — esm's
    own cost — else a *late wake-up* (the work fitted; the sleep ended late, or the thread was
    preempted: the OS ran something else, or the host stalled the VM); a late wake-up whose tick
    waited on the run queue for half a period or more is also counted as `preempted` (another task
    of this OS ran first: what `esm run --sched fifo` removes; `esm.scheduling.ThreadSchedStat`),
    the others woke late without waiting (on a VM, the virtual CPU was not running). `work` is the wall time
    between ticks. The first tick asks for a 1 µs timer slack (`tight_timer_slack`) and reads which
    scheduling the loop runs under (`esm.scheduling.in_force`: `esm run --sched` sets it).
    `stats()` reports ticks, misses (overruns, late wake-ups), the lateness (jitter) p50/p99/max
    and the work per tick p50/p99/max, in ms, and the scheduling."""

    dt_s: float
    ticks: int = 0
    misses: int = 0
    overruns: int = 0
    preempted: int = 0
    max_late_s: float = 0.0
    jitter_s: list[float] = field(default_factory=list)
    work_s: list[float] = field(default_factory=list)
    keep_jitter: int = 100_000
    timer_slack_tight: bool = False
    scheduling: dict[str, object] = field(default_factory=dict)  # esm.scheduling.in_force() at the first tick
    _anchor: float | None = None  # wall time [s] when tick `_anchor_tick` was due
    _anchor_tick: int = 0
    _returned: float | None = None  # wall time [s] the previous tick() returned
    _returned_cpu: float = 0.0  # this thread's CPU time [s] then
    _schedstat: ThreadSchedStat | None = None  # the loop thread's run-queue wait (opened at the first tick)
    _waited_s: float = 0.0  # its total when the previous tick returned

    @property
    def now_s(self) -> float:
        return self.ticks * self.dt_s

    def tick(self) -> float:
        self.ticks += 1
        now, cpu = time.perf_counter(), time.thread_time()
        if self._anchor is None:  # the first tick starts the schedule
            self.timer_slack_tight = tight_timer_slack()
            self.scheduling = in_force()
            self._schedstat = ThreadSchedStat()
            self._waited_s = self._schedstat.read()[1]
            self._anchor, self._anchor_tick = now, self.ticks
        work = 0.0 if self._returned is None else now - self._returned
        work_cpu = 0.0 if self._returned is None else cpu - self._returned_cpu
        deadline = self._anchor + (self.ticks - self._anchor_tick) * self.dt_s
        if now < deadline:
            time.sleep(deadline - now)
            now = time.perf_counter()
        late = max(0.0, now - deadline)
        self.max_late_s = max(self.max_late_s, late)
        waited = self._schedstat.read()[1] if self._schedstat is not None else 0.0
        if late > self.dt_s:  # missed: counted once, and the schedule restarts from this tick
            self.misses += 1
            self.overruns += work_cpu > self.dt_s
            self.preempted += work_cpu <= self.dt_s and waited - self._waited_s >= 0.5 * self.dt_s
            self._anchor, self._anchor_tick = now, self.ticks
        self._waited_s = waited
        if len(self.jitter_s) < self.keep_jitter:
            self.jitter_s.append(late)
            self.work_s.append(work)
        self._returned, self._returned_cpu = now, time.thread_time()
        return self.now_s

    def stats(self) -> dict[str, object]:
        def pct(values: list[float]) -> tuple[float, float, float]:
            v = sorted(values) or [0.0]
            return v[len(v) // 2] * 1e3, v[min(len(v) - 1, int(len(v) * 0.99))] * 1e3, v[-1] * 1e3

        p50, p99, _ = pct(self.jitter_s)
        w50, w99, wmax = pct(self.work_s)
        return {"ticks": self.ticks, "deadline_misses": self.misses, "overruns": self.overruns,
                "late_wakeups": self.misses - self.overruns, "preempted": self.preempted,
                "jitter_p50_ms": p50, "jitter_p99_ms": p99,
                "jitter_max_ms": self.max_late_s * 1e3, "max_late_ms": self.max_late_s * 1e3,
                "work_p50_ms": w50, "work_p99_ms": w99, "work_max_ms": wmax,
                "timer_slack_1us": self.timer_slack_tight, "scheduling": dict(self.scheduling)}
