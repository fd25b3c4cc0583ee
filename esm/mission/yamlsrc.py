"""Safe YAML reading with a source location for every value.

`load_yaml` turns a mission file into plain Python data (dict / list / str / int / float / bool /
None) plus two maps from a field path (str keys, int sequence indices) to a 1-based `Location`.
It composes PyYAML's node graph with a `yaml.SafeLoader` subclass and builds the data itself, so
no object is ever constructed from a tag.

Scalars follow the YAML 1.2 core schema, not PyYAML's YAML 1.1 default:
- booleans are only `true|True|TRUE|false|False|FALSE` (`yes/no/on/off/y/n` stay str);
- nulls are `null|Null|NULL|~` and the empty scalar;
- ints are decimal `[-+]?[0-9]+` (leading zeros are decimal: `0755` is 755), `0o17`, `0x1F`;
  no `0b`, no `1_000`, no sexagesimal `1:30` (those stay str);
- floats are `1.5`, `.5`, `5.`, `1e3`, `-.inf`, `.nan`; timestamps stay str.
Merge keys `<<` work as in YAML 1.1; every problem found is reported in one `EsmError`.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from yaml.nodes import MappingNode, Node, ScalarNode, SequenceNode

from esm.errors import EsmError, Location, Problem

__all__ = ["Source", "field_path", "load_yaml"]

FieldPath = tuple[str | int, ...]

_P = "tag:yaml.org,2002:"
STR, INT, FLOAT, BOOL, NULL = (_P + t for t in ("str", "int", "float", "bool", "null"))
MAP, SEQ, MERGE = _P + "map", _P + "seq", _P + "merge"
_SCALAR_TAGS = {STR, INT, FLOAT, BOOL, NULL}

_NULL = re.compile(r"(?:null|Null|NULL|~|)\Z")
_BOOL = re.compile(r"(?:true|True|TRUE|false|False|FALSE)\Z")
_INT = re.compile(r"(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)\Z")
_FLOAT = re.compile(
    r"(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
    r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))\Z"
)
_PLAIN = "missions hold plain data"
_KIND = {ScalarNode: "a scalar", SequenceNode: "a sequence", MappingNode: "a mapping"}


@dataclass(frozen=True)
class Source:
    """A parsed YAML file: plain `data` and where each part of it was written.

    `locations[path]` is where the value at `path` starts (`()` is the document root);
    `key_locations[path]` is where the key of a mapping entry starts. Paths use str for mapping
    keys and int for sequence indices, e.g. `('states', 'flight', 'legs', 0, 'to')`.
    """

    path: str
    data: Any
    locations: dict[FieldPath, Location]
    key_locations: dict[FieldPath, Location]

    def where(self, path: Sequence[str | int], *, key: bool = False) -> Location | None:
        """Location of `path` (of its key with `key=True`, where it has one); falls back to the
        nearest ancestor that has one, so any pydantic error `loc` maps somewhere."""
        p = tuple(path)
        for n in range(len(p), -1, -1):
            prefix = p[:n]
            loc = self.key_locations.get(prefix) if key else None
            loc = loc or self.locations.get(prefix)
            if loc is not None:
                return loc
        return None


def field_path(path: Sequence[str | int]) -> str:
    """Dotted form used in messages: `('states', 'flight', 'legs', 0, 'to')` →
    `states.flight.legs[0].to`; `()` → `''`."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def load_yaml(
    path: str | Path,
    *,
    text: str | None = None,
    max_bytes: int = 1_000_000,
    max_nodes: int = 200_000,
) -> Source:
    """Read (unless `text` is given) and parse one YAML document into a `Source`.

    `max_bytes` bounds the UTF-8 size of the file in bytes; `max_nodes` bounds the number of
    nodes (scalars, keys, sequences, mappings) after alias expansion, counted on the composed
    graph without expanding it. Raises `EsmError` listing every problem found.
    """
    name = str(path)
    top = Location(name, 1, 1)
    if text is None:
        text = _read(name, max_bytes)
    else:
        size = len(text.encode("utf-8", "surrogatepass"))
        if size > max_bytes:
            raise EsmError(Problem(top, "", _too_big(size, max_bytes)))
    loader: _Loader | None = None
    try:
        loader = _Loader(text)
        root = _compose_single(loader, name)
        if root is None:
            return Source(name, None, {(): top}, {})
        return _Builder(name, loader.aliases, max_nodes).run(root)
    except yaml.MarkedYAMLError as e:
        raise EsmError(_syntax_problem(name, e)) from None
    except yaml.reader.ReaderError as e:
        raise EsmError(_reader_problem(name, text, e)) from None
    except RecursionError:
        raise EsmError(Problem(top, "", "the document is nested too deeply")) from None
    finally:
        if loader is not None:
            loader.dispose()


