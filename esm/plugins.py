"""Plugins are found by entry-point name only (groups `esm.rigs`, `esm.optimisers`).

YAML names a plugin; it never names a Python path to import. An unknown name lists what is
installed."""

from __future__ import annotations

from functools import cache
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from esm.errors import EsmError, did_you_mean

RIGS = "esm.rigs"
OPTIMISERS = "esm.optimisers"


@cache
def _entries(group: str) -> tuple[EntryPoint, ...]:
    """The group's entry points, read once per process: scanning the installed distributions
    costs ~3 ms, and an experiment restores its optimiser by name every generation."""
    return tuple(entry_points(group=group))


def available(group: str) -> list[str]:
    return sorted(ep.name for ep in _entries(group))


def load_plugin(group: str, name: str) -> Any:
    """The object registered as `name` in `group` (imported on first use)."""
    matches = [ep for ep in _entries(group) if ep.name == name]
    if not matches:
        installed = available(group)
        raise EsmError(f"no {group} plugin named '{name}'{did_you_mean(name, installed)}; "
                       f"installed: {', '.join(installed) or 'none'}")
    return matches[0].load()
