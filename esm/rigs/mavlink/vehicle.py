"""`esm sim-vehicle`: serve a `SimAutopilot` over a real TCP socket, as ArduPilot SITL serves 5760.

One ground station at a time: a new connection replaces the previous one (SITL behaves the same
way on its TCP port). The vehicle's clock is sim time advanced at `speedup` times real time: tick
k (1 / control rate of the sim profile) runs no earlier than `t0 + k * dt / speedup` of the wall
clock; between ticks the server reads and answers what arrived. With `speedup` larger than the
host can keep up with, ticks run back to back (the sim never skips a tick).

Signing (`signing_key`): incoming messages must carry a valid MAVLink 2 signature with that key;
anything else (unsigned, wrong key, replayed timestamp) is dropped before the autopilot sees it,
and every outgoing message is signed. The key is never printed or logged.

Lockstep (`lockstep=True`, `--lockstep`): the vehicle's clock advances only as far as the ground
station allows -- each SYSTEM_TIME message it sends says "run up to this time_boot_ms" -- so a
flight is the same at any speedup and any host load (the way SITL runs in lockstep with its
physics backend; ArduPilot itself ignores a SYSTEM_TIME without a Unix time, so a GCS that sends
them does no harm elsewhere). What the ground station sends is handled strictly in stream order
around the permits: a message that came after a permit is handled only once the vehicle has run
as far as that permit lets it, so which tick a command or setpoint acts on is fixed by the
stream, never by how the host split it into reads or how far ahead the ground station runs (the
MAVLink rig grants one tick ahead, so that the vehicle computes tick k + 1 while the rig works on
tick k: `esm.rigs.mavlink.pacing`). While paused
the vehicle still answers, and sends its heartbeat once per wall-clock second until the first
permit of a connection: a ground station that drives the clock gets only what the ticks it grants
stream and the answers to what it sends, so what it hears is the same at any host speed (a
heartbeat timed by the wall clock would reach it at a different tick each run).

The sim's link-drop fault (`faults.link_drop_rate` of the sim profile) silences the link both ways
while it lasts; `SimVehicle.cut_link(s)` does the same on demand (tests, demos).
"""

from __future__ import annotations

import contextlib
import select
import socket
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any

from esm.rigs.mavlink.autopilot import SimAutopilot
from esm.rigs.mavlink.codec import FastMAVLink
from esm.rigs.mavlink.wire import parse_listen
from esm.scheduling import Scheduling
from esm.scheduling import apply as apply_scheduling
from esm.scheduling import restore as restore_scheduling

#: a ground station that takes none of what the vehicle sends for this long is dropped
SEND_TIMEOUT_S = 2.0


class _Buffer:
    """File-like sink for pymavlink's `MAVLink.send` (which numbers and signs each message)."""

    def __init__(self) -> None:
        self.data = bytearray()

    def write(self, b: bytes) -> None:
        self.data += b


