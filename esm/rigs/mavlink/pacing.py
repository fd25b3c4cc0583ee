"""When the MAVLink rig's next tick starts: the wall clock or the vehicle's clock.

`realtime`: tick k starts at `t0 + k * dt` of the wall clock (perf_counter); the wait reads the
link meanwhile and spins the last 0.3 ms for precision. A tick that starts more than one period
late is a missed deadline, counted once: the schedule re-anchors at that tick (as
`esm.engine.clock.RealTimeClock` does), so the ticks after it keep the period instead of running
back to back to catch up (which would read the same telemetry again and again). |start -
deadline| is a tick's jitter. Each miss is attributed as the engine's clock attributes it: an
*overrun* when the tick since the previous start (engine, rig, reading the link) used more than a
period of this thread's CPU time -- esm's own cost -- else a *late wake-up* (the work fitted; the
sleep ended late or the thread was preempted: the OS or the host ran something else). The rig is
`self_paced` (`esm.rigs.base.RigCapabilities`): the engine counts ticks and never sleeps on top
of this wait.

`vehicle`: tick k stands for the vehicle's time `vt0 + k * dt` (time_boot_ms of its telemetry)
and starts when the vehicle's ATTITUDE of that time has been applied: the link applies what
arrived strictly in order, up to and including that ATTITUDE (`VehicleLink.pump_until`), and keeps
the rest for the next ticks. So a vehicle running faster than real time (a sped-up SITL or `esm
sim-vehicle --speedup K`) is followed at its own pace, engine time is vehicle time, and every tick
reads the telemetry of its own time even when the vehicle has run ahead (before, a tick took
whatever had arrived last: at speedup 20 a quarter to three quarters of the ticks reread the
previous sample and as many samples were never read). How far the vehicle was ahead when a tick
started is the tick's *lag* (`lag_*_ms`: the latency of the commands the tick sends, in vehicle
time). A rig that falls more than `CATCH_UP_TICKS` behind applies everything that waits and goes
on from the newest (the skipped vehicle time is `skipped_ms`); while no vehicle time arrives for `patience_s` of
wall time (a link outage; the profile's telemetry timeout) ticks fall back to the wall clock at
the control rate (`stalled`), and when the vehicle's clock is found far ahead (it ran on during
the outage) or behind (it rebooted) the mapping is re-based instead of rushing through the gap.
With `lockstep` the vehicle runs only as far as the rig grants (`VehicleLink.permit`, in one
write with the tick's commands), one tick ahead (`LOCKSTEP_LEAD_TICKS`): tick k grants the
vehicle's tick k + 1 and then reads the vehicle's tick k, so the vehicle computes tick k + 1 while
the engine works on tick k, and the two processes run side by side instead of taking turns. The
price is one tick (4 ms at 250 Hz) more command latency, fixed: tick k's commands act on the
vehicle's tick k + 1, because `esm sim-vehicle` handles what comes after a permit only once it has
run that far (and sends the ATTITUDE last of a tick's telemetry). The first tick after a
(re)start asks for the vehicle's time instead and waits for the answer: the vehicle answers in
order, so whatever the tick's commands brought back (a COMMAND_ACK) is read in that tick on any
host, and a flight's records do not depend on how fast either process runs. A tick whose
ATTITUDE sample is not newer than the previous tick's is a *stale sample*.

To find what a slow tick did, `realtime` keeps the `SLOWEST_TICKS` ticks that used the most CPU
(`slowest_ticks`: tick, CPU ms, run-queue wait ms, how late the next start was, and the rig's
`label` -- the engine activity of the tick), and the stats say which scheduling the loop ran under (`scheduling`,
`esm.scheduling.in_force`, read at the first tick).
"""

from __future__ import annotations

import heapq
import time
from typing import Any

from esm.scheduling import ThreadSchedStat, in_force

