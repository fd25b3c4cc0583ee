"""Plugins are found by entry-point name only (groups `esm.rigs`, `esm.optimisers`).

YAML names a plugin; it never names a Python path to import. An unknown name lists what is
installed."""

from __future__ import annotations

from importlib.metadata import entry_points
from typing import Any

from esm.errors import EsmError, did_you_mean

RIGS = "esm.rigs"
OPTIMISERS = "esm.optimisers"


def available(group: str) -> list[str]:
    return sorted(ep.name for ep in entry_points(group=group))


def load_plugin(group: str, name: str) -> Any:
    """The object registered as `name` in `group` (imported on first use)."""
    matches = [ep for ep in entry_points(group=group) if ep.name == name]
    if not matches:
        installed = available(group)
        raise EsmError(f"no {group} plugin named '{name}'{did_you_mean(name, installed)}; "
                       f"installed: {', '.join(installed) or 'none'}")
    return matches[0].load()
