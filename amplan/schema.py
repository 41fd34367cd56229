"""Field-by-field validation that collects every problem before failing.

A `Checker` walks plain data loaded by `yamlio`, converts fields to typed values and records a
`Problem` (file:line, field path, expected, found) for each bad one, so the user sees all of them.
Accessors return None for a bad field; call `raise_if_any()` once the whole document is read.
"""
from __future__ import annotations

import difflib
import math
import re
from typing import Any, Callable, Iterable

import numpy as np

from .errors import InputError, Problem
from .yamlio import Doc, Path_, describe, describe_document

MISSING = object()

#: Names that reach generated C, modelDescription.xml, URDF and ROS messages (vehicle, body,
#: joint and tool names): a closed alphabet, so no name can end a string literal or an attribute.
IDENTIFIER = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")
IDENTIFIER_WHAT = ("a name of 1 to 64 characters from [A-Za-z0-9_.-], not starting with "
                   "'.' or '-'")
MAX_TEXT = 2000


def inertia_problem(inertia: np.ndarray) -> tuple[str, str] | None:
    """(expected, found) when the symmetric 3×3 `inertia` (kg·m², about the CoM) is not
    physical: not positive definite, or principal moments breaking the triangle inequality."""
    eig = np.linalg.eigvalsh(inertia)
    if eig[0] <= 0:
        return "a positive-definite inertia", f"eigenvalues {np.round(eig, 9).tolist()}"
    a, b, c = eig
    if a + b < c * (1 - 1e-9):
        return ("principal moments satisfying the triangle inequality (I1 + I2 ≥ I3)",
                f"{a:.6g} + {b:.6g} < {c:.6g}")
    return None


