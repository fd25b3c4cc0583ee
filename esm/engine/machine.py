"""Build a `transitions` hierarchical machine from a resolved `StateTree`.

One machine serves every vehicle of a batch; each vehicle is its own model object. Triggers are
named `t<g>` after the engine's global transition index and are fired only by the engine, only
for the vehicles whose guard held (never one per tick). Names use `/` as separator, because the
library's default `_` breaks state names such as `motors_off`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from transitions.extensions.nesting import HierarchicalMachine, NestedState

from esm.mission.tree import SEPARATOR, Kind, StateTree, TransitionNode

BOOT = "boot"  # a model starts here; the engine's `start` trigger enters the mission's initial


class EsmState(NestedState):
    separator = SEPARATOR


class EsmMachine(HierarchicalMachine):
    state_cls = EsmState


class VehicleModel:
    """The per-vehicle model object; `state` is maintained by `transitions`."""

    def __init__(self, index: int):
        self.index = index
        self.state = BOOT

    def __repr__(self) -> str:
        return f"VehicleModel({self.index}, {self.state!r})"


Hook = Callable[[int, str], None]


def build_machine(tree: StateTree, transitions: list[TransitionNode], models: list[VehicleModel],
                  on_enter: Hook, on_exit: Hook) -> EsmMachine:
    """`transitions[g]` becomes trigger `t<g>` from its owner to its target."""

    def config(path: str) -> dict[str, Any]:
        node = tree.states[path]
        cfg: dict[str, Any] = {
            "name": node.name,
            "on_enter": [lambda ev, p=path: on_enter(ev.model.index, p)],
            "on_exit": [lambda ev, p=path: on_exit(ev.model.index, p)],
        }
        if node.kind is Kind.COMPOUND:
            cfg["children"] = [config(c) for c in node.children]
            cfg["initial"] = tree.states[node.initial].name if node.initial else None
        if node.kind is Kind.FINAL:
            cfg["final"] = True
        return cfg

    states = [{"name": BOOT}] + [config(r) for r in tree.roots]
    machine = EsmMachine(model=models, states=states, initial=BOOT, auto_transitions=False,
                         send_event=True, ignore_invalid_triggers=False)
    machine.add_transition("start", BOOT, tree.initial)
    for g, tr in enumerate(transitions):
        machine.add_transition(f"t{g}", tr.owner, tr.target)
    return machine
