"""Rig profiles: `rigs/<name>.yaml` names the plugin (`plugin: sim`) and holds its parameters.

A mission says `rig: sim-hexacopter`; the profile is found like a mission's files, first match
wins (`profile_dirs`):
  1. beside the mission: `<mission folder>/<name>.yaml`, then `<mission folder>/rigs/<name>.yaml`;
  2. a `rigs/` folder in a parent of the mission's folder (up to four levels: the repository
     layout `missions/…` + `rigs/…`), then `./rigs` of the working directory;
  3. the profiles that ship with esm: `esm/rigs/profiles/` of an installed wheel (setup.py's
     build step copies the top-level `rigs/*.yaml` there), else the `rigs/` folder of the
     checkout the `esm` package is imported from (the README's `pip install -e .`) — so a
     mission copied anywhere still finds `sim-hexacopter`.
The plugin is found by entry-point name in group `esm.rigs` and built with
`Plugin.from_profile(source)`, which validates the whole profile (`esm.rigs.schema`) and opens
nothing (`esm check` uses `check_rig` to validate a mission's rig without flying).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from esm.errors import EsmError, Location, Problem, known_list
from esm.mission.yamlsrc import Source, load_yaml
from esm.plugins import RIGS, available, load_plugin


def shipped_dir() -> Path | None:
    """The profiles that ship with esm: `esm/rigs/profiles/` of an installed wheel when present,
    else the checkout's `rigs/` beside the `esm` package (editable installs and source trees)."""
    here = Path(__file__).resolve().parent
    for d in (here / "profiles", here.parent.parent / "rigs"):
        if d.is_dir() and any(d.glob("*.yaml")):
            return d
    return None


def profile_dirs(mission_path: Path) -> list[Path]:
    """Folders searched for `<name>.yaml`, in order (see the module docstring)."""
    here = Path(mission_path).resolve().parent
    dirs = [here, *[parent / "rigs" for parent in (here, *here.parents)][:5], Path.cwd() / "rigs"]
    shipped = shipped_dir()
    if shipped is not None:
        dirs.append(shipped)
    seen: list[Path] = []
    for d in dirs:
        if d.is_dir() and d not in seen:
            seen.append(d)
    return seen


def _is_profile(path: Path) -> bool:
    """A YAML file that starts a rig profile (`plugin:` at the top), not a mission beside it."""
    if not path.is_file():
        return False
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    return any(line.startswith("plugin:") for line in head.splitlines())


def find_profile(name: str, mission_path: Path, where: Location | None = None) -> Path:
    """`rigs/<name>.yaml` near the mission (or `name` itself when it is a path to a .yaml file);
    `where`: the location of the `rig:` key that names it, for the error when there is none."""
    if name.endswith((".yaml", ".yml")) and Path(name).is_file():
        return Path(name)
    dirs = profile_dirs(mission_path)
    for d in dirs:
        candidate = d / f"{name}.yaml"
        if candidate.is_file() and (d.name == "rigs" or d == shipped_dir() or _is_profile(candidate)):
            return candidate
    known = sorted({p.stem for d in dirs for p in d.glob("*.yaml") if _is_profile(p)})
    text = (f"rig profile '{name}' not found in {', '.join(map(str, dirs)) or 'any rigs/ folder'}; "
            + known_list(known) + " (hint: put rigs/<name>.yaml beside the mission or name a known rig)")
    raise EsmError(Problem(where, "rig", text) if where is not None else text)


def refuse_pool_for_exclusive(rig_name: str, mission_path: Path, executor: str, capabilities: Any = None) -> None:
    """EsmError when `executor` (not `local`) would fly the mission's rig `rig_name` from several
    processes and the rig is `RigCapabilities.exclusive` (one vehicle, or real time), whatever
    its name. `capabilities`: the rig's, if already opened."""
    if executor == "local":
        return
    caps = capabilities if capabilities is not None else open_rig(rig_name, mission_path).capabilities
    if caps.exclusive:
        raise EsmError(f"--executor {executor}: {mission_path} flies on rig '{rig_name}', which flies one vehicle "
                       f"(max_batch {caps.max_batch}{', real time' if caps.realtime else ''}) -- several processes "
                       "would fly it at once; use --executor local")


def open_rig(name: str, mission_path: Path, where: Location | None = None) -> Any:
    """The rig of profile `name` for the mission at `mission_path` (validated, not connected)."""
    return _build(load_yaml(find_profile(name, mission_path, where)))


def check_rig(name: str, mission_path: Path, where: Location | None = None) -> Path:
    """Validate the rig profile a mission names (every problem located); returns the file used."""
    path = find_profile(name, mission_path, where)
    rig = _build(load_yaml(path))
    close = getattr(rig, "close", None)
    if callable(close):
        close()
    return path


def _build(source: Source) -> Any:
    data = source.data
    if not isinstance(data, dict) or not isinstance(data.get("plugin"), str):
        raise EsmError(Problem(source.where(("plugin",)) if isinstance(data, dict) else source.where(()), "plugin",
                               "a rig profile starts with 'plugin: <name>' (an installed esm.rigs plugin; "
                               f"installed: {', '.join(available(RIGS))})"))
    try:
        plugin = load_plugin(RIGS, data["plugin"])
    except EsmError as exc:
        raise EsmError(Problem(source.where(("plugin",)), "plugin", str(exc))) from None
    from_profile = getattr(plugin, "from_profile", None)
    if not callable(from_profile):
        usable = [n for n in available(RIGS) if callable(getattr(_try_load(n), "from_profile", None))]
        raise EsmError(Problem(source.where(("plugin",)), "plugin",
                               f"rig plugin '{data['plugin']}' is not built from a profile (the scripted rig "
                               f"replays trajectories: esm run --dry-run --trajectory T); profile plugins: "
                               f"{', '.join(usable)}"))
    return from_profile(source)


def _try_load(name: str) -> Any:
    try:
        return load_plugin(RIGS, name)
    except Exception:  # a broken third-party plugin must not hide the message about this one
        return None
