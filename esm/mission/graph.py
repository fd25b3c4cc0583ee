"""Draw a mission stage as mermaid `stateDiagram-v2` text (no graphviz needed)."""

from __future__ import annotations

from esm.mission.tree import Kind, StateTree

_MAX_LABEL = 48


def to_mermaid(tree: StateTree) -> str:
    """Nested states become `state X { ... }` blocks; transitions are labelled with their trigger
    (guard text, `after 10 s`, `on tracking_lost`, or the criterion name) and what they record."""
    ids = {path: f"s{i}" for i, path in enumerate(tree.states)}
    lines = ["stateDiagram-v2"]

    def label(text: str) -> str:
        text = text.replace(":", " ").replace("\n", " ").replace(";", ",")
        return text if len(text) <= _MAX_LABEL else text[: _MAX_LABEL - 3] + "..."

    def emit(path: str, indent: str) -> None:
        node = tree.states[path]
        sid = ids[path]
        lines.append(f'{indent}state "{node.name}" as {sid}')
        if node.kind is Kind.COMPOUND:
            lines.append(f"{indent}state {sid} {{")
            if node.initial:
                lines.append(f"{indent}    [*] --> {ids[node.initial]}")
            for child in node.children:
                emit(child, indent + "    ")
            lines.append(f"{indent}}}")
        if node.kind is Kind.FINAL:
            lines.append(f"{indent}{sid} --> [*]")

    for root in tree.roots:
        emit(root, "    ")
    lines.append(f"    [*] --> {ids[tree.initial]}")
    for path, node in tree.states.items():
        for tr in node.transitions:
            if not tr.target:
                continue
            text = tr.label
            if tr.record is not None:
                text += f" / {tr.record.value}"
            lines.append(f"    {ids[path]} --> {ids[tr.target]} : {label(text)}")
    return "\n".join(lines) + "\n"
