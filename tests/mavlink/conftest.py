"""Real `esm sim-vehicle` processes on free 127.0.0.1 ports, profiles pointing at them, a TCP
proxy that can cut the link, and the triggers of the fault tests. Nothing of MAVLink is mocked:
every test talks over real sockets.

Faults are injected at a moment of the flight, never of the wall clock: a lockstep flight takes
well under a second of wall time on a fast host and many seconds on a loaded one, so "0.3 s after
take-off" was mid-flight on one host and after the landing on another. `OnEnter` (an engine
observer) acts at the tick the engine enters a state of the mission (engine time is the vehicle's
time in lockstep); `Proxy.at_vehicle_ms` acts when the vehicle's own clock (time_boot_ms of its
ATTITUDE) passes a time counted from its "Takeoff to" message, for an `esm run` in another
process."""

from __future__ import annotations

import contextlib
import os
import re
import select
import shutil
import signal
import socket
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).parent.parent.parent
SPEEDUP = 100.0  # lockstep flights run as fast as the two processes take turns; the cap rarely binds
#: a free-running (not lockstep) vehicle's speed: one the rig can follow on a loaded host
FREE_SPEEDUP = 4.0


def sigint_default() -> None:
    """`preexec_fn` of the processes these tests stop with SIGINT (Ctrl-C): a pytest started in the
    background inherits SIGINT ignored, and so would they (Python keeps an ignored SIGINT)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


class Vehicle:
    """One `esm sim-vehicle` subprocess; `port` is where it listens."""

    def __init__(self, *args: str, port: int = 0, lockstep: bool = True, speedup: float = SPEEDUP,
                 seed: int = 0):
        cmd = [sys.executable, "-m", "esm.cli", "sim-vehicle", "--listen", f"tcp:127.0.0.1:{port}",
               "--speedup", str(speedup), "--seed", str(seed), "--rig", str(ROOT / "rigs" / "sim-hexacopter.yaml"),
               *(["--lockstep"] if lockstep else []), *args]
        self.proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, cwd=ROOT, preexec_fn=sigint_default,
                                     env={**os.environ, "PYTHONPATH": str(ROOT)})
        assert self.proc.stderr is not None
        line = self.proc.stderr.readline()
        found = re.search(r"listening on tcp:127\.0\.0\.1:(\d+)", line)
        if not found:
            self.proc.kill()
            raise RuntimeError(f"esm sim-vehicle did not start: {line}{self.proc.stderr.read()}")
        self.port = int(found.group(1))
        self.banner = line

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture
def vehicle() -> Iterator[Vehicle]:
    v = Vehicle()
    yield v
    v.stop()


@pytest.fixture(scope="module")
def shared_vehicle() -> Iterator[Vehicle]:
    """One vehicle for several tests: every MAVLink flight restarts it from its seed (SIM_SEED)."""
    v = Vehicle()
    yield v
    v.stop()


def write_profile(folder: Path, port: int, name: str = "mavlink-test", **changes: str) -> Path:
    """rigs/mavlink-sim.yaml pointed at `port`; `changes` replace top-level keys (YAML text)."""
    text = (ROOT / "rigs" / "mavlink-sim.yaml").read_text().replace("tcp:127.0.0.1:5760", f"tcp:127.0.0.1:{port}")
    text = text.replace("name: mavlink-sim", f"name: {name}")
    for key, value in changes.items():
        text, n = re.subn(rf"(?m)^{key}:.*\n(?:[ \t]+.*\n)*", f"{key}: {value}\n", text)
        if n == 0:
            text += f"{key}: {value}\n"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.yaml"
    path.write_text(text)
    return path


_ATTITUDE, _STATUSTEXT = 30, 253  # MAVLink message ids


class Proxy:
    """A TCP relay 127.0.0.1:port -> the vehicle that can drop everything both ways (`cut` until
    `restore`), and that reads the vehicle's clock from the frames it relays (`vehicle_ms`: the
    latest ATTITUDE's time_boot_ms; `takeoff_ms`: the vehicle's time at its "Takeoff to") so a
    test can act at a moment of the flight (`at_vehicle_ms`). A connection the vehicle refuses
    (it is restarting) is closed: the rig connects again."""

    def __init__(self, target_port: int):
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.target = target_port
        self.cutting = False
        self.vehicle_ms = -1
        self.takeoff_ms: int | None = None
        self._frames = bytearray()  # the vehicle's stream not yet walked (a frame split across reads)
        self._due: list[tuple[int, Callable[[], None]]] = []
        self.running = True
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def cut(self) -> None:
        """From now on nothing reaches either side (the connections stay open)."""
        self.cutting = True

    def restore(self) -> None:
        self.cutting = False

    def at_vehicle_ms(self, after_takeoff_ms: int, action: Callable[[], None]) -> None:
        """Run `action` (on the relay's thread, before the frame that passed the time is relayed)
        once the vehicle's clock passes `after_takeoff_ms` after its "Takeoff to"."""
        self._due.append((after_takeoff_ms, action))

    def _walk(self, data: bytes) -> None:
        """The vehicle's clock and take-off from its MAVLink 2 frames (unsigned, as the tests fly)."""
        buf = self._frames
        buf += data
        i = 0
        while len(buf) - i >= 12:
            if buf[i] != 0xFD:
                i += 1
                continue
            end = i + 12 + buf[i + 1] + (13 if buf[i + 2] & 1 else 0)
            if end > len(buf):
                break
            msg_id = buf[i + 7] | buf[i + 8] << 8 | buf[i + 9] << 16
            payload = bytes(buf[i + 10:i + 10 + buf[i + 1]]) + bytes(51)  # MAVLink 2 cuts trailing zeros
            if msg_id == _ATTITUDE:
                self.vehicle_ms = int.from_bytes(payload[:4], "little")
            elif msg_id == _STATUSTEXT and payload[1:11] == b"Takeoff to" and self.takeoff_ms is None:
                self.takeoff_ms = max(self.vehicle_ms, 0)
            i = end
        del buf[:i]
        while self._due and self.takeoff_ms is not None:
            after, action = self._due[0]
            if self.vehicle_ms < self.takeoff_ms + after:
                break
            self._due.pop(0)
            action()

    def _run(self) -> None:
        pairs: dict[socket.socket, socket.socket] = {}
        upstreams: set[socket.socket] = set()
        while self.running:
            readable, _, _ = select.select([self.server, *pairs], [], [], 0.05)
            for s in readable:
                if s is self.server:
                    client, _ = self.server.accept()
                    try:
                        upstream = socket.create_connection(("127.0.0.1", self.target))
                    except OSError:
                        client.close()
                        continue
                    pairs[client], pairs[upstream] = upstream, client
                    upstreams.add(upstream)
                    self._frames.clear()
                    continue
                try:
                    data = s.recv(65536)
                except OSError:
                    data = b""
                other = pairs.get(s)
                if not data or other is None:
                    for x in (s, other):
                        if x is not None:
                            pairs.pop(x, None)
                            upstreams.discard(x)
                            x.close()
                    continue
                if s in upstreams:
                    self._walk(data)
                if not self.cutting:
                    with contextlib.suppress(OSError):
                        other.sendall(data)
        for s in pairs:
            s.close()
        self.server.close()

    def stop(self) -> None:
        self.running = False
        self.thread.join(2)


class OnEnter:
    """An engine observer (`esm.engine.observer.Observer`) that runs `action` once, at the tick the
    vehicle enters the mission state `path` (e.g. "flight/legs/leg2"): a moment of the flight,
    the same on any host. `t_s` is the engine's time then (None until it fired)."""

    vehicles = np.zeros(0, dtype=np.int64)  # no samples: state entries only

    def __init__(self, path: str, action: Callable[[], None]):
        self.path, self.action = path, action
        self.t_s: float | None = None

    def on_start(self, engine: Any) -> None:
        pass

    def on_samples(self, engine: Any, t_s: np.ndarray, values: np.ndarray, truth: np.ndarray | None) -> None:
        pass

    def on_enter(self, engine: Any, vehicle: int, path: str, t_s: float) -> None:
        if path == self.path and self.t_s is None:
            self.t_s = t_s
            self.action()

    def on_finish(self, engine: Any) -> None:
        pass


@pytest.fixture
def run_dir(tmp_path: Path) -> Path:
    """The folder a test's rig keeps its files in (handed over with `RunContext`, as an experiment does)."""
    return tmp_path / "run"


SHORT = """extends: library/paper.yaml
name: short
doc: OSE with 0.5 s holds (3 s of legs) for MAVLink tests.
waypoint_sets:
  ose: {hold: 0.5 s}
"""


@pytest.fixture(scope="module")
def missions(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The mission library, the acceptance mission and `short.yaml` (OSE with 0.5 s holds) in a
    temporary folder."""
    folder = tmp_path_factory.mktemp("missions") / "missions"
    shutil.copytree(ROOT / "missions" / "library", folder / "library")
    shutil.copy(ROOT / "missions" / "acceptance.yaml", folder / "acceptance.yaml")
    (folder / "short.yaml").write_text(SHORT)
    return folder
