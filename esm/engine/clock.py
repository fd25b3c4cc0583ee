"""Engine clocks. Timeouts (`after:`) read the engine clock, never wall-clock threads.

`SimClock` advances as fast as the host allows (deterministic); `RealTimeClock` paces ticks at
the control rate and accounts for missed deadlines and jitter (the real-vehicle case).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Protocol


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


@dataclass
class RealTimeClock:
    """Fixed-rate wall-clock pacing. A tick that starts later than its deadline by more than one
    period is a deadline miss; `jitter_s` keeps |actual - scheduled| start times."""

    dt_s: float
    ticks: int = 0
    misses: int = 0
    max_late_s: float = 0.0
    jitter_s: list[float] = field(default_factory=list)
    _t0: float = field(default_factory=time.perf_counter)
    keep_jitter: int = 100_000

    @property
    def now_s(self) -> float:
        return self.ticks * self.dt_s

    def tick(self) -> float:
        self.ticks += 1
        deadline = self._t0 + self.ticks * self.dt_s
        now = time.perf_counter()
        if now < deadline:
            time.sleep(deadline - now)
            now = time.perf_counter()
        late = now - deadline
        self.max_late_s = max(self.max_late_s, late)
        if late > self.dt_s:
            self.misses += 1
        if len(self.jitter_s) < self.keep_jitter:
            self.jitter_s.append(abs(late))
        return self.now_s

    def stats(self) -> dict[str, float]:
        j = sorted(self.jitter_s) or [0.0]
        return {"ticks": self.ticks, "deadline_misses": self.misses, "max_late_ms": self.max_late_s * 1e3,
                "jitter_median_ms": j[len(j) // 2] * 1e3, "jitter_p99_ms": j[int(len(j) * 0.99)] * 1e3}
