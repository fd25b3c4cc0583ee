"""Rig profiles: `rigs/<name>.yaml` names the plugin (`plugin: sim`) and holds its parameters.

A mission says `rig: sim-hexacopter`; the profile is looked up in the `rigs/` folder beside the
mission's folder (the repository layout), then in `./rigs`. The plugin is found by entry-point
name in group `esm.rigs` and built with `Plugin.from_profile(source)`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from esm.errors import EsmError, Problem, known_list
from esm.mission.yamlsrc import Source, load_yaml
from esm.plugins import RIGS, load_plugin


def profile_dirs(mission_path: Path) -> list[Path]:
    here = mission_path.resolve().parent
    dirs = [*[parent / "rigs" for parent in (here, *here.parents)][:4], Path.cwd() / "rigs"]
    seen: list[Path] = []
    for d in dirs:
        if d.is_dir() and d not in seen:
            seen.append(d)
    return seen


def find_profile(name: str, mission_path: Path) -> Path:
    dirs = profile_dirs(mission_path)
    for d in dirs:
        candidate = d / f"{name}.yaml"
        if candidate.is_file():
            return candidate
    known = sorted({p.stem for d in dirs for p in d.glob("*.yaml")})
    raise EsmError(f"rig profile '{name}' not found in {', '.join(map(str, dirs)) or 'any rigs/ folder'}; "
                   + known_list(known))


def open_rig(name: str, mission_path: Path) -> Any:
    path = find_profile(name, mission_path)
    source: Source = load_yaml(path)
    data = source.data
    if not isinstance(data, dict) or not isinstance(data.get("plugin"), str):
        raise EsmError(Problem(source.where(("plugin",)), "plugin",
                               "a rig profile starts with 'plugin: <name>' (an installed esm.rigs plugin)"))
    plugin = load_plugin(RIGS, data["plugin"])
    return plugin.from_profile(source)