def _read(name: str, max_bytes: int) -> str:
    """The file's text; `EsmError` when it is unreadable, too big or not UTF-8."""
    top = Location(name, 1, 1)
    try:
        with open(name, "rb") as f:
            raw = f.read(max_bytes + 1)
            if len(raw) > max_bytes:
                size = os.fstat(f.fileno()).st_size
                raise EsmError(Problem(top, "", _too_big(max(size, len(raw)), max_bytes)))
    except OSError as e:
        raise EsmError(Problem(top, "", f"cannot read the file: {e.strerror or e}")) from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        before = raw[: e.start]
        line = before.count(b"\n") + 1
        col = len(before[before.rfind(b"\n") + 1 :].decode("utf-8", "replace")) + 1
        msg = f"the file is not UTF-8 text (byte 0x{raw[e.start]:02x})"
        raise EsmError(Problem(Location(name, line, col), "", msg)) from None


def _too_big(size: int, limit: int) -> str:
    def fmt(n: int) -> str:
        return f"{n / 1e6:.1f} MB" if n >= 1e6 else f"{n / 1e3:.1f} kB" if n >= 1e3 else f"{n} B"

    a, b = fmt(size), fmt(limit)
    if a == b:
        a, b = f"{size} B", f"{limit} B"
    return f"the file is {a}; the limit is {b}"


def _mark(name: str, mark: yaml.Mark) -> Location:
    return Location(name, mark.line + 1, mark.column + 1)


def _syntax_problem(name: str, e: yaml.MarkedYAMLError) -> Problem:
    mark = e.problem_mark or e.context_mark
    loc = _mark(name, mark) if mark else Location(name, 1, 1)
    syntax = isinstance(e, yaml.scanner.ScannerError | yaml.parser.ParserError)
    msg = ("YAML syntax error: " if syntax else "") + str(e.problem or e.context)
    if e.context and e.context.startswith("found duplicate anchor") and e.context_mark:
        anchor = e.context.split()[3].rstrip(";")
        msg = f"duplicate anchor '&{anchor[1:-1]}' (first at line {e.context_mark.line + 1})"
    elif e.problem and e.context:
        cm = e.context_mark
        at = f" at line {cm.line + 1}, column {cm.column + 1}" if cm and cm != mark else ""
        msg += f" ({e.context}{at})"
    return Problem(loc, "", msg)


def _reader_problem(name: str, text: str, e: yaml.reader.ReaderError) -> Problem:
    pos = min(max(e.position, 0), len(text))
    line = text.count("\n", 0, pos) + 1
    col = pos - (text.rfind("\n", 0, pos) + 1) + 1
    msg = f"character U+{e.character:04X} is not allowed in YAML text"
    return Problem(Location(name, line, col), "", msg)


