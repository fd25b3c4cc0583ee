"""Which run folder has a vehicle: the host-side custody record of the MAVLink rig.

A rig *takes* a vehicle with its first command that changes it (a PARAM_SET -- the candidate's
gains, the stage's tether, the sim vehicle's seed -- or the first tick or reset it flies, after
preflight found the vehicle disarmed on the floor). From then on the vehicle may hold that run's
candidate gains, and the run folder's `vehicle-params-original.json` holds the vehicle's own.
The rig hands the vehicle back when it has made it safe and confirmed every original parameter
(the normal end, an abort, `esm rig restore RUN_DIR`). A process that dies in between (SIGKILL,
power, a crash) leaves the record behind, and the next connection to the same vehicle reads it:

- the same run folder (`esm run --resume RUN_DIR`): the run still owns the vehicle, makes it
  safe if it is armed, and flies on;
- `esm rig restore RUN_DIR` of that folder: writes the originals back and removes the record;
- anything else (a new run, `--gains`, `esm rig check`): refused with one line naming the folder
  (`esm rig restore RUN_DIR`), since the parameters the new connection would save as "originals"
  may be a candidate's.

A vehicle is its profile's `connection` and `system_id` on this host. The records are files
`vehicles/<connection>-sys<N>.json` under the state directory: `$ESM_STATE_DIR`, else
`$XDG_STATE_HOME/esm`, else `~/.local/state/esm` (the XDG base-directory default).
"""

from __future__ import annotations

import json
import os
import re
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from esm.errors import EsmError
from esm.files import write_atomic


@dataclass(frozen=True)
class Custody:
    """One vehicle taken by one run folder (`run_dir` absolute)."""

    connection: str
    system_id: int
    run_dir: str
    profile: str
    since: str  # local time, ISO 8601 to the second
    pid: int


def state_dir() -> Path:
    """esm's per-user state directory (module docstring)."""
    if os.environ.get("ESM_STATE_DIR"):
        return Path(os.environ["ESM_STATE_DIR"])
    xdg = os.environ.get("XDG_STATE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".local" / "state") / "esm"


def record_path(connection: str, system_id: int) -> Path:
    """The record of the vehicle at `connection` with `system_id`."""
    slug = re.sub(r"[^A-Za-z0-9._-]+", "_", connection).strip("_") or "vehicle"
    return state_dir() / "vehicles" / f"{slug}-sys{int(system_id)}.json"


def holder(connection: str, system_id: int) -> Custody | None:
    """The run folder that took this vehicle and has not handed it back, or None."""
    path = record_path(connection, system_id)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise EsmError(f"{path}: cannot read the vehicle's custody record: {exc.strerror}") from None
    try:
        data = json.loads(text)
        held = Custody(**data)
        if held.connection != connection or held.system_id != int(system_id):
            raise ValueError("another vehicle")
    except (ValueError, TypeError) as exc:
        raise EsmError(f"{path}: damaged custody record ({exc}); once the vehicle's parameters are known "
                       "to be its own, delete the file") from None
    return held


def take(connection: str, system_id: int, run_dir: Path, profile: str) -> Path:
    """Record that `run_dir` has the vehicle (before the first command that changes it)."""
    path = record_path(connection, system_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    held = Custody(connection, int(system_id), str(Path(run_dir).resolve()), profile,
                   time.strftime("%Y-%m-%dT%H:%M:%S"), os.getpid())
    write_atomic(path, json.dumps(asdict(held), indent=1) + "\n")
    return path


def release(connection: str, system_id: int, run_dir: Path) -> bool:
    """Hand the vehicle back (its originals confirmed): remove the record if `run_dir` holds it."""
    held = holder(connection, system_id)
    if held is None or held.run_dir != str(Path(run_dir).resolve()):
        return False
    record_path(connection, system_id).unlink(missing_ok=True)
    return True


def refusal(held: Custody, path: Path) -> str:
    """The one line a connection to a vehicle another run folder holds is refused with."""
    return (f"the vehicle may hold candidate gains from {held.run_dir} (taken {held.since} by process "
            f"{held.pid}, never handed back): run `esm rig restore {held.run_dir}` first "
            f"(if that folder is gone: set the vehicle's parameters by hand, then delete {path})")
