"""Safe YAML loading that remembers where every value came from (file:line).

Only plain data is built (mappings, sequences, scalars of the YAML core schema); custom tags are
rejected, aliases are expanded with a node budget (no "billion laughs"), files have a size limit.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .errors import InputError, Problem

MAX_BYTES = 2 * 1024 * 1024
MAX_NODES = 200_000
MAX_DEPTH = 100  # nesting levels (PyYAML's composer itself recurses, ~300 levels crash it)
_MERGE_TAG = "tag:yaml.org,2002:merge"
_STD_TAGS = {
    "tag:yaml.org,2002:map", "tag:yaml.org,2002:seq", "tag:yaml.org,2002:str",
    "tag:yaml.org,2002:int", "tag:yaml.org,2002:float", "tag:yaml.org,2002:bool",
    "tag:yaml.org,2002:null",
}

Path_ = tuple  # a field path: ("arm", "joints", 2, "limits")


_INT_TAG, _FLOAT_TAG = "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"
#: Plain numbers only (YAML 1.2 core schema, decimal): PyYAML's YAML 1.1 rules also read
#: `1:20` as 80 (sexagesimal), `010` as 8 (octal), `0x1f`, `0b101` and `1_000`, and miss 1e-4
#: (no dot) — all of those stay strings here, so a schema check reports them.
_PLAIN_INT = re.compile(r"^[-+]?(?:0|[1-9][0-9]*)$")
_PLAIN_FLOAT = re.compile(r"^(?:[-+]?(?:[0-9]+\.[0-9]*|\.[0-9]+|[0-9]+(?=[eE]))(?:[eE][-+]?[0-9]+)?"
                          r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$")


def _loader_class(base: type) -> type:
    """`base` (a SafeLoader) whose implicit int and float resolvers accept plain decimal
    numbers only (see _PLAIN_INT, _PLAIN_FLOAT); .inf and .nan stay floats, so the schema
    checker reports them as non-finite rather than as strings."""

    class Loader(base):
        pass

    Loader.yaml_implicit_resolvers = {
        ch: [(tag, rx) for tag, rx in rs if tag not in (_INT_TAG, _FLOAT_TAG)]
        for ch, rs in base.yaml_implicit_resolvers.items()}
    Loader.add_implicit_resolver(_INT_TAG, _PLAIN_INT, list("-+0123456789"))
    Loader.add_implicit_resolver(_FLOAT_TAG, _PLAIN_FLOAT, list("-+0123456789."))
    return Loader


_PyLoader = _loader_class(yaml.SafeLoader)
# libyaml's parser when PyYAML has it (the pinned wheels do): about 10× faster, the same nodes
# and marks (tests/test_yamlio.py compares the two on every shipped file)
_Loader = _loader_class(yaml.CSafeLoader) if getattr(yaml, "__with_libyaml__", False) \
    else _PyLoader


def fmt_path(path: Path_) -> str:
    """('arm', 'joints', 2, 'axis') -> 'arm.joints[2].axis'."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


@dataclass
class Doc:
    """A loaded YAML document: plain data plus the line of every field path (1-based)."""

    file: str
    data: Any
    lines: dict = field(default_factory=dict)
    text: bytes = b""

    def line(self, path: Path_) -> int | None:
        path = tuple(path)
        while path not in self.lines and path:
            path = path[:-1]
        return self.lines.get(path)

    def problem(self, path: Path_, expected: str, found: str) -> Problem:
        return Problem(self.file, self.line(path), fmt_path(path), expected, found)


def describe(value: Any) -> str:
    """Short human description of a found value for error messages."""
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, float) and not math.isfinite(value):
        return f"{value}"
    if isinstance(value, (int, float)):
        s = repr(value)
        return s if len(s) <= 40 else f"an integer of {len(s)} digits"
    if isinstance(value, str):
        s = value if len(value) <= 40 else value[:37] + "..."
        return f"string {s!r}"
    if isinstance(value, dict):
        return f"a mapping with keys {sorted(map(str, value))[:6]}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return type(value).__name__


def describe_document(value: Any) -> str:
    """describe() for a whole document: a text file that is not YAML data (say /etc/passwd
    given as a vehicle) is described by its size, never quoted."""
    if isinstance(value, str):
        return f"plain text ({len(value)} characters), not YAML data"
    return describe(value)