class SimVehicle:
    """A `SimAutopilot` behind a listening TCP socket (module docstring)."""

    def __init__(self, autopilot: SimAutopilot, host: str = "127.0.0.1", port: int = 5760, *,
                 speedup: float = 1.0, signing_key: bytes | None = None, lockstep: bool = False):
        if not speedup > 0:
            raise ValueError(f"--speedup: expected a positive number, got {speedup}")
        self.ap = autopilot
        self.speedup = float(speedup)
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind((host, port))
        self.server.listen(1)
        self.server.setblocking(False)
        self.host, self.port = self.server.getsockname()[:2]
        self.client: socket.socket | None = None
        self._out = _Buffer()
        self.mav_out = FastMAVLink(self._out, srcSystem=autopilot.sysid, srcComponent=autopilot.compid)
        self.mav_in = FastMAVLink(None)
        self.mav_in.robust_parsing = True
        self.signed = signing_key is not None
        if signing_key is not None:
            for m in (self.mav_out, self.mav_in):
                m.signing.secret_key = signing_key
                m.signing.link_id = 0
                m.signing.timestamp = int((time.time() - 1420070400) * 100_000)  # 10 us since 2015
            self.mav_out.signing.sign_outgoing = True
            self.mav_in.signing.allow_unsigned_callback = None  # nothing unsigned is accepted
        self.rejected = 0  # messages dropped (bad signature or CRC)
        self._cut_until_s = -1.0
        self.running = True
        self.lockstep = lockstep
        self._dt_ms = autopilot.dt_s * 1000.0
        self.permit_ms = -1  # lockstep: the vehicle may run while time_boot_ms < permit_ms
        self._inbox: deque[Any] = deque()  # received, not handled yet (lockstep: after a permit not run yet)
        self.driven = False  # lockstep: the connected ground station grants the ticks (no wall-clock heartbeat)

    # ------------------------------------------------------------------ socket
    def _accept(self) -> None:
        try:
            conn, _ = self.server.accept()
        except BlockingIOError:
            return
        if self.client is not None:
            self.client.close()
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.setblocking(False)  # read only when select says so; a socket timeout would poll before every call
        self.client = conn
        self.driven = False  # this ground station has not sent a lockstep permit yet
        # lockstep: what the previous ground station granted and the vehicle has not run yet is
        # withdrawn -- left over, it would run at a moment set by the host's scheduling
        self.permit_ms = min(self.permit_ms, self.ap.time_boot_ms)
        self.ap.new_listener()
        self.mav_in = self._fresh_parser()
        self._inbox.clear()
        self.ap.outbox.append(self.ap.heartbeat())

    def _fresh_parser(self) -> Any:
        m = FastMAVLink(None)
        m.robust_parsing = True
        if self.signed:
            m.signing.secret_key = self.mav_out.signing.secret_key
            m.signing.allow_unsigned_callback = None
        return m

    def _drop_client(self) -> None:
        if self.client is not None:
            self.client.close()
        self.client = None

    def cut_link(self, duration_s: float) -> None:
        """Silence the link both ways for `duration_s` of sim time (the connection stays open)."""
        self._cut_until_s = self.ap.now_s + duration_s

    def _link_ok(self) -> bool:
        return self.ap.link_up and self.ap.now_s >= self._cut_until_s

    def _read(self) -> None:
        if self.client is None:
            return
        try:
            data = self.client.recv(65536)
        except (BlockingIOError, TimeoutError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop_client()
            return
        if not self._link_ok():
            return  # lost on the way
        for msg in self.mav_in.parse_buffer(data) or []:
            if msg.get_type() == "BAD_DATA":
                self.rejected += 1
            else:
                self._inbox.append(msg)

    def _handle(self) -> None:
        """Handle what came, in order; in lockstep only until a permit lets the clock run."""
        inbox = self._inbox
        while inbox:
            if self.lockstep and self._may_step():
                return  # what follows the permit acts after the ticks it grants
            msg = inbox.popleft()
            if msg.get_type() == "SYSTEM_TIME" and msg.time_unix_usec == 0:
                self.permit_ms = max(self.permit_ms, int(msg.time_boot_ms))
                self.driven = True
            else:
                self.ap.handle(msg)

    def _flush(self) -> None:
        outbox, self.ap.outbox = self.ap.outbox, []
        if self.client is None or not self._link_ok() or not outbox:
            return
        mav_out = self.mav_out
        for msg in outbox:
            if type(msg) is tuple:  # (class, fields): the tick's telemetry (SimAutopilot.outbox)
                mav_out.send_fields(msg[0], *msg[1])
            else:
                mav_out.send(msg)
        data, self._out.data = bytes(self._out.data), bytearray()
        try:
            self._send(self.client, data)
        except OSError:
            self._drop_client()

    @staticmethod
    def _send(sock: socket.socket, data: bytes) -> None:
        """All of `data` on the non-blocking `sock`; TimeoutError when the ground station has not
        taken it within SEND_TIMEOUT_S."""
        view, deadline = memoryview(data), 0.0
        while True:
            with contextlib.suppress(BlockingIOError):  # full: wait below until it can take more
                view = view[sock.send(view):]
            if not view:
                return
            now = time.perf_counter()
            deadline = deadline or now + SEND_TIMEOUT_S
            if now >= deadline or not select.select([], [sock], [], deadline - now)[1]:
                raise TimeoutError(f"the ground station took no data for {SEND_TIMEOUT_S:g} s")

    def _may_step(self) -> bool:
        return self.ap.time_boot_ms + self._dt_ms <= self.permit_ms + 1e-6

    def _wait(self, until_wall: float, until_permit: bool = False) -> None:
        """Serve the socket until `until_wall` (perf_counter seconds), or until a permit lets the
        clock run (`until_permit`)."""
        while True:
            if self._inbox:
                self._handle()
                self._flush()
            if until_permit and self._may_step():
                return
            timeout = until_wall - time.perf_counter()
            socks = [self.server] + ([self.client] if self.client is not None else [])
            readable, _, _ = select.select(socks, [], [], max(timeout, 0.0))
            if self.server in readable:
                self._accept()
            if self.client is not None and self.client in readable:
                self._read()
            if timeout <= 0:
                self._handle()
                self._flush()
                return

    # ------------------------------------------------------------------ main loop
    def run(self, max_s: float | None = None) -> None:
        """Tick at `speedup` x real time until `stop()` (or `max_s` of sim time)."""
        t0 = time.perf_counter()
        k0 = self.ap.ticks
        period = self.ap.dt_s / self.speedup
        beat = time.perf_counter()
        while self.running and (max_s is None or self.ap.now_s < max_s):
            if self.lockstep and not self._may_step():
                while self.running and not self._may_step():  # paused until the GCS lets it run
                    self._wait(time.perf_counter() + 0.05, until_permit=True)
                    if not self.driven and time.perf_counter() - beat >= 1.0:
                        beat = time.perf_counter()
                        self.ap.outbox.append(self.ap.heartbeat())
                        self._flush()
                t0, k0 = time.perf_counter(), self.ap.ticks  # pacing restarts after a pause
                if not self.running:
                    break
            else:  # no faster than `speedup` x real time (serving the socket meanwhile)
                self._wait(t0 + (self.ap.ticks - k0) * period)
            self.ap.tick()
            self._flush()

    def stop(self) -> None:
        self.running = False

    def close(self) -> None:
        self._drop_client()
        self.server.close()


def serve(rig_path: Path, listen: str, speedup: float, seed: int, signing_key_path: Path | None,
          lockstep: bool = False, vision: bool = False, sched: Scheduling | None = None) -> int:
    """The `esm sim-vehicle` command: build the vehicle, print where it listens, run until Ctrl-C
    (under `sched`, `--sched`: applied before the banner, so a refusal is the command's one line
    before anyone connects, and in force until the loop ends; esm.scheduling)."""
    from esm.mission.yamlsrc import load_yaml
    from esm.rigs.mavlink.wire import read_signing_key
    from esm.rigs.sim.profile import profile_from_source
    from esm.rigs.sim.rig import SimRig

    host, port = parse_listen(listen)
    key = read_signing_key(signing_key_path) if signing_key_path else None
    rig = SimRig(profile_from_source(load_yaml(rig_path)))
    autopilot = SimAutopilot(rig, seed, posxy_source=6 if vision else 0)
    try:
        vehicle = SimVehicle(autopilot, host, port, speedup=speedup, signing_key=key, lockstep=lockstep)
    except OSError as exc:  # the port taken, or the host not an address of this machine
        import errno

        from esm.errors import EsmError

        hint = ("another program listens there (a running esm sim-vehicle, or SITL?): stop it, or choose another "
                "port (--listen tcp:127.0.0.1:0 picks a free one)" if exc.errno == errno.EADDRINUSE else
                "give an address of this machine, e.g. tcp:127.0.0.1:5760")
        raise EsmError(f"--listen tcp:{host}:{port}: cannot listen there ({exc.strerror or exc}); "
                       f"hint: {hint}") from None
    import gc

    gc.collect()
    gc.freeze()  # later collections skip what start-up made (numba, numpy, pymavlink): no 0.1 s pauses between ticks
    try:
        before = None if sched is None else apply_scheduling(sched, "--sched", "--cpus", "--lock-memory",
                                                             "--cpu-latency")
    except BaseException:
        vehicle.close()
        raise
    print(f"esm sim-vehicle: listening on tcp:{vehicle.host}:{vehicle.port} (speedup {speedup:g}, seed {seed}, "
          f"signing {'on' if key else 'off'}, lockstep {'on' if lockstep else 'off'}, "
          f"position {'vision (EK3_SRC1_POSXY 6)' if vision else 'sim camera'}, profile {rig_path}"
          + (f", {sched.describe()}" if sched is not None else "") + ")", file=sys.stderr, flush=True)
    try:
        vehicle.run()
    except KeyboardInterrupt:
        pass
    finally:
        if before is not None:
            restore_scheduling(before)
        vehicle.close()
        nav = vehicle.ap.extnav
        if nav.enabled or nav.received or nav.ignored:  # only when external navigation was in play
            print(f"esm sim-vehicle: {nav.summary()}", file=sys.stderr, flush=True)
    return 0