#: lockstep: how long one turn of the vehicle may take before the tick goes on without it (a
#: loaded host can starve either process for a while; below the profiles' 3 s heartbeat limit)
LOCKSTEP_PATIENCE_S = 2.5
#: lockstep: how many ticks ahead of the tick being read the vehicle is granted (one: the vehicle's
#: tick k + 1 runs while the engine works on tick k)
LOCKSTEP_LEAD_TICKS = 1
#: vehicle clock: a rig more than this many ticks behind the vehicle gives up the samples in between
#: and goes on from the newest (assumed: acting on telemetry older than that is worse than skipping
#: it; at 20x on a loaded host 3 ticks gave command latencies of 4 / 12 ms (median / p99) against
#: 24 / 92 ms with 25, docs/real-vehicles.md)
CATCH_UP_TICKS = 3
#: vehicle clock: a vehicle clock this far [ms] from the tick's (an outage: it ran on; a reboot:
#: it went back) re-bases the mapping instead of rushing through the gap
REBASE_MS = 1000.0
#: realtime: how many of the ticks that used the most CPU the stats list (`slowest_ticks`)
SLOWEST_TICKS = 8


class Pacer:
    def __init__(self, mode: str, link: Any, keep: int = 200_000, lockstep: bool = False, patience_s: float = 0.25):
        self.mode = mode
        self.patience_s = patience_s
        self.lockstep = lockstep
        self.link = link
        self.keep = keep
        self.jitter_s: list[float] = []
        self.lag_ms: list[float] = []
        self.skipped_ms = 0.0
        self.ticks = 0
        self.misses = 0
        self.overruns = 0
        self.preempted = 0  # late wake-ups whose tick waited on the run queue >= half a period
        self.overrun_ticks: list[int] = []  # which ticks overran (the first 50), to find what did
        self.max_tick_cpu_s = 0.0  # the most CPU one tick used (engine, rig, reading)
        self._started_cpu = 0.0  # this thread's CPU time when the previous tick started
        self.stale = 0
        self.rebases = 0
        self.stalls = 0  # vehicle clock: ticks whose telemetry did not come within the patience
        self.catch_ups = 0  # vehicle clock: times the rig gave up samples to catch up
        self.max_late_s = 0.0
        self.stalled = False  # vehicle clock: the last wait ended without the vehicle's time arriving
        self.label = ""  # what the tick being waited for did (the rig sets the engine's activity)
        self._slowest: list[tuple[float, int, float, float, str]] = []  # heap: (CPU s, tick, wait s, late s, label)
        self._schedstat: ThreadSchedStat | None = None  # realtime: the loop thread's run-queue wait
        self._waited_s = 0.0
        self.scheduling: dict[str, Any] = {}  # esm.scheduling.in_force() at the first tick
        self.restart()

    def restart(self) -> None:
        self.target_ms = float("nan")  # vehicle clock: the time_boot_ms this tick stands for
        self._k = 0
        self._t0: float | None = None
        self._vt0_ms = 0.0
        self._last_att_ms = -1

    def wait(self, dt_s: float) -> None:
        """Block until the next tick's start (reading the link); the first call starts the clock."""
        link = self.link
        now = time.perf_counter()
        if not self.lockstep:
            link.flush()  # this tick's commands (with lockstep they go out with the permit)
        if self._t0 is None:
            if not self.scheduling:
                self.scheduling = in_force()
            self._t0 = now
            self._started_cpu = time.thread_time()
            if self.mode == "realtime":
                if self._schedstat is None:
                    self._schedstat = ThreadSchedStat()
                self._waited_s = self._schedstat.read()[1]
            # lockstep: the vehicle's time asked for, which is also a barrier -- the vehicle answers in
            # order, so the answers to this tick's commands are in before the tick ends, on any host
            ask = self.lockstep or (link.vehicle_ms < 0 and self.mode != "realtime")
            self._vt0_ms = float(link.request_time(0.5) if ask else link.vehicle_ms)
            self.target_ms = self._vt0_ms
            if self.lockstep:  # the next tick runs on the vehicle while the engine works on this one
                link.permit(self._vt0_ms + LOCKSTEP_LEAD_TICKS * dt_s * 1000.0)
            return
        self._k += 1
        self.ticks += 1
        if self.mode == "realtime":
            deadline = self._t0 + self._k * dt_s
            while True:
                left = deadline - time.perf_counter()
                if left <= 0:
                    break
                link.pump(left - 0.0003 if left > 0.0006 else 0.0)
            now = time.perf_counter()
            late = now - deadline
            self.max_late_s = max(self.max_late_s, late)
            cpu = time.thread_time()
            tick_cpu = cpu - self._started_cpu
            waited = self._schedstat.read()[1] if self._schedstat is not None else 0.0
            tick_wait, self._waited_s = waited - self._waited_s, waited
            self.max_tick_cpu_s = max(self.max_tick_cpu_s, tick_cpu)
            if len(self._slowest) < SLOWEST_TICKS:
                heapq.heappush(self._slowest, (tick_cpu, self.ticks, tick_wait, late, self.label))
            elif tick_cpu > self._slowest[0][0]:
                heapq.heapreplace(self._slowest, (tick_cpu, self.ticks, tick_wait, late, self.label))
            if late > dt_s:  # missed: counted once; the schedule restarts from this tick
                self.misses += 1
                if tick_cpu > dt_s:
                    self.overruns += 1
                    if len(self.overrun_ticks) < 50:
                        self.overrun_ticks.append(self.ticks)
                elif tick_wait >= 0.5 * dt_s:
                    self.preempted += 1
                self._t0 = now - self._k * dt_s
            self._started_cpu = cpu
            if len(self.jitter_s) < self.keep:
                self.jitter_s.append(abs(late))
            link.pump()  # what came during the spin
        else:
            target = self._vt0_ms + self._k * dt_s * 1000.0
            if self.lockstep:
                link.permit(target + LOCKSTEP_LEAD_TICKS * dt_s * 1000.0)
            # lockstep: a turn may take long on a loaded host; once stalled, real-time pacing
            patience = dt_s if self.stalled else (LOCKSTEP_PATIENCE_S if self.lockstep else self.patience_s)
            self.stalled = not link.pump_until(target - 1e-6, patience)  # no vehicle time: the wall
            self.stalls += self.stalled
            lag_ms = link.newest_ms - target  # clock carries on, the link counts as stale
            if lag_ms > CATCH_UP_TICKS * dt_s * 1000.0 and not self.stalled:  # too far behind:
                link.pump()  # give up the samples between, and go on from the newest
                self.skipped_ms += link.vehicle_ms - target
                self.catch_ups += 1
                self._vt0_ms = link.vehicle_ms - self._k * dt_s * 1000.0
            elif len(self.lag_ms) < self.keep:
                self.lag_ms.append(lag_ms)
            gap_ms = link.vehicle_ms - (self._vt0_ms + self._k * dt_s * 1000.0)
            if abs(gap_ms) > REBASE_MS and link.vehicle_ms >= 0:  # outage or reboot: re-base, do not rush
                self._vt0_ms = link.vehicle_ms - self._k * dt_s * 1000.0
                self.rebases += 1
            self.target_ms = self._vt0_ms + self._k * dt_s * 1000.0
        att = link.last.get("ATTITUDE")
        t_att = att.time_boot_ms if att is not None else -1
        if t_att <= self._last_att_ms:
            self.stale += 1
        self._last_att_ms = t_att

    def close(self) -> None:
        """Let go of the thread's schedstat file (the stats stay readable)."""
        if self._schedstat is not None:
            self._schedstat.close()
            self._schedstat = None

    def age_ms(self, t_ms: float) -> float:
        """How far telemetry stamped `t_ms` lags this tick on the vehicle's clock (vehicle mode)."""
        return self.target_ms - t_ms

    def stats(self) -> dict[str, Any]:
        j = sorted(self.jitter_s) or [0.0]
        lag = sorted(self.lag_ms) or [0.0]
        return {"ticks": self.ticks, "deadline_misses": self.misses, "overruns": self.overruns,
                "late_wakeups": self.misses - self.overruns, "preempted": self.preempted,
                "overrun_ticks": list(self.overrun_ticks),
                "max_tick_cpu_ms": self.max_tick_cpu_s * 1e3, "stale_samples": self.stale,
                "messages_in": self.link.received, "messages_out": self.link.sent,
                "rebases": self.rebases, "stalls": self.stalls, "catch_ups": self.catch_ups,
                "max_late_ms": self.max_late_s * 1e3,
                "jitter_median_ms": j[len(j) // 2] * 1e3, "jitter_p99_ms": j[int(len(j) * 0.99)] * 1e3,
                "lag_median_ms": lag[len(lag) // 2], "lag_p99_ms": lag[int(len(lag) * 0.99)], "lag_max_ms": lag[-1],
                "skipped_ms": self.skipped_ms, "scheduling": dict(self.scheduling),
                "slowest_ticks": [{"tick": k, "cpu_ms": round(c * 1e3, 3), "wait_ms": round(w * 1e3, 3),
                                   "late_ms": round(lt * 1e3, 3), "label": lab}
                                  for c, k, w, lt, lab in sorted(self._slowest, reverse=True)]}
