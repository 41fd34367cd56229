"""The one way amplan's commands print: click.echo of text with non-printable characters escaped.

Names, paths and metadata shown on the console come from files somebody sent (a plan.mcap's
metadata, folder names, error messages quoting a field): `echo` passes every message through
`amplan.text.printable`, so terminal escapes (ESC [ …), other control characters and
bidirectional overrides are shown as \\x1b, \\u202e instead of acting on the terminal.
Newlines amplan put in a message are kept.
"""
from __future__ import annotations

import click

from .text import printable


def echo(message: object = "", err: bool = False) -> None:
    click.echo(printable(message, keep_newlines=True), err=err)
