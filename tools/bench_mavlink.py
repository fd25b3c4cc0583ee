"""`python tools/bench.py mavlink --json`: one 60 s OSE evaluation of HAND_TUNED flown through the
MAVLink rig against `esm sim-vehicle` (a real subprocess, TCP on 127.0.0.1), beside the direct sim
rig's fitness for the same gains and seed.

Modes (one result each):
- speedup 1, `clock: realtime`: the vehicle free-runs at real time, the rig ticks at the mission's
  250 Hz on the wall clock (jitter/miss accounting of esm.rigs.mavlink.pacing: each miss an
  overrun -- esm's CPU -- or a late wake-up), followed in the same run by `host_baseline`: the
  same pacer, for as many ticks, with no esm and no MAVLink work per tick (its link is a socket
  nobody writes to, so each wait sleeps in select as a MAVLink wait does; the garbage collector
  off as in the flight; the vehicle process stopped). What the baseline misses, the host alone
  misses (late wake-ups: other processes, steal time). `--sched other,fifo:50` flies this row once
  per scheduling (esm.scheduling: the rig's profile key `scheduling:`, `esm sim-vehicle --sched`
  and the baseline alike), so the policies are compared in one run; each row and baseline reports
  the scheduling in force, the slowest ticks, and the host's steal time meanwhile (`steal_ms`,
  /proc/stat: time the hypervisor ran something else while this VM wanted a CPU);
- speedup K (>= 20), `clock: vehicle`: the vehicle free-runs at K x real time and the rig follows
  its time_boot_ms, each tick reading the telemetry of its own time (stale_samples counts ticks
  without a fresh ATTITUDE; lag_*_ms how far the vehicle had run ahead when a tick started, i.e.
  the command latency in vehicle time; skipped_samples the ticks' worth of telemetry given up
  when the rig fell more than `esm.rigs.mavlink.pacing.CATCH_UP_TICKS` behind; catch_ups how often);
- speedup K, `lockstep`: the vehicle runs only as far as the rig grants (same records at any speedup).
wall_s is the evaluation (connect, preflight, parameters, flight, landing, reset, restore);
`phases_s` splits it by the rig's lifecycle calls (connect: link, version, originals read, the
seed's restart; preflight; configure: the stage's tether parameters; load: the candidate's
gains; reset; flight: the engine's ticks, landing and the mission's own reset included; close:
the parameters restored, the link closed); `per_tick_us` splits each flight tick of the rig's
thread and of the vehicle's main thread (/proc schedstat; not the speedup-1 row) into `cpu`
(running), `runq` (runnable, waiting for a CPU: the host's other load) and `blocked` (the rest of
the tick's wall time: waiting for the other process, or a sleep), with `switches` (times put on a
CPU: wake-ups);
msgs_in_per_tick / msgs_out_per_tick are the MAVLink messages the rig read from / sent to the vehicle
over the whole evaluation, per tick (what each side decodes: pure-Python pymavlink with fastcrc
decodes ~150k messages/s here).
"""

from __future__ import annotations

import gc
import os
import re
import select
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _sched(text: str | None) -> Any:
    """The bench's form of a scheduling: `fifo:50`, `fifo:50+poll` (also a CPU latency request of
    0 us: idle CPUs poll), `fifo:50+mlock` (memory locked), combinable; None: as started."""
    if not text:
        return None
    from esm.scheduling import Scheduling

    policy, *extras = text.split("+")
    unknown = set(extras) - {"poll", "mlock"}
    if unknown:
        raise SystemExit(f"--sched {text}: unknown +{sorted(unknown)[0]} (expected +poll, +mlock)")
    return Scheduling.parse(policy, None, "mlock" in extras, 0 if "poll" in extras else None)


def _vehicle(speedup: float, lockstep: bool, sched: str | None = None) -> tuple[subprocess.Popen, int]:
    spec = _sched(sched)
    flags = [] if spec is None else ["--sched", f"{spec.policy.value}:{spec.priority}" if spec.priority else "other",
                                     *(["--lock-memory"] if spec.lock_memory else []),
                                     *(["--cpu-latency", str(spec.cpu_latency_us)] if spec.cpu_latency_us is not None
                                       else [])]
    cmd = [sys.executable, "-m", "esm.cli", "sim-vehicle", "--listen", "tcp:127.0.0.1:0",
           "--speedup", str(speedup), "--rig", str(ROOT / "rigs" / "sim-hexacopter.yaml"),
           *(["--lockstep"] if lockstep else []), *flags]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, cwd=ROOT,  # stopped by SIGINT, even from a
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # background shell
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.stderr is not None
    line = proc.stderr.readline()
    found = re.search(r"tcp:127\.0\.0\.1:(\d+)", line)
    if not found:
        raise RuntimeError(line)
    return proc, int(found.group(1))