class Checker:
    def __init__(self, doc: Doc, error: type[InputError] = InputError):
        self.doc = doc
        self.error = error
        self.problems: list[Problem] = []

    # ------------------------------------------------------------------ bookkeeping
    def add(self, path: Path_, expected: str, found: str) -> None:
        self.problems.append(self.doc.problem(tuple(path), expected, found))

    def raise_if_any(self) -> None:
        if self.problems:
            raise self.error(self.problems)

    # ------------------------------------------------------------------ structure
    def mapping(self, path: Path_, value: Any, allowed: Iterable[str],
                required: Iterable[str] = ()) -> dict | None:
        """Check a mapping: known keys only (with a did-you-mean hint), required keys present."""
        if not isinstance(value, dict):
            self.add(path, "a mapping", describe(value) if path else describe_document(value))
            return None
        allowed = list(allowed)
        for key in value:
            if key not in allowed:
                close = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                self.add(tuple(path) + (key,), f"one of the keys {allowed}{hint}",
                         f"unknown key '{key}'")
        for key in required:
            if key not in value:
                self.add(tuple(path) + (key,), "this required field", "nothing")
        return value

    def sequence(self, path: Path_, value: Any, min_len: int = 0,
                 max_len: int | None = None) -> list | None:
        if not isinstance(value, list):
            self.add(path, "a list", describe(value))
            return None
        if len(value) < min_len or (max_len is not None and len(value) > max_len):
            want = f"{min_len}" if max_len == min_len else (
                f"at least {min_len}" if max_len is None else f"{min_len} to {max_len}")
            self.add(path, f"a list of {want} items", f"{len(value)} items")
            return None
        return value

    # ------------------------------------------------------------------ scalars
    def number(self, path: Path_, value: Any, *, positive: bool = False, nonneg: bool = False,
               lo: float | None = None, hi: float | None = None, integer: bool = False,
               what: str | None = None) -> float | int | None:
        kind = "an integer" if integer else "a number"
        if what:
            kind = what  # the caller's wording already states the bounds
        else:
            if positive:
                kind += " > 0"
            elif nonneg:
                kind += " ≥ 0"
            if lo is not None and hi is not None:
                kind += f" in [{lo:g}, {hi:g}]"
            elif lo is not None:
                kind += f" ≥ {lo:g}"
            elif hi is not None:
                kind += f" ≤ {hi:g}"
        ok_type = isinstance(value, int) if integer else isinstance(value, (int, float))
        if isinstance(value, bool) or not ok_type:
            self.add(path, kind, describe(value))
            return None
        try:
            finite = math.isfinite(value)
        except OverflowError:  # a YAML integer too large for a float
            finite = False
        if not finite:
            self.add(path, f"a finite {kind.removeprefix('a ').removeprefix('an ')}", describe(value))
            return None
        if (positive and value <= 0) or (nonneg and value < 0) or \
                (lo is not None and value < lo) or (hi is not None and value > hi):
            self.add(path, kind, describe(value))
            return None
        return value if integer else float(value)

    def string(self, path: Path_, value: Any, pattern: Callable[[str], bool] | None = None,
               what: str = "a non-empty string") -> str | None:
        """A non-empty string of printable characters (no control, bidirectional or other
        format characters: they would reach the terminal, XML and file names)."""
        if not isinstance(value, str) or not value.strip() or (pattern and not pattern(value)):
            self.add(path, what, describe(value))
            return None
        if not value.isprintable():
            bad = next(ch for ch in value if not ch.isprintable())
            self.add(path, f"{what} of printable characters",
                     f"{describe(value)} (character U+{ord(bad):04X})")
            return None
        return value

    def identifier(self, path: Path_, value: Any) -> str | None:
        """A name from the closed alphabet IDENTIFIER (it reaches generated C and XML)."""
        if not isinstance(value, str) or not IDENTIFIER.fullmatch(value):
            self.add(path, IDENTIFIER_WHAT, describe(value))
            return None
        return value

    def text(self, path: Path_, value: Any) -> str | None:
        """Free text (descriptions): a string of printable characters, newlines and tabs, at
        most MAX_TEXT characters."""
        if not isinstance(value, str):
            self.add(path, "a string", describe(value))
            return None
        bad = next((ch for ch in value if not (ch.isprintable() or ch in "\n\t")), None)
        if bad is not None or len(value) > MAX_TEXT:
            why = f" (character U+{ord(bad):04X})" if bad is not None else \
                f" ({len(value)} characters)"
            self.add(path, f"text of at most {MAX_TEXT} printable characters",
                     describe(value) + why)
            return None
        return value

    def choice(self, path: Path_, value: Any, options: Iterable[str]) -> str | None:
        options = list(options)
        if value not in options:
            close = difflib.get_close_matches(str(value), options, n=1, cutoff=0.6) \
                if isinstance(value, str) else []
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            self.add(path, f"one of {options}{hint}", describe(value))
            return None
        return value

    def boolean(self, path: Path_, value: Any) -> bool | None:
        if not isinstance(value, bool):
            self.add(path, "true or false", describe(value))
            return None
        return value

    def vector(self, path: Path_, value: Any, n: int, **num_kw) -> np.ndarray | None:
        """A list of n finite numbers → float array of shape (n,)."""
        seq = self.sequence(path, value, n, n)
        if seq is None:
            return None
        vals = [self.number(tuple(path) + (i,), v, **num_kw) for i, v in enumerate(seq)]
        if any(v is None for v in vals):
            return None
        return np.array(vals, dtype=float)

    def unit_vector(self, path: Path_, value: Any) -> np.ndarray | None:
        v = self.vector(path, value, 3)
        if v is None:
            return None
        norm = float(np.linalg.norm(v))
        if norm < 1e-9:
            self.add(path, "a non-zero 3-vector (axis)", f"the zero vector {v.tolist()}")
            return None
        return v / norm

    def quaternion(self, path: Path_, value: Any) -> np.ndarray | None:
        """(x, y, z, w); must be unit to 1e-6 (we do not silently normalise a typo)."""
        q = self.vector(path, value, 4)
        if q is None:
            return None
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > 1e-6:
            self.add(path, "a unit quaternion [x, y, z, w] (norm 1 ± 1e-6)", f"norm {norm:.6g}")
            return None
        return q / norm

    def inertia(self, path: Path_, value: Any) -> np.ndarray | None:
        """Inertia as [ixx, iyy, izz] (principal), [ixx, iyy, izz, ixy, ixz, iyz] or a mapping.

        Must be symmetric positive definite and satisfy the triangle inequality (kg·m²).
        """
        keys = ["ixx", "iyy", "izz", "ixy", "ixz", "iyz"]
        if isinstance(value, dict):
            m = self.mapping(path, value, keys, ["ixx", "iyy", "izz"])
            if m is None:
                return None
            vals = [self.number(tuple(path) + (k,), m.get(k, 0.0)) for k in keys]
        elif isinstance(value, list) and len(value) in (3, 6):
            vals = [self.number(tuple(path) + (i,), v) for i, v in enumerate(value)]
            vals += [0.0] * (6 - len(vals))
        else:
            self.add(path, "an inertia [ixx, iyy, izz] or [ixx, iyy, izz, ixy, ixz, iyz] or "
                     "{ixx:, iyy:, izz:, ...} in kg·m²", describe(value))
            return None
        if any(v is None for v in vals):
            return None
        ixx, iyy, izz, ixy, ixz, iyz = vals
        inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        bad = inertia_problem(inertia)
        if bad is not None:
            self.add(path, *bad)
            return None
        return inertia

    def get(self, m: dict | None, key: str, default: Any = MISSING) -> Any:
        """m[key], default when absent; MISSING when absent with no default (already reported)."""
        if m is None:
            return MISSING
        return m.get(key, default)