class _Loader(yaml.SafeLoader):
    """Composes nodes only. Plain scalars resolve by the YAML 1.2 core schema; an alias becomes a
    fresh node (its start mark is where `*name` is written) sharing its target's `value`."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self.aliases: dict[int, tuple[Node, Node, str]] = {}  # id(alias) -> (alias, target, name)

    def resolve(self, kind: type, value: str | None, implicit: tuple[bool, bool]) -> str:
        if kind is ScalarNode:
            if not implicit[0] or value is None:
                return STR
            for tag, rx in ((NULL, _NULL), (BOOL, _BOOL), (INT, _INT), (FLOAT, _FLOAT)):
                if rx.match(value):
                    return tag
            return MERGE if value == "<<" else STR
        return SEQ if kind is SequenceNode else MAP

    def compose_node(self, parent: Node | None, index: Any) -> Node:
        if not self.check_event(yaml.AliasEvent):
            return super().compose_node(parent, index)
        event = self.peek_event()
        target = super().compose_node(parent, index)
        alias = type(target)(target.tag, target.value, event.start_mark, event.end_mark)
        self.aliases[id(alias)] = (alias, target, event.anchor)
        return alias


def _compose_single(loader: _Loader, name: str) -> Node | None:
    loader.get_event()  # stream start
    root = None if loader.check_event(yaml.StreamEndEvent) else loader.compose_document()
    if not loader.check_event(yaml.StreamEndEvent):
        loc = _mark(name, loader.peek_event().start_mark)
        msg = "found a second document; a mission file holds exactly one document"
        raise EsmError(Problem(loc, "", msg))
    return root


class _Builder:
    """Turns a composed node graph into plain data, recording locations and problems."""

    def __init__(self, name: str, aliases: dict[int, tuple[Node, Node, str]], max_nodes: int):
        self.name, self.aliases, self.max_nodes = name, aliases, max_nodes
        self.locations: dict[FieldPath, Location] = {}
        self.key_locations: dict[FieldPath, Location] = {}
        self.problems: dict[tuple[Location, str], Problem] = {}  # deduplicated, in order found

    def run(self, root: Node) -> Source:
        sizes: dict[int, int] = {}
        total = self._size(root, sizes, set())
        if total > self.max_nodes:
            msg = (f"the document expands to {total:,} nodes through aliases; "
                   f"the limit is {self.max_nodes:,}")
            raise EsmError(Problem(self._loc(root), "", msg))
        data = self._build(root, ())
        if self.problems:
            raise EsmError(list(self.problems.values()))
        return Source(self.name, data, self.locations, self.key_locations)

    def _loc(self, node: Node) -> Location:
        return _mark(self.name, node.start_mark)

    def _problem(self, node: Node, path: FieldPath, message: str) -> None:
        loc = self._loc(node)
        self.problems.setdefault((loc, message), Problem(loc, field_path(path), message))

    def _size(self, node: Node, sizes: dict[int, int], active: set[int]) -> int:
        """Nodes in the alias-expanded tree under `node`; each distinct node is visited once."""
        alias = self.aliases.get(id(node))
        target = alias[1] if alias else node
        key = id(target)
        if key in sizes:
            return sizes[key]
        if key in active:
            name = alias[2] if alias else ""
            msg = f"alias '*{name}' is used inside its own anchor; recursive data is not allowed"
            raise EsmError(Problem(self._loc(node), "", msg))
        active.add(key)
        n = 1
        if isinstance(target, SequenceNode):
            n += sum(self._size(item, sizes, active) for item in target.value)
        elif isinstance(target, MappingNode):
            for k, v in target.value:
                n += self._size(k, sizes, active) + self._size(v, sizes, active)
        active.discard(key)
        sizes[key] = n
        return n

    def _tag_ok(self, node: Node, path: FieldPath) -> bool:
        """False (with a problem) if the node's tag is not a core tag fitting its kind."""
        tag = node.tag
        fits = {ScalarNode: _SCALAR_TAGS, SequenceNode: {SEQ}, MappingNode: {MAP}}[type(node)]
        if tag in fits or (tag == MERGE and node.value == "<<"):
            return True
        shown = "!!" + tag[len(_P):] if tag.startswith(_P) else tag
        if tag in (*_SCALAR_TAGS, SEQ, MAP):
            self._problem(node, path, f"YAML tag '{shown}' cannot be used on {_KIND[type(node)]}")
        else:
            self._problem(node, path, f"YAML tag '{shown}' is not allowed; {_PLAIN}")
        return False

    def _build(self, node: Node, path: FieldPath) -> Any:
        self.locations[path] = self._loc(node)
        ok = self._tag_ok(node, path)
        if isinstance(node, SequenceNode):
            return [self._build(item, (*path, i)) for i, item in enumerate(node.value)]
        if isinstance(node, MappingNode):
            out: dict[str, Any] = {}
            for key, knode, vnode in self._entries(node, path):
                self.key_locations[(*path, key)] = self._loc(knode)
                out[key] = self._build(vnode, (*path, key))
            return out
        return self._scalar(node, path) if ok else None

    def _scalar(self, node: Node, path: FieldPath) -> Any:
        tag, value = node.tag, node.value
        if tag in (STR, MERGE):
            return value
        rx = {NULL: _NULL, BOOL: _BOOL, INT: _INT, FLOAT: _FLOAT}[tag]
        if not (rx.match(value) or (tag == FLOAT and _INT.match(value))):
            self._problem(node, path, f"'{value}' is not a valid !!{tag[len(_P):]}")
            return None
        if tag in (NULL, BOOL):
            return None if tag == NULL else value.lower() == "true"
        if tag == FLOAT and not _INT.match(value):
            low = value.lower()
            if low.endswith((".inf", ".nan")):
                return math.copysign(float(low[-3:]), -1.0 if low[0] == "-" else 1.0)
            return float(value)
        try:
            base = 16 if value.startswith("0x") else 8 if value.startswith("0o") else 10
            number = int(value[2:] if base != 10 else value, base)
        except ValueError:
            self._problem(node, path, f"the integer {value[:20]}... has too many digits")
            return None
        return float(number) if tag == FLOAT else number

    def _key(self, node: Node, path: FieldPath) -> str | None:
        """The key as str, or None (with a problem) when it is not a string."""
        if not self._tag_ok(node, path):
            return None
        if isinstance(node, ScalarNode) and node.tag == STR:
            return node.value
        if isinstance(node, ScalarNode):
            kind = {INT: " (an integer)", FLOAT: " (a number)", BOOL: " (a boolean)"}
            got = node.value + kind.get(node.tag, "") if node.value else "an empty key"
            hint = f"; quote it: '{node.value}'" if node.value else ""
            self._problem(node, path, f"mapping keys must be strings; got {got}{hint}")
        else:
            self._problem(node, path, f"mapping keys must be strings; got {_KIND[type(node)]}")
        return None

    def _entries(self, node: MappingNode, path: FieldPath) -> list[tuple[str, Node, Node]]:
        """Effective entries `(key, key node, value node)` with merges applied (YAML 1.1):
        explicit keys win over merged ones, earlier merged maps over later ones. Merged entries
        sit where the `<<` is written; their nodes keep the marks of where they were written."""
        written: list[tuple[str | None, Node, Node]] = []
        first: dict[str, Node] = {}
        for knode, vnode in node.value:
            key = "<<" if knode.tag == MERGE and knode.value == "<<" else self._key(knode, path)
            if key is not None and key in first:
                line = first[key].start_mark.line + 1
                hint = "; to merge several maps use '<<: [*a, *b]'" if key == "<<" else ""
                msg = f"duplicate key '{key}' (first at line {line}){hint}"
                self._problem(knode, (*path, key), msg)
                key = None
            elif key is not None:
                first[key] = knode
            written.append((key if knode.tag != MERGE else None, knode, vnode))
        taken = set(first) - {"<<"}
        out: list[tuple[str, Node, Node]] = []
        for key, knode, vnode in written:
            if key is not None:
                out.append((key, knode, vnode))
            elif knode.tag == MERGE and first.get("<<") is knode:
                for source in self._merge_sources(vnode, path):
                    for mkey, mknode, mvnode in self._entries(source, path):
                        if mkey not in taken:
                            taken.add(mkey)
                            out.append((mkey, mknode, mvnode))
        return out

    def _merge_sources(self, node: Node, path: FieldPath) -> list[MappingNode]:
        """The mappings that a `<<` value names: one mapping or a sequence of mappings."""
        items = node.value if isinstance(node, SequenceNode) else [node]
        sources: list[MappingNode] = []
        for item in items:
            if isinstance(item, MappingNode):
                if self._tag_ok(item, path):
                    sources.append(item)
            else:
                msg = f"'<<' takes a mapping or a list of mappings, not {_KIND[type(item)]}"
                self._problem(item, (*path, "<<"), msg)
        return sources
