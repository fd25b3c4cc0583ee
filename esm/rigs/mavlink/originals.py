"""`vehicle-params-original.json`: the parameters a vehicle had before the MAVLink rig changed any.

The rig writes the file once per run folder, before its first PARAM_SET (`MavlinkRig.connect`),
and writes its values back on every exit (`MavlinkRig.restore`, `esm rig restore RUN_DIR`). A
JSON object:
  profile        the rig profile's `name`
  profile_path   the absolute path of the profile file the rig was opened from: `esm rig restore`
                 resolves the profile's relative files (`signing_key_file`, the vision calibration
                 and source) against its folder, so a run folder restores from any working
                 directory (files older than this key: against the run folder's `rig.yaml` copy)
  connection, system_id, firmware   the vehicle it was read from
  params         {parameter name: value} -- every tunable of the profile and its tether parameters
A file that is not such an object (cut short by a full disk, edited by hand) is refused with one
line naming it (`DamagedOriginals`, an `EsmError`: exit 2): its values are what the vehicle is
given back, so a guess is never used.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from esm.errors import EsmError
from esm.files import write_atomic

ORIGINALS = "vehicle-params-original.json"


class DamagedOriginals(EsmError):
    """The originals file cannot be read as saved (exit 2, bad input: nothing is written to the vehicle)."""


def read_originals(path: Path) -> dict[str, Any]:
    """The saved record (module docstring), its `params` checked: every value a finite number."""
    hint = ("hint: the file holds the vehicle's parameters from before esm changed them; put back a good copy, or "
            "set them with a ground station from a saved parameter file and move the damaged file away")
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise DamagedOriginals(f"{path}: damaged originals file (not UTF-8 text: {exc.reason}); {hint}") from None
    except json.JSONDecodeError as exc:
        raise DamagedOriginals(f"{path}:{exc.lineno}:{exc.colno}: damaged originals file (not JSON: {exc.msg}); "
                               f"{hint}") from None
    params = data.get("params") if isinstance(data, dict) else None
    if not isinstance(params, dict) or not params:
        got = (_kind(data) if not isinstance(data, dict) else "no 'params'" if params is None else
               "an empty 'params'" if params == {} else f"'params' {_kind(params)}")
        raise DamagedOriginals(f"{path}: damaged originals file (expected an object whose 'params' maps parameter "
                               f"names to values, got {got}); {hint}")
    for name, value in params.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise DamagedOriginals(f"{path}: damaged originals file (params.{name}: expected a finite number, got "
                                   f"{json.dumps(value)[:40]}); {hint}")
    return {**data, "params": {str(k): float(v) for k, v in params.items()}}


def write_originals(path: Path, *, profile: str, profile_path: Path | None, connection: str, system_id: int,
                    firmware: str, params: dict[str, float]) -> None:
    """Write the record (module docstring) atomically."""
    record = {"profile": profile, "profile_path": str(Path(profile_path).resolve()) if profile_path else None,
              "connection": connection, "system_id": system_id, "firmware": firmware, "params": params}
    write_atomic(path, json.dumps(record, indent=1) + "\n")


def _kind(value: Any) -> str:
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return "a list"
    return json.dumps(value)[:40]
