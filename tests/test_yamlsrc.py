"""Behaviour of `esm.mission.yamlsrc`: safe YAML 1.2-ish loading with locations for every value."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from esm.errors import EsmError, Location
from esm.mission.yamlsrc import Source, field_path, load_yaml

F = "missions/t.yaml"


def problems(text: str, **kw: int) -> list[str]:
    """The problem lines `load_yaml` raises for `text` (fails if it does not raise)."""
    with pytest.raises(EsmError) as info:
        load_yaml(F, text=text, **kw)
    return [str(p) for p in info.value.problems]


def loc(line: int, column: int) -> Location:
    return Location(F, line, column)


# 1. safe loading only


def test_python_tag_is_rejected_at_its_location() -> None:
    text = "a:\n  x: 1\n  b: !!python/object/apply:os.system ['echo hi']\n"
    assert problems(text) == [
        f"{F}:3:6 a.b: YAML tag '!!python/object/apply:os.system' is not allowed; "
        "missions hold plain data"
    ]


def test_python_tag_never_constructs(tmp_path: Path) -> None:
    target = tmp_path / "pwned"
    text = (
        f"a: !!python/object/apply:os.system ['touch {target}']\n"
        f"b: !!python/object/apply:subprocess.check_call [[touch, {target}]]\n"
        f"c: !!python/object/new:pathlib.Path ['{target}']\n"
    )
    found = problems(text)
    assert len(found) == 3
    assert all("is not allowed; missions hold plain data" in p for p in found)
    assert not target.exists()


def test_other_tags_rejected_and_core_tags_checked() -> None:
    text = (
        "a: !!binary aGk=\n"
        "b: !local x\n"
        "c: !!timestamp 2001-12-14\n"
        "d: !!map [1]\n"
        "e: !!int abc\n"
        "f: !!set {x}\n"
    )
    assert problems(text) == [
        f"{F}:1:4 a: YAML tag '!!binary' is not allowed; missions hold plain data",
        f"{F}:2:4 b: YAML tag '!local' is not allowed; missions hold plain data",
        f"{F}:3:4 c: YAML tag '!!timestamp' is not allowed; missions hold plain data",
        f"{F}:4:4 d: YAML tag '!!map' cannot be used on a sequence",
        f"{F}:5:4 e: 'abc' is not a valid !!int",
        f"{F}:6:4 f: YAML tag '!!set' is not allowed; missions hold plain data",
    ]


def test_explicit_core_tags_convert() -> None:
    text = "a: !!str 12\nb: !!float 1\nc: !!int '7'\nd: !!bool 'false'\ne: !!null ''\n"
    data = load_yaml(F, text=text).data
    assert data == {"a": "12", "b": 1.0, "c": 7, "d": False, "e": None}
    assert isinstance(data["b"], float)


# 2. YAML 1.2 scalars


def test_yes_and_on_stay_strings() -> None:
    text = "on: yes\nstates: [no, off, On, y, n, Y, YES]\n"
    src = load_yaml(F, text=text)
    assert src.data == {"on": "yes", "states": ["no", "off", "On", "y", "n", "Y", "YES"]}


def test_only_true_false_are_booleans() -> None:
    src = load_yaml(F, text="[true, True, TRUE, false, False, FALSE, tRuE, 'true']")
    assert src.data == [True, True, True, False, False, False, "tRuE", "true"]


def test_nulls() -> None:
    assert load_yaml(F, text="a: null\nb: ~\nc:\nd: Null\ne: ''\n").data == {
        "a": None, "b": None, "c": None, "d": None, "e": ""
    }


def test_numbers_follow_yaml_1_2_core() -> None:
    text = "[1, -2, +3, 0755, 0o17, 0x1F, 1.5, .5, 5., 1e3, -1.5E-2, .inf, -.Inf, .NaN]"
    data = load_yaml(F, text=text).data
    assert data[:13] == [1, -2, 3, 755, 15, 31, 1.5, 0.5, 5.0, 1000.0, -0.015, math.inf, -math.inf]
    assert [type(x) for x in data[:6]] == [int] * 6
    assert math.isnan(data[13])


def test_yaml_1_1_only_forms_stay_strings() -> None:
    text = "[1:30, 0b101, 1_000, 2001-12-14, 2001-12-14T21:59:43Z, 0x, '12', =, <<]"
    data = load_yaml(F, text=text).data
    assert data == ["1:30", "0b101", "1_000", "2001-12-14", "2001-12-14T21:59:43Z", "0x", "12",
                    "=", "<<"]


def test_huge_integer_is_a_problem_not_a_crash() -> None:
    digits = "1" * 5000
    assert problems(f"x: {digits}\n") == [
        f"{F}:1:4 x: the integer {digits[:20]}... has too many digits"
    ]


# 3. duplicate keys


def test_duplicate_key_reports_second_location() -> None:
    text = "states:\n  idle: 1\n  run: 2\n\n  idle: 3\n  run: 4\n"
    assert problems(text) == [
        f"{F}:5:3 states.idle: duplicate key 'idle' (first at line 2)",
        f"{F}:6:3 states.run: duplicate key 'run' (first at line 3)",
    ]


def test_duplicate_merge_key_suggests_a_list() -> None:
    text = "a: &a {x: 1}\nb: &b {y: 2}\nc:\n  <<: *a\n  <<: *b\n"
    assert problems(text) == [
        f"{F}:5:3 c.<<: duplicate key '<<' (first at line 4); "
        "to merge several maps use '<<: [*a, *b]'"
    ]


# 4. merge keys


def test_merge_key_precedence() -> None:
    text = (
        "a: &a {x: a, y: a, z: a}\n"
        "b: &b {x: b, w: b}\n"
        "c:\n"
        "  x: own\n"
        "  <<: [*b, *a]\n"
        "d:\n"
        "  <<: *a\n"
        "  z: own\n"
    )
    data = load_yaml(F, text=text).data
    assert data["c"] == {"x": "own", "w": "b", "y": "a", "z": "a"}
    assert list(data["c"]) == ["x", "w", "y", "z"]
    assert data["d"] == {"x": "a", "y": "a", "z": "own"}


def test_merge_key_locations_point_into_anchor() -> None:
    text = (
        "defaults: &d\n"
        "  speed: 3\n"
        "  mode: hover\n"
        "states:\n"
        "  flight:\n"
        "    <<: *d\n"
        "    mode: cruise\n"
    )
    src = load_yaml(F, text=text)
    assert src.data["states"]["flight"] == {"speed": 3, "mode": "cruise"}
    assert src.locations[("states", "flight", "speed")] == loc(2, 10)
    assert src.key_locations[("states", "flight", "speed")] == loc(2, 3)
    assert src.key_locations[("states", "flight", "mode")] == loc(7, 5)


def test_errors_in_merged_content_say_where_written() -> None:
    text = "base: &b\n  1: x\n  t: !!binary aGk=\nuse:\n  <<: *b\n"
    assert problems(text) == [
        f"{F}:2:3 base: mapping keys must be strings; got 1 (an integer); quote it: '1'",
        f"{F}:3:6 base.t: YAML tag '!!binary' is not allowed; missions hold plain data",
    ]


def test_merge_of_non_mapping_is_a_problem() -> None:
    assert problems("a: &a [1]\nb:\n  <<: *a\nc:\n  <<: 5\n") == [
        f"{F}:1:8 b.<<: '<<' takes a mapping or a list of mappings, not a scalar",
        f"{F}:5:7 c.<<: '<<' takes a mapping or a list of mappings, not a scalar",
    ]


def test_alias_value_location_is_the_alias() -> None:
    src = load_yaml(F, text="a: &x {k: 1}\nb: *x\n")
    assert src.data == {"a": {"k": 1}, "b": {"k": 1}}
    assert src.locations[("b",)] == loc(2, 4)
    assert src.locations[("b", "k")] == loc(1, 11)


# 5. size bounds


def billion_laughs(levels: int = 9) -> str:
    lines = ['l0: &l0 "lol"']
    for i in range(1, levels + 1):
        refs = ", ".join([f"*l{i - 1}"] * 10)
        lines.append(f"l{i}: &l{i} [{refs}]")
    return "\n".join(lines) + "\n"


def test_billion_laughs_rejected_quickly() -> None:
    # 10**9 scalars if expanded; counted with memoisation on the composed graph instead.
    # root + 10 keys + (1 + 11 + 111 + ... + 1,111,111,111) nodes
    assert problems(billion_laughs(9)) == [
        f"{F}:1:1 the document expands to 1,234,567,911 nodes through aliases; "
        "the limit is 200,000"
    ]
    assert problems(billion_laughs(3), max_nodes=1000) == [
        f"{F}:1:1 the document expands to 1,239 nodes through aliases; the limit is 1,000"
    ]


def test_max_nodes_counts_alias_uses() -> None:
    text = "a: &a [1, 2, 3]\nb: [*a, *a]\n"  # root, 2 keys, a: 1 + 3, b: 1 + 2 * 4: 16 nodes
    assert load_yaml(F, text=text, max_nodes=16).data["b"] == [[1, 2, 3], [1, 2, 3]]
    assert problems(text, max_nodes=15) == [
        f"{F}:1:1 the document expands to 16 nodes through aliases; the limit is 15"
    ]


def test_recursive_alias_rejected() -> None:
    assert problems("a: &a [1, *a]\n") == [
        f"{F}:1:11 alias '*a' is used inside its own anchor; recursive data is not allowed"
    ]


def test_file_too_big(tmp_path: Path) -> None:
    path = tmp_path / "big.yaml"
    path.write_text("x: " + "a" * 2_300_000 + "\n")
    with pytest.raises(EsmError) as info:
        load_yaml(path)
    assert str(info.value) == f"{path}:1:1 the file is 2.3 MB; the limit is 1.0 MB"


def test_text_too_big() -> None:
    assert problems("a: 12345\n", max_bytes=5) == [f"{F}:1:1 the file is 9 B; the limit is 5 B"]


def test_deep_nesting_is_a_problem() -> None:
    assert problems("[" * 5000 + "]" * 5000) == [f"{F}:1:1 the document is nested too deeply"]


# 6. syntax errors, unreadable files


def test_syntax_error_has_problem_mark() -> None:
    text = "a:\n  b: c\n\n  d: e: f\n"
    assert problems(text) == [f"{F}:4:7 YAML syntax error: mapping values are not allowed here"]


def test_parser_error_mentions_context() -> None:
    assert problems("a: [1, 2\nb: 3\n") == [
        f"{F}:2:2 YAML syntax error: expected ',' or ']', but got ':' "
        "(while parsing a flow sequence at line 1, column 4)"
    ]


def test_composer_errors() -> None:
    assert problems("a: *nope\n") == [f"{F}:1:4 found undefined alias 'nope'"]
    assert problems("a: &x 1\nb: &x 2\n") == [f"{F}:2:4 duplicate anchor '&x' (first at line 1)"]


def test_control_character_located() -> None:
    assert problems("a: 1\nb: x\x07y\n") == [
        f"{F}:2:5 character U+0007 is not allowed in YAML text"
    ]


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.yaml"
    with pytest.raises(EsmError) as info:
        load_yaml(path)
    assert str(info.value) == f"{path}:1:1 cannot read the file: No such file or directory"


def test_directory_is_unreadable(tmp_path: Path) -> None:
    with pytest.raises(EsmError) as info:
        load_yaml(str(tmp_path))
    assert str(info.value) == f"{tmp_path}:1:1 cannot read the file: Is a directory"


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"a: 1\nname: caf\xe9\n")
    with pytest.raises(EsmError) as info:
        load_yaml(path)
    assert str(info.value) == f"{path}:2:10 the file is not UTF-8 text (byte 0xe9)"


def test_reads_file_with_bom(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_bytes(b"\xef\xbb\xbfa: 1\n")
    src = load_yaml(path)
    assert src.data == {"a": 1}
    assert src.path == str(path)
    assert src.locations[("a",)] == Location(str(path), 1, 4)


# 7. exactly one document


def test_multiple_documents_rejected() -> None:
    assert problems("a: 1\n---\nb: 2\n") == [
        f"{F}:2:1 found a second document; a mission file holds exactly one document"
    ]


@pytest.mark.parametrize("text", ["", "# only a comment\n", "---\n", "---\n...\n"])
def test_empty_document_gives_none(text: str) -> None:
    src = load_yaml(F, text=text)
    assert src.data is None
    assert src.where(("states",)) == src.locations[()]


# 8. keys must be strings


def test_non_string_keys_rejected() -> None:
    text = "1: x\n[a]: y\nnull: z\ntrue: w\n? \n: v\n{k: 1}: u\n'2': ok\n"
    assert problems(text) == [
        f"{F}:1:1 mapping keys must be strings; got 1 (an integer); quote it: '1'",
        f"{F}:2:1 mapping keys must be strings; got a sequence",
        f"{F}:3:1 mapping keys must be strings; got null; quote it: 'null'",
        f"{F}:4:1 mapping keys must be strings; got true (a boolean); quote it: 'true'",
        f"{F}:5:2 mapping keys must be strings; got an empty key",
        f"{F}:7:1 mapping keys must be strings; got a mapping",
    ]


def test_nested_key_problem_names_the_mapping() -> None:
    assert problems("a:\n  b:\n    1.5: x\n") == [
        f"{F}:3:5 a.b: mapping keys must be strings; got 1.5 (a number); quote it: '1.5'"
    ]


# 9. paths, locations, where


def test_locations_use_str_keys_and_int_indices() -> None:
    text = "states:\n  flight:\n    legs:\n      - to: a\n      - to: b\n"
    src = load_yaml(F, text=text)
    assert isinstance(src, Source)
    assert src.locations[()] == loc(1, 1)
    assert src.locations[("states", "flight", "legs", 1, "to")] == loc(5, 13)
    assert src.key_locations[("states", "flight", "legs", 1, "to")] == loc(5, 9)
    assert src.locations[("states", "flight", "legs", 0)] == loc(4, 9)
    assert ("states", "flight", "legs", 0) not in src.key_locations
    assert all(isinstance(k, str) for k in src.data["states"])


def test_where_falls_back_to_nearest_ancestor() -> None:
    src = load_yaml(F, text="states:\n  flight:\n    legs: []\n")
    assert src.where(("states", "flight", "legs", "to")) == loc(3, 11)
    assert src.where(("states", "flight", "legs", "to"), key=True) == loc(3, 5)
    assert src.where(("states", "flight")) == loc(3, 5)
    assert src.where(("states", "flight"), key=True) == loc(2, 3)
    assert src.where(("nothing", 3)) == loc(1, 1)
    assert src.where(()) == loc(1, 1)


def test_mapping_order_preserved() -> None:
    assert list(load_yaml(F, text="z: 1\na: 2\nm: 3\n").data) == ["z", "a", "m"]


# 10. field_path


def test_field_path() -> None:
    assert field_path(("states", "flight", "legs", 0, "to")) == "states.flight.legs[0].to"
    assert field_path(()) == ""
    assert field_path((0, "a", 1, 2)) == "[0].a[1][2]"


# errors are collected


def test_all_problems_reported_at_once() -> None:
    text = "a: !!binary aGk=\nb:\n  c: 1\n  c: 2\n3: x\n"
    assert len(problems(text)) == 3


# robustness

TOKENS = [*"ab1 \n\t:-[]{}&*!<>|#'\",?%~.@`\\=\r\x07\x85\ufeffé\u2028"]
TOKENS += ["<<", "&a", "*a", "!!int", "!!map", "!!python/name:os.system", "---", "...", "%TAG ! x"]
YAMLISH = st.lists(st.sampled_from(TOKENS)).map("".join)


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.text(), YAMLISH))
def test_arbitrary_text_gives_source_or_esm_error(text: str) -> None:
    try:
        src = load_yaml(F, text=text)
    except EsmError as e:
        assert e.problems
    else:
        assert () in src.locations