def _profile(folder: Path, port: int, clock: str, lockstep: bool, sched: str | None = None) -> Path:
    text = (ROOT / "rigs" / "mavlink-sim.yaml").read_text().replace("tcp:127.0.0.1:5760", f"tcp:127.0.0.1:{port}")
    text = re.sub(r"(?m)^clock:.*$", f"clock: {clock}", text)
    text = re.sub(r"(?m)^lockstep:.*$", f"lockstep: {'true' if lockstep else 'false'}", text)
    spec = _sched(sched)
    if spec is not None:
        latency = f", cpu_latency_us: {spec.cpu_latency_us}" if spec.cpu_latency_us is not None else ""
        text += (f"scheduling: {{policy: {spec.policy.value}, priority: {spec.priority}, "
                 f"lock_memory: {'true' if spec.lock_memory else 'false'}{latency}}}\n")
    path = folder / f"bench-{clock}-{lockstep}.yaml"
    path.write_text(text)
    return path


class _IdleLink:
    """What the pacer reads in the host baseline: a connected socket nobody writes to."""

    def __init__(self) -> None:
        self.sock, self._peer = socket.socketpair()
        self.last: dict[str, Any] = {}
        self.vehicle_ms = -1
        self.received = self.sent = 0

    def pump(self, timeout_s: float = 0.0) -> int:
        if timeout_s > 0:
            select.select([self.sock], [], [], timeout_s)
        return 0

    def flush(self) -> None:
        pass

    def close(self) -> None:
        self.sock.close()
        self._peer.close()


def steal_ms() -> float:
    """The host's steal time so far [ms], all CPUs (/proc/stat; 0 where there is none)."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            fields = f.readline().split()
        return int(fields[8]) * 1000.0 / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError):
        return 0.0


def host_baseline(ticks: int, dt_s: float, sched: str | None = None) -> dict[str, Any]:
    """The real-time pacer alone for `ticks` ticks of `dt_s`, under `sched` (module docstring)."""
    from esm.rigs.mavlink.pacing import Pacer
    from esm.scheduling import scheduled

    link = _IdleLink()
    gc.collect()
    gc.freeze()
    gc.disable()
    steal0 = steal_ms()
    try:
        with scheduled(_sched(sched), "--sched"):
            pacer = Pacer("realtime", link)
            for _ in range(ticks + 1):  # the first wait starts the clock
                pacer.wait(dt_s)
    finally:
        gc.enable()
        gc.unfreeze()
        link.close()
    st = pacer.stats()
    return {"ticks": int(st["ticks"]), "deadline_misses": int(st["deadline_misses"]),
            "overruns": int(st["overruns"]), "late_wakeups": int(st["late_wakeups"]), "preempted": int(st["preempted"]),
            "jitter_p99_ms": round(st["jitter_p99_ms"], 3), "max_late_ms": round(st["max_late_ms"], 2),
            "steal_ms": round(steal_ms() - steal0), "scheduling": st["scheduling"]}


def _schedstat(path: str) -> tuple[float, float, int]:
    """One thread's (CPU s, run-queue wait s, times scheduled) from /proc (nan where unreadable)."""
    try:
        with open(path, encoding="ascii") as f:
            run_ns, wait_ns, slices = f.read().split()[:3]
        return int(run_ns) / 1e9, int(wait_ns) / 1e9, int(slices)
    except (OSError, ValueError):
        return float("nan"), float("nan"), 0


_PHASES = ("connect", "preflight", "configure_stage", "load", "reset", "close")


def _time_phases(rig: Any, vehicle_pid: int) -> dict[str, Any]:
    """Wrap the rig's lifecycle calls (instance attributes) to time them; the flight is what lies
    between the end of `reset` and the start of `close`, where both threads' schedstat is read."""
    out: dict[str, Any] = {"phases": {}, "marks": {}}
    threads = (f"/proc/self/task/{threading.get_native_id()}/schedstat", f"/proc/{vehicle_pid}/schedstat")

    def mark(name: str) -> None:
        out["marks"][name] = (time.perf_counter(), *(_schedstat(t) for t in threads))

    def wrap(name: str, call: Any) -> Any:
        def timed(*args: Any, **kwargs: Any) -> Any:
            if name == "close":
                mark("flight_end")
            t = time.perf_counter()
            try:
                return call(*args, **kwargs)
            finally:
                out["phases"][name] = out["phases"].get(name, 0.0) + time.perf_counter() - t
                if name == "reset":
                    mark("flight_start")
        return timed

    for name in _PHASES:
        setattr(rig, name, wrap(name, getattr(rig, name)))
    return out


