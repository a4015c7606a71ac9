"""Text from the storage (task, method and study names, hyperparameter values), made safe for the
report's files: control characters (terminal escape sequences, NUL, line breaks inside a cell)
removed everywhere, and HTML tags stripped from the CSV and markdown files, so that neither a
terminal showing a file nor a markdown viewer rendering one runs what a row holds. The markdown
files hold no link at all (the report writes none; a ``[x](javascript:...)`` from a row is shown
as text), and a CSV text cell that a spreadsheet would take for a formula gets a leading ``'``
(``spreadsheet``; numbers stay numbers). ``index.html`` escapes its text itself (``html.escape``,
pandas' ``to_html``, which makes no links) and is cleaned of control characters whole (``page``).
"""

from __future__ import annotations

import re

import pandas as pd

CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")
"""C0 and C1 control characters, DEL: none belongs in a table cell."""
FILE_CONTROL = re.compile(r"[\x00-\x09\x0b-\x1f\x7f-\x9f]")
"""The control characters a whole file may not hold: all but the line feed."""
TAG = re.compile(r"<[A-Za-z/!?][^<>]*>")
"""An HTML tag, comment or declaration, as markdown passes it through raw."""


def strip_tags(text: str) -> str:
    """``text`` without HTML tags, removed until none is left (``<scr<b>ipt>`` too)."""
    while True:
        stripped = TAG.sub("", text)
        if stripped == text:
            return text
        text = stripped


def cell(value: object) -> object:
    """A table cell as the CSV and markdown files may hold it: text (and the text of a dict or
    list) without control characters or HTML tags; numbers and missing values as they are."""
    if isinstance(value, (dict, list, tuple)):
        value = str(value)
    if not isinstance(value, str):
        return value
    return strip_tags(CONTROL.sub("", value))


def frame(df: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``df`` with every text cell and column name made safe (``cell``)."""
    out = df.rename(columns=lambda c: cell(c) if isinstance(c, str) else c)
    for i, dtype in enumerate(out.dtypes):
        if dtype == object:  # noqa: E721
            out.isetitem(i, out.iloc[:, i].map(cell))
    return out


LINK = re.compile(r"\](?=[(:])")
"""The ``]`` of an inline link (``](``) or of a reference definition (``]:``)."""
FORMULA_START = ("=", "+", "-", "@", "\t", "\r")
"""What a spreadsheet reads as the start of a formula (OWASP's CSV injection list)."""
NUMBER = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")


def markdown(text: str) -> str:
    """A markdown file's text without control characters (line feeds kept), HTML tags (autolinks
    ``<javascript:...>`` too) or links: the ``(`` or ``:`` after a ``]`` is escaped, so that
    ``[x](javascript:...)`` and ``[x]: data:...`` render as the text they are."""
    return LINK.sub(r"]\\", strip_tags(FILE_CONTROL.sub("", text)))


def spreadsheet_cell(value: object) -> object:
    """A CSV cell a spreadsheet will not run: text starting with ``=``, ``+``, ``-``, ``@``, a tab
    or a carriage return gets a leading ``'`` unless it is a plain number (``-1.5`` stays one);
    numbers and missing values are left as they are."""
    if isinstance(value, str) and value.startswith(FORMULA_START) and not NUMBER.fullmatch(value):
        return "'" + value
    return value


def spreadsheet(df: pd.DataFrame) -> pd.DataFrame:
    """A copy of ``df`` whose text cells and column names are ``spreadsheet_cell``s: what the
    report's CSV files hold."""
    out = df.rename(columns=lambda c: spreadsheet_cell(c) if isinstance(c, str) else c)
    for i, dtype in enumerate(out.dtypes):
        if dtype == object:  # noqa: E721
            out.isetitem(i, out.iloc[:, i].map(spreadsheet_cell))
    return out


def page(text: str) -> str:
    """An HTML page's text without control characters (line feeds kept)."""
    return FILE_CONTROL.sub("", text)
