"""Safe YAML loading (amplan.yamlio) and field validation (amplan.schema)."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pathlib import Path

from amplan import yamlio
from amplan.errors import InputError, Problem
from amplan.schema import Checker
from amplan.yamlio import fmt_path, load_yaml, parse_yaml

TEXT = """\
# a comment
name: demo
base:
  mass: 2.5
  inertia: [0.03, 0.03, 0.05]
list:
  - a: 1
    b: [1, 2,
        3]
  - {c: 2, d: x}
"""


def problem(text, name="t.yaml") -> Problem:
    with pytest.raises(InputError) as ei:
        parse_yaml(text, name)
    assert len(ei.value.problems) == 1, ei.value.problems
    assert ei.value.exit_code == 2 and isinstance(ei.value, ValueError)
    return ei.value.problems[0]


# ------------------------------------------------------------------ lines and paths
def test_data_and_line_numbers():
    doc = parse_yaml(TEXT, "t.yaml")
    assert doc.data == {"name": "demo", "base": {"mass": 2.5, "inertia": [0.03, 0.03, 0.05]},
                        "list": [{"a": 1, "b": [1, 2, 3]}, {"c": 2, "d": "x"}]}
    assert doc.line(("name",)) == 2
    assert doc.line(("base",)) == 3
    assert doc.line(("base", "mass")) == 4
    assert doc.line(("base", "inertia", 2)) == 5
    assert doc.line(("list", 0)) == 7
    assert doc.line(("list", 0, "b")) == 8
    assert doc.line(("list", 0, "b", 2)) == 9
    assert doc.line(("list", 1, "d")) == 10
    # a field that is absent is located at its nearest present parent
    assert doc.line(("base", "com", 1)) == 3
    assert doc.line(("nothing",)) == 2  # the document mapping starts on line 2


def test_problem_carries_file_line_field_expected_found():
    doc = parse_yaml(TEXT, "dir/t.yaml")
    p = doc.problem(("list", 0, "b", 2), "a number ≤ 2", "3")
    assert (p.file, p.line, p.field, p.expected, p.found) == ("dir/t.yaml", 9, "list[0].b[2]",
                                                              "a number ≤ 2", "3")
    assert str(p) == "dir/t.yaml:9: list[0].b[2]: expected a number ≤ 2, found 3"
    assert str(Problem("f.yaml", None, "", "x", "y")) == "f.yaml: (document): expected x, found y"


def test_fmt_path():
    assert fmt_path(()) == ""
    assert fmt_path(("arm", "joints", 2, "axis")) == "arm.joints[2].axis"
    assert fmt_path((0, "a")) == "[0].a"


def test_syntax_error_names_the_line():
    p = problem("a: 1\nb: [1, 2\nc: 3\n")
    assert p.file == "t.yaml" and p.line == 3 and p.expected == "valid YAML"
    p = problem("a: 1\n  b: 2\n")
    assert p.line == 2 and "mapping values are not allowed" in p.found


# ------------------------------------------------------------------ duplicate keys, merges
@pytest.mark.parametrize("text,line,field", [
    ("a: 1\nb: 2\na: 3\n", 3, "a"),
    ("a:\n  x: 1\n  y: 2\n  x: 3\n", 4, "a.x"),
    ("l:\n  - {p: 1, p: 2}\n", 2, "l[0].p"),
    ("a: 1\n'a': 2\n", 2, "a"),
])
def test_duplicate_keys_rejected(text, line, field):
    p = problem(text)
    assert (p.line, p.field, p.expected, p.found) == (line, field, "each key once",
                                                      "a duplicate key")


def test_merge_keys_allow_overrides_but_not_duplicates():
    doc = parse_yaml("d: &d {x: 1, y: 2}\nc:\n  <<: *d\n  x: 3\n", "t.yaml")
    assert doc.data["c"] == {"x": 3, "y": 2}
    assert doc.line(("c", "x")) == 4
    p = problem("d: &d {x: 1}\nc:\n  <<: *d\n  z: 3\n  z: 4\n")
    assert (p.line, p.field) == (5, "c.z")
    # the same merged mapping reached twice through aliases is fine
    doc = parse_yaml("d: &d {x: 1}\ne: &e\n  <<: *d\n  x: 2\nf: [*e, *e]\n", "t.yaml")
    assert doc.data["f"] == [{"x": 2}, {"x": 2}]


# ------------------------------------------------------------------ unsafe or hostile input
@pytest.mark.parametrize("text,tag", [
    ("a: !!python/object:os.system x\n", "python/object:os.system"),
    ("a: !!python/object/apply:os.system ['touch /tmp/amplan_pwned']\n", "python/object/apply"),
    ("a: !!python/name:os.system\n", "python/name:os.system"),
    ("a: !custom 1\n", "!custom"),
    ("a: !!binary aGVsbG8=\n", "binary"),
    ("a: !!set {x, y}\n", "set"),
])
def test_custom_tags_rejected(text, tag):
    p = problem(text)
    assert p.line == 1 and p.field == "a" and p.expected == "plain YAML data" and tag in p.found


def test_tag_on_a_key_rejected():
    p = problem("? !!python/name:os.system\n: 1\n")
    assert "python/name" in p.found


def test_alias_bomb_rejected_quickly():
    lines = ["a: &a [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 9):
        prev, cur = chr(96 + i), chr(97 + i)
        lines.append(f"{cur}: &{cur} [" + ", ".join([f"*{prev}"] * 10) + "]")
    t0 = time.perf_counter()
    p = problem("\n".join(lines) + "\n")
    assert time.perf_counter() - t0 < 5.0
    assert "YAML nodes" in p.expected and "alias bomb" in p.found


def test_node_budget_is_max_nodes(monkeypatch):
    monkeypatch.setattr(yamlio, "MAX_NODES", 100)
    assert len(parse_yaml("a: [" + ", ".join(["1"] * 98) + "]\n", "t.yaml").data["a"]) == 98
    p = problem("a: [" + ", ".join(["1"] * 99) + "]\n")  # 1 + 1 + 99 nodes
    assert p.expected.startswith("at most 100 YAML nodes") and p.field == "a[98]"


def test_small_aliases_are_expanded():
    doc = parse_yaml("a: &v [1, 2]\nb: *v\nc: {k: *v}\n", "t.yaml")
    assert doc.data == {"a": [1, 2], "b": [1, 2], "c": {"k": [1, 2]}}


@pytest.mark.parametrize("text", ["a: &a [1, *a]\n", "a: &a {b: *a}\n"])
def test_recursive_alias_rejected(text):
    p = problem(text)
    assert "non-recursive" in p.expected and p.line == 1


@pytest.mark.parametrize("depth", [150, 5000])
def test_deep_nesting_rejected(depth):
    p = problem("a: " + "[" * depth + "]" * depth + "\n")
    assert "levels of nesting" in p.expected


def test_size_limit(tmp_path, monkeypatch):
    monkeypatch.setattr(yamlio, "MAX_BYTES", 64)
    ok = tmp_path / "ok.yaml"
    ok.write_text("a: 1\n" + "#" * 58 + "\n")  # exactly 64 bytes
    assert load_yaml(ok).data == {"a": 1}
    big = tmp_path / "big.yaml"
    big.write_text("a: 1\n" + "#" * 59 + "\n")
    with pytest.raises(InputError) as ei:
        load_yaml(big, "mission file")
    (p,) = ei.value.problems
    assert (p.file, p.line) == (str(big), None)
    assert p.expected == "a mission file of at most 64 bytes" and p.found == "65 bytes"


def test_size_limit_holds_for_files_that_report_no_size(monkeypatch):
    monkeypatch.setattr(yamlio, "MAX_BYTES", 64)
    assert Path("/proc/self/status").stat().st_size == 0
    with pytest.raises(InputError, match="at most 64 bytes"):
        load_yaml("/proc/self/status")


def test_devices_and_fifos_are_refused_without_blocking(tmp_path):
    """A FIFO with no writer would block a read forever, /dev/zero never ends: neither is a
    regular file, and both are refused at once, saying what they are (issue 14)."""
    import os

    fifo = tmp_path / "mission.yaml"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match=r"expected a readable mission file, found a FIFO"):
        load_yaml(fifo, "mission file")
    with pytest.raises(InputError, match="found a character device"):
        load_yaml("/dev/zero")
    with pytest.raises(InputError, match="found a directory"):
        load_yaml(tmp_path)


def test_default_size_limit_is_2_mib():
    assert yamlio.MAX_BYTES == 2 * 1024 * 1024


# ------------------------------------------------------------------ unreadable input
def test_missing_file(tmp_path):
    f = tmp_path / "nope.yaml"
    with pytest.raises(InputError) as ei:
        load_yaml(f, "vehicle file")
    (p,) = ei.value.problems
    assert (p.file, p.line, p.expected, p.found) == (str(f), None, "a readable vehicle file",
                                                     "no such file")
    assert str(ei.value) == f"{f}: (document): expected a readable vehicle file, found no such file"


def test_directory(tmp_path):
    with pytest.raises(InputError) as ei:
        load_yaml(tmp_path)
    assert ei.value.problems[0].found == "a directory"


def test_invalid_utf8(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_bytes(b"name: caf\xe9\n")  # Latin-1
    with pytest.raises(InputError) as ei:
        load_yaml(f)
    (p,) = ei.value.problems
    assert p.file == str(f) and p.expected == "UTF-8 text" and "undecodable" in p.found


def test_utf8_with_bom_and_unicode_text():
    assert parse_yaml("\ufeffname: Ψ-rotor\n".encode(), "t.yaml").data == {"name": "Ψ-rotor"}


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n", "---\n", "--- \n...\n"])
def test_empty_document(text):
    p = problem(text)
    assert p.line == 1 and p.found == "an empty document" and p.field == ""


def test_several_documents_rejected():
    p = problem("a: 1\n---\nb: 2\n")
    assert p.expected == "valid YAML" and p.line == 2


def test_complex_key_rejected():
    p = problem("[1, 2]: x\n")
    assert p.found == "a complex key"


def test_scalar_keys_become_strings():
    assert parse_yaml("1: a\ntrue: b\n", "t.yaml").data == {"1": "a", "True": "b"}


def test_special_floats_are_data_not_errors():
    d = parse_yaml("a: .nan\nb: -.inf\n", "t.yaml").data
    assert math.isnan(d["a"]) and d["b"] == -math.inf


def test_scientific_notation_reads_as_numbers():
    # YAML 1.1 (plain PyYAML) would give the strings '1e-4', '1.0e4', '1E5', '1e3'
    d = parse_yaml("i: [1e-4, 1.0e4, 1.0e+4, 1E5, 5.0e-5, -2E-3, .5e1, 1e3]\n"
                   "n: [12, 1_000, 1.5, 0x10]\ns: [e5, 1e, v1e3, '1e3']\n", "t.yaml").data
    assert d["i"] == [1e-4, 1e4, 1e4, 1e5, 5e-5, -2e-3, 5.0, 1000.0]
    assert all(isinstance(x, float) for x in d["i"])
    # plain decimal numbers only (issue 14): digit separators and hex stay strings
    assert d["n"] == [12, "1_000", 1.5, "0x10"] and isinstance(d["n"][0], int)
    assert d["s"] == ["e5", "1e", "v1e3", "1e3"]


# ------------------------------------------------------------------ Checker (schema)
def checker(text):
    doc = parse_yaml(text, "c.yaml")
    return Checker(doc), doc.data


def test_checker_collects_every_problem():
    c, d = checker("a: -1\nb: .nan\nc: [1, 2]\nd: {x: 1}\ne: yes\nf: 3.5\nzz: 0\n")
    assert c.number(("a",), d["a"], positive=True) is None
    assert c.number(("b",), d["b"]) is None
    assert c.vector(("c",), d["c"], 3) is None
    assert c.number(("d",), d["d"]) is None
    assert c.number(("e",), d["e"]) is None
    assert c.number(("f",), d["f"], integer=True) is None
    c.mapping((), d, ["a", "b", "c", "d", "e", "f", "z", "g"], ["g"])
    got = [(p.line, p.field, p.expected, p.found) for p in c.problems]
    assert got == [
        (1, "a", "a number > 0", "-1"),
        (2, "b", "a finite number", "nan"),
        (3, "c", "a list of 3 items", "2 items"),
        (4, "d", "a number", "a mapping with keys ['x']"),
        (5, "e", "a number", "boolean true"),
        (6, "f", "an integer", "3.5"),
        (7, "zz", "one of the keys ['a', 'b', 'c', 'd', 'e', 'f', 'z', 'g'] (did you mean 'z'?)",
         "unknown key 'zz'"),
        (1, "g", "this required field", "nothing"),
    ]
    with pytest.raises(InputError) as ei:
        c.raise_if_any()
    assert len(ei.value.problems) == 8 and len(str(ei.value).splitlines()) == 8


def test_checker_bounds_and_custom_wording():
    c, _ = checker("a: 1\n")
    assert c.number(("a",), 5, lo=0, hi=4) is None
    assert c.number(("a",), 3, integer=True, lo=4, what="an even integer ≥ 4") is None
    assert c.number(("a",), 10 ** 400) is None
    assert c.number(("a",), 2, lo=0, hi=4) == 2.0 and isinstance(c.number(("a",), 2), float)
    assert [p.expected for p in c.problems] == ["a number in [0, 4]", "an even integer ≥ 4",
                                                "a finite number"]
    assert c.problems[2].found == "an integer of 401 digits"


def test_checker_geometry():
    c, _ = checker("a: 1\n")
    np.testing.assert_allclose(c.unit_vector(("a",), [0, 3, 4]), [0, 0.6, 0.8])
    assert c.unit_vector(("a",), [0, 0, 0]) is None
    np.testing.assert_allclose(c.quaternion(("a",), [0, 0, 0, 1]), [0, 0, 0, 1])
    assert c.quaternion(("a",), [0, 0, 0, 1.1]) is None
    I = c.inertia(("a",), {"ixx": 2, "iyy": 3, "izz": 4, "ixy": 0.5})
    np.testing.assert_allclose(I, [[2, 0.5, 0], [0.5, 3, 0], [0, 0, 4]])
    assert c.inertia(("a",), [1, 1, 3]) is None  # 1 + 1 < 3
    assert c.inertia(("a",), [1, 1, 2]) is not None  # a thin rod/plate limit: equality is fine
    assert c.choice(("a",), "xx", ["x", "plus"]) is None
    assert [p.found for p in c.problems] == ["the zero vector [0.0, 0.0, 0.0]", "norm 1.1",
                                             "1 + 1 < 3", "string 'xx'"]
    assert "did you mean 'x'?" in c.problems[-1].expected


BROKEN = [
    "a: [1, 2\n", "a: {b: 1\n", "a:\n  - 1\n - 2\n", "a: 'unterminated\n", "a: 1\na: 2\n",
    "a: !!python/object:os.system 1\n", "? [1]\n: 2\n", "a: &x [*x]\n", "\t a: 1\n",
    "a: b: c\n", "- 1\n- 2\n", "",
]


def _with_loader(monkeypatch, cls, fn):
    monkeypatch.setattr(yamlio, "_Loader", cls)
    try:
        return fn()
    except InputError as e:
        return [(p.file, p.line, p.field, p.expected) for p in e.problems]


def test_libyaml_and_pure_python_parsers_agree(monkeypatch):
    """yamlio uses libyaml's parser when PyYAML has it: on every shipped YAML file the data
    and the line of every field equal the pure-Python parser's, and malformed documents give
    the same problem (file, line, field, expected)."""
    import yaml

    from conftest import ROOT

    assert yaml.__with_libyaml__ and yamlio._Loader is not yamlio._PyLoader
    files = sorted([*ROOT.glob("tasks/*.yaml"), *ROOT.glob("plants/*.yaml"),
                    *ROOT.glob("tests/data/**/*.yaml")])
    assert len(files) >= 8
    fast, slow = yamlio._Loader, yamlio._PyLoader
    for f in files:
        a = _with_loader(monkeypatch, fast, lambda: load_yaml(f))
        b = _with_loader(monkeypatch, slow, lambda: load_yaml(f))
        if isinstance(a, list):
            assert a == b, f
        else:
            assert a.data == b.data and a.lines == b.lines, f
    for text in BROKEN + ["a: 1e-4\nb: 1.0E5\nc: 0x1f\nd: 1_000\n"]:
        a = _with_loader(monkeypatch, fast, lambda: parse_yaml(text, "t.yaml"))
        b = _with_loader(monkeypatch, slow, lambda: parse_yaml(text, "t.yaml"))
        if isinstance(a, list):
            assert a == b, text
        else:
            assert a.data == b.data and a.lines == b.lines, text