def _breakdown(timing: dict[str, Any], wall_s: float, ticks: int) -> dict[str, Any]:
    """phases_s and per_tick_us of the module docstring."""
    phases = {("configure" if k == "configure_stage" else k): round(v, 3) for k, v in timing["phases"].items()}
    marks = timing["marks"]
    out: dict[str, Any] = {"phases_s": phases}
    if "flight_start" in marks and "flight_end" in marks and ticks:
        (t0, *a), (t1, *b) = marks["flight_start"], marks["flight_end"]
        phases["flight"] = round(t1 - t0, 3)
        phases["other"] = round(wall_s - sum(phases.values()), 3)
        per = {}
        for side, x, y in (("rig", a[0], b[0]), ("vehicle", a[1], b[1])):
            cpu, runq = (y[0] - x[0]) / ticks * 1e6, (y[1] - x[1]) / ticks * 1e6
            per[side] = {"cpu": round(cpu, 1), "runq": round(runq, 1),
                         "blocked": round((t1 - t0) / ticks * 1e6 - cpu - runq, 1),
                         "switches": round((y[2] - x[2]) / ticks, 2)}
        out["per_tick_us"] = per
    return out


def one(speedup: float, clock: str, lockstep: bool, seed: int, sim_fitness: float,
        sched: str | None = None) -> dict[str, Any]:
    from esm.control.gains import HAND_TUNED
    from esm.engine.batch import run_batch
    from esm.mission.load import load_mission
    from esm.mission.yamlsrc import load_yaml
    from esm.rigs.base import RunContext
    from esm.rigs.mavlink.rig import MavlinkRig

    proc, port = _vehicle(speedup, lockstep, sched)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            rig = MavlinkRig.from_profile(load_yaml(_profile(Path(tmp), port, clock, lockstep, sched)))
            rig.set_run_context(RunContext(Path(tmp) / "run"))
            timing = _time_phases(rig, proc.pid)
            loaded = load_mission(ROOT / "missions" / "ose.yaml")
            t0, steal0 = time.perf_counter(), steal_ms()
            rec = run_batch(loaded, rig, 1, gains=np.array(HAND_TUNED)[None], seeds=[seed])[0]
            wall, stolen = time.perf_counter() - t0, steal_ms() - steal0
            stats = rig.clock_stats()
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(10)
    res = rec.result
    realtime, dt_s = clock == "realtime", 1.0 / loaded.mission.control_rate
    out = {"speedup": speedup, "mode": "lockstep" if lockstep else f"{clock} clock", "wall_s": round(wall, 2),
           "ticks": int(stats["ticks"]), "stale_samples": int(stats["stale_samples"]),
           "msgs_in_per_tick": round(stats["messages_in"] / max(stats["ticks"], 1), 2),
           "msgs_out_per_tick": round(stats["messages_out"] / max(stats["ticks"], 1), 2),
           "jitter_p99_ms": round(stats["jitter_p99_ms"], 3) if realtime else None,
           "deadline_misses": int(stats["deadline_misses"]) if realtime else None,
           "outcome": rec.attempts[-1].describe() if rec.attempts else None,
           "fitness": round(res.fitness, 1) if res is not None else None, "sim_rig_fitness": round(sim_fitness, 1)}
    out.update(_breakdown(timing, wall, int(stats["ticks"])))
    if realtime:
        out.pop("per_tick_us", None)  # a real-time tick waits for its deadline: nothing to split
        out.update(overruns=int(stats["overruns"]), overrun_ticks=stats["overrun_ticks"],
                   max_tick_cpu_ms=round(stats["max_tick_cpu_ms"], 2), late_wakeups=int(stats["late_wakeups"]),
                   preempted=int(stats["preempted"]),
                   max_late_ms=round(stats["max_late_ms"], 2), steal_ms=round(stolen),
                   scheduling=stats["scheduling"], slowest_ticks=stats["slowest_ticks"],
                   host_baseline=host_baseline(int(stats["ticks"]), dt_s, sched))
    elif not lockstep:
        out.update(lag_median_ms=round(stats["lag_median_ms"], 1), lag_p99_ms=round(stats["lag_p99_ms"], 1),
                   lag_max_ms=round(stats["lag_max_ms"], 1),
                   skipped_samples=round(stats["skipped_ms"] / (1000.0 * dt_s)), catch_ups=int(stats["catch_ups"]),
                   rebases=int(stats["rebases"]))
    return out


def bench_mavlink(speedups: list[float], seed: int, scheds: list[str] | None = None) -> list[dict[str, Any]]:
    from esm.control.gains import HAND_TUNED
    from esm.engine.batch import run_batch
    from esm.mission.load import load_mission
    from esm.rigs.profiles import open_rig

    mission = ROOT / "missions" / "ose.yaml"
    sim = run_batch(load_mission(mission), open_rig("sim-hexacopter", mission), 1, gains=np.array(HAND_TUNED)[None],
                    seeds=[seed])[0]
    sim_fitness = sim.result.fitness if sim.result is not None else float("nan")
    out = []
    for k in speedups:
        if k == 1:
            for sched in scheds or [None]:
                out.append(one(1.0, "realtime", False, seed, sim_fitness, sched))
        else:
            out.append(one(k, "vehicle", False, seed, sim_fitness))
            out.append(one(k, "vehicle", True, seed, sim_fitness))
    return out
