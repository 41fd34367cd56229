"""Text that crosses into another language: the terminal, XML, C. Encoders, not string pasting.

- `printable(s)`: what the console shows of a string that came from a file (names, metadata):
  every character that is not printable (C0/C1 controls, ESC, DEL, bidirectional and other
  format characters such as U+202E, line and paragraph separators) is shown as a Python
  escape (\\x1b, \\u202e), so a name cannot move the cursor, recolour the terminal or reorder
  the text around it. Newlines are kept only when asked (multi-line messages amplan composed).
- `xml_text(s)`: s with the characters XML 1.0 cannot hold at all (most C0 controls, U+FFFE,
  U+FFFF, lone surrogates) replaced by U+FFFD; the markup characters are escaped by the XML
  writer itself (ElementTree), this only makes the text representable.
- `fixed(x)`: a number for a message, never hundreds of digits.
- `c_string_literal(s)`: a C string literal with the UTF-8 bytes of s: printable ASCII other
  than `"`, `\\` and `?` (trigraphs) as is, every other byte as a three-digit octal escape
  (octal escapes end after three digits, unlike hex ones), so no input can end the literal.
"""
from __future__ import annotations

import re

# characters XML 1.0 allows: #x9 | #xA | #xD | [#x20-#xD7FF] | [#xE000-#xFFFD] | [#x10000-#x10FFFF]
_XML_BAD = re.compile("[^\t\n\r\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")
_C_PLAIN = frozenset(range(0x20, 0x7F)) - {ord('"'), ord("\\"), ord("?")}


def _escape_char(ch: str) -> str:
    o = ord(ch)
    return f"\\x{o:02x}" if o < 0x100 else (f"\\u{o:04x}" if o < 0x10000 else f"\\U{o:08x}")


def printable(s: object, keep_newlines: bool = False) -> str:
    """str(s) safe to print on a terminal (see the module docstring)."""
    text = str(s)
    if text.isprintable():
        return text
    return "".join(ch if ch.isprintable() or (keep_newlines and ch == "\n") else _escape_char(ch)
                   for ch in text)


def xml_text(s: str) -> str:
    """s with every character XML 1.0 cannot represent replaced by U+FFFD."""
    return _XML_BAD.sub("\ufffd", s)


def c_string_literal(s: str) -> str:
    """A C99 string literal (with the quotes) whose bytes are the UTF-8 encoding of s."""
    out = ['"']
    for b in s.encode("utf-8", "surrogatepass"):
        out.append(chr(b) if b in _C_PLAIN else f"\\{b:03o}")
    out.append('"')
    return "".join(out)


def fixed(x: float, decimals: int = 2) -> str:
    """x with `decimals` decimals for a message, or in exponent form (4 significant digits) when
    |x| ≥ 1e6 or it is not finite: a 1e300 kg vehicle prints 1.634e+300, not 300 digits."""
    x = float(x)
    return f"{x:.{decimals}f}" if abs(x) < 1e6 else f"{x:.4g}"
