"""Text from the storage (task, method and study names, hyperparameter values), made safe for the
report's files: control characters (terminal escape sequences, NUL, line breaks inside a cell)
removed everywhere, and HTML tags stripped from the CSV and markdown files, so that neither a
terminal showing a file nor a markdown viewer rendering one runs what a row holds. ``index.html``
escapes its text itself (``html.escape``, pandas' ``to_html``) and is cleaned of control
characters whole (``page``).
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


def markdown(text: str) -> str:
    """A markdown file's text without control characters (line feeds kept) or HTML tags."""
    return strip_tags(FILE_CONTROL.sub("", text))


def page(text: str) -> str:
    """An HTML page's text without control characters (line feeds kept)."""
    return FILE_CONTROL.sub("", text)