class _Walker:
    def __init__(self, doc: Doc, loader: yaml.SafeLoader):
        self.doc, self.loader, self.count = doc, loader, 0
        self.active: set[int] = set()  # ids of the collection nodes being built (cycle check)
        self.explicit: dict[int, set[int]] = {}  # mapping node id -> ids of its own key nodes

    def build(self, node: yaml.Node, path: Path_) -> Any:
        self.count += 1
        if self.count > MAX_NODES:
            raise InputError([self.doc.problem(path, f"at most {MAX_NODES} YAML nodes "
                                               "(after expanding aliases)", "more (alias bomb?)")])
        line = node.start_mark.line + 1
        if len(path) > MAX_DEPTH:
            raise InputError([Problem(self.doc.file, line, fmt_path(path),
                                      f"at most {MAX_DEPTH} levels of nesting", "deeper nesting")])
        if id(node) in self.active:
            raise InputError([Problem(self.doc.file, line, fmt_path(path),
                                      "a finite (non-recursive) structure",
                                      "an alias inside its own anchor")])
        self.doc.lines.setdefault(path, line)
        if node.tag not in _STD_TAGS:
            raise InputError([Problem(self.doc.file, line, fmt_path(path),
                                      "plain YAML data", f"tag {node.tag}")])
        if isinstance(node, yaml.MappingNode):
            # keys written in this mapping (not brought in by a `<<` merge); remembered per node
            # because flatten_mapping rewrites node.value in place and a node may be re-visited
            own = self.explicit.setdefault(
                id(node), {id(k) for k, _ in node.value if k.tag != _MERGE_TAG})
            self.loader.flatten_mapping(node)
            out: dict = {}
            seen_own: set[str] = set()
            self.active.add(id(node))
            for knode, vnode in node.value:
                if not isinstance(knode, yaml.ScalarNode):
                    raise InputError([Problem(self.doc.file, knode.start_mark.line + 1,
                                              fmt_path(path), "scalar keys", "a complex key")])
                key = self.loader.construct_object(knode)
                key = key if isinstance(key, str) else str(key)
                if id(knode) in own:
                    if key in seen_own:
                        raise InputError([Problem(self.doc.file, knode.start_mark.line + 1,
                                                  fmt_path(path + (key,)), "each key once",
                                                  "a duplicate key")])
                    seen_own.add(key)
                if key in out:  # a merged value overridden (YAML merge semantics): forget its lines
                    sub = path + (key,)
                    for p in [p for p in self.doc.lines if p[:len(sub)] == sub]:
                        del self.doc.lines[p]
                self.doc.lines[path + (key,)] = knode.start_mark.line + 1
                out[key] = self.build(vnode, path + (key,))
            self.active.discard(id(node))
            return out
        if isinstance(node, yaml.SequenceNode):
            self.active.add(id(node))
            out_list = [self.build(v, path + (i,)) for i, v in enumerate(node.value)]
            self.active.discard(id(node))
            return out_list
        return self.loader.construct_object(node)


def load_yaml(path: str | Path, what: str = "YAML file") -> Doc:
    """Load one YAML document safely. Raises InputError with file and line on any problem."""
    from .inputfile import describe_oserror, read_regular

    p = Path(path)
    name = str(path)
    try:  # a regular file only (a FIFO or /dev/zero would block or never end)
        text = read_regular(p, MAX_BYTES)
        if len(text) > MAX_BYTES:
            size = max(p.stat().st_size, len(text))
            raise InputError([Problem(name, None, "", f"a {what} of at most {MAX_BYTES} bytes",
                                      f"{size} bytes" if size > MAX_BYTES else "more")])
    except InputError:
        raise
    except OSError as e:
        raise InputError([Problem(name, None, "", f"a readable {what}",
                                  describe_oserror(e))]) from None
    return parse_yaml(text, name)


def parse_yaml(text: bytes | str, name: str) -> Doc:
    """Parse YAML text (see load_yaml)."""
    raw = text.encode() if isinstance(text, str) else text
    doc = Doc(file=name, data=None, text=raw)
    try:
        loader = _Loader(raw.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise InputError([Problem(name, None, "", "UTF-8 text", f"undecodable bytes ({e.reason})")]) from None
    try:
        node = loader.get_single_node()
        if node is None or (isinstance(node, yaml.ScalarNode) and node.value == ""
                            and node.tag == "tag:yaml.org,2002:null"):  # nothing, or a bare `---`
            raise InputError([Problem(name, 1, "", "a YAML mapping", "an empty document")])
        doc.data = _Walker(doc, loader).build(node, ())
    except yaml.MarkedYAMLError as e:
        line = e.problem_mark.line + 1 if e.problem_mark else None
        if "maximum nesting depth" in str(e.problem):  # libyaml's own limit (1000 levels)
            raise InputError([Problem(name, line, "", f"at most {MAX_DEPTH} levels of nesting",
                                      "deeper nesting")]) from None
        raise InputError([Problem(name, line, "", "valid YAML", f"{e.problem or e}")]) from None
    except yaml.YAMLError as e:
        raise InputError([Problem(name, None, "", "valid YAML", str(e))]) from None
    except RecursionError:  # PyYAML's composer recurses once per nesting level
        raise InputError([Problem(name, None, "", f"at most {MAX_DEPTH} levels of nesting",
                                  "deeper nesting")]) from None
    finally:
        loader.dispose()
    return doc
