"""The MAVLink rig's parameters: taking the vehicle (`esm.rigs.mavlink.custody`), PARAM_SET with
its echo, the originals saved before any change and written back at the end (a mixin of
`esm.rigs.mavlink.rig.MavlinkRig`, which owns the state: `link`, `profile`, `originals`,
`on_vehicle`, `run_dir`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from esm.errors import RigError
from esm.rigs.mavlink import custody
from esm.rigs.mavlink.originals import ORIGINALS, read_originals, write_originals


class TunablesError(RigError):
    """The profile's tunables do not fit the vehicle (a parameter it lacks, a firmware older than
    the profile maps): raised by `connect` once the link is open (`esm rig check` still prints
    its table, the reason in the "tunables readable" row)."""


class ParameterCustody:
    """Parameters and custody of `MavlinkRig` (mixin; see the module docstring)."""

    # state owned by MavlinkRig (set in its __init__ / connect)
    link: Any
    profile: Any
    profile_path: Path | None
    name: str
    run_dir: Path | None
    version: Any
    tunables: Any
    _flies: bool
    _took: bool
    log: Callable[[str], None]

    def _require_disarmed(self, what: str) -> None:
        assert self.link is not None
        if self.link.armed:
            raise RigError(f"refusing to {what} while the vehicle is armed", rig=self.name)

    def _take(self) -> None:
        """This process takes the vehicle (before its first command that changes it): recorded on
        the host (`esm.rigs.mavlink.custody`) until the vehicle is handed back; from now on the
        rig's close and abort make it safe and restore its originals."""
        if self._took:
            return
        if not self._flies:
            raise RigError("this connection flies nothing (rig check/restore): refusing to command the vehicle",
                           rig=self.name)
        assert self.run_dir is not None
        path = custody.take(self.profile.connection, self.profile.system_id, self.run_dir, self.name)
        self._took = True
        self.log(f"took the vehicle (until it is handed back: {path})")

    def hand_back(self) -> None:
        """The vehicle is disarmed and its originals confirmed: drop this folder's custody record."""
        assert self.run_dir is not None
        if custody.release(self.profile.connection, self.profile.system_id, self.run_dir):
            self.log("handed the vehicle back (originals confirmed)")

    def _set_param(self, name: str, value: float) -> None:
        assert self.link is not None
        self._take()
        got = self.link.param_set(name, value, self.profile.params.timeout, self.profile.params.retries)
        if got is None:
            raise RigError(f"PARAM_SET {name} = {value:.6g} not confirmed by the vehicle after "
                           f"{self.profile.params.retries + 1} tries", rig=self.name,
                           hint="link quality, or signing: does the vehicle accept our key?")
        self.on_vehicle[name] = float(np.float32(got))

    def _originals_path(self) -> Path:
        assert self.run_dir is not None
        return self.run_dir / ORIGINALS

    def _save_originals(self) -> None:
        """Read every parameter the rig may change and save it before anything is written; a later
        process with the same run folder keeps the first copy (the vehicle may hold candidate gains)."""
        path = self._originals_path()
        if path.is_file():
            self.originals = read_originals(path)["params"]  # a damaged file: one line, exit 2
            return  # on_vehicle stays unknown: every candidate value is written and confirmed
        assert self.link is not None
        names = [t[0] for t in self.tunables] + [n for n in self._tether_param_names()]
        values: dict[str, float] = {}
        missing = []
        for name in names:
            v = self.link.param_read(name, self.profile.params.timeout, self.profile.params.retries)
            if v is None:
                missing.append(name)
            else:
                values[name] = v
        if missing:
            raise TunablesError(f"the vehicle has no parameter {', '.join(missing)} (firmware {self.version}); "
                           "the profile's tunables must name parameters it has", rig=self.name,
                           hint="check the profile's per-version names against the firmware")
        self.originals = values
        self.on_vehicle = {k: float(np.float32(v)) for k, v in values.items()}
        write_originals(path, profile=self.name, profile_path=self.profile_path, connection=self.profile.connection,
                        system_id=self.profile.system_id, firmware=str(self.version), params=values)
        self.log(f"saved {len(values)} original parameters to {path}")

    def _tether_param_names(self) -> list[str]:
        tp = self.profile.tether_params
        return [] if tp is None else [n for n in (tp.length, tp.attach_below_centre) if n]

    def restore(self) -> list[str]:
        """Write the originals back (disarmed only); the names that could not be confirmed."""
        if self.link is None or self.originals is None:
            return []
        if self.link.armed:
            self.log("not restoring parameters: the vehicle is still armed")
            return list(self.originals)
        failed = []
        for name, value in self.originals.items():
            if self.on_vehicle.get(name) == float(np.float32(value)):
                continue
            got = self.link.param_set(name, value, self.profile.params.timeout, self.profile.params.retries)
            if got is None:
                failed.append(name)
            else:
                self.on_vehicle[name] = float(np.float32(got))
        self.log("restored the original parameters" + (f" except {', '.join(failed)}" if failed else ""))
        return failed
