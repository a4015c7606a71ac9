"""The report's writer: safe file names and atomic writes inside the report folder, and the
``Writer`` that collects the files, the messages and the page's sections while the report is built.

Names come from shared, untrusted rows (a suite such as ``x/../../elsewhere``): every written path
is slugged and checked to lie inside the report folder, and a link planted there is replaced,
never followed.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, TypeVar

import pandas as pd

from analysis import safe_text

log = logging.getLogger("analysis.report")

FIGURES_DIR = "figures"
_UNSAFE = re.compile(r"[^A-Za-z0-9_-]+")

BlockKind = Literal["figure", "table", "text"]
T = TypeVar("T")


def slug(name: str) -> str:
    """A file-name part made only of ``[A-Za-z0-9_-]`` (names come from shared, untrusted rows)."""
    return _UNSAFE.sub("_", str(name)).strip("_") or "_"


def inside(root: Path, *parts: str) -> Path:
    """``root / parts[0] / ... / parts[-1]``, each part one slugged path component (the last keeps
    its extension), checked to resolve inside ``root``: a name built from shared, untrusted rows
    (a suite such as ``x/../../elsewhere``) can never place a file outside the report folder."""
    *dirs, last = parts
    stem, dot, ext = last.rpartition(".")
    name = f"{slug(stem)}.{slug(ext)}" if dot else slug(last)
    path = root.joinpath(*(slug(d) for d in dirs), name)
    if not path.parent.resolve().is_relative_to(
        root.resolve()
    ):  # a folder linked out of the report
        raise ValueError(f"refusing to write {path} outside the report folder {root}")
    return path


def replace_file(path: Path, write: Callable[[Path], object]) -> Path:
    """Write ``path`` as a new file: ``write`` fills a temporary file beside it, which then
    replaces whatever ``path`` was; a link planted at ``path`` is replaced, never followed, so
    nothing outside the report folder is ever written through it."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return path


@dataclass
class Block:
    """One item of a page section: a figure (``path``), a table (``frame``, its files ``links``)
    or a line of text (``caption``)."""

    kind: BlockKind
    caption: str
    path: Path | None = None
    frame: pd.DataFrame | None = None
    links: tuple[Path, ...] = ()
    title: str = ""  # a table's short title (its folded summary line)
    open: bool = False  # a table shown unfolded


@dataclass
class Section:
    """A titled part of the page; its blocks are appended while the report is built."""

    title: str
    intro: str = ""
    blocks: list[Block] = field(default_factory=list)


class Writer:
    """Accumulates files, messages and the HTML sections while the report is built."""

    def __init__(self, out_dir: Path) -> None:
        self.out_dir = out_dir
        self.figures: list[Path] = []
        self.tables: list[Path] = []
        self.missing: list[str] = []
        self.notes: list[str] = []
        self.sections: list[Section] = []

    def section(self, title: str, intro: str = "") -> Section:
        """The page section titled ``title``: made (with ``intro``) at the end of the page, or the
        one already made, so that two steps can fill one section."""
        for s in self.sections:
            if s.title == title:
                return s
        s = Section(title, intro)
        self.sections.append(s)
        return s

    def figure(
        self, section: Section, name: str, caption: str, draw: Callable[[Path], object]
    ) -> None:
        path = inside(self.out_dir, FIGURES_DIR, name)
        replace_file(path, draw)
        self.figures.append(path)
        section.blocks.append(Block("figure", caption, path=path))

    def text(self, section: Section, line: str) -> None:
        """A line of text shown in ``section`` (between its figures and its tables)."""
        section.blocks.append(Block("text", line))

    def table(
        self,
        section: Section | None,
        stem: str,
        frame: pd.DataFrame,
        caption: str,
        markdown: str | None = None,
        show: pd.DataFrame | None = None,
        title: str = "",
        unfolded: bool = False,
    ) -> None:
        """Write ``frame`` as ``stem``.csv (and ``markdown`` as ``stem``.md) and show it (``show``,
        by default ``frame``) in ``section``; text from the storage made safe first (``safe_text``)."""
        frame, show = safe_text.frame(frame), None if show is None else safe_text.frame(show)
        md_text = None if markdown is None else safe_text.markdown(markdown)
        csv = replace_file(
            inside(self.out_dir, f"{stem}.csv"),
            lambda p: safe_text.spreadsheet(frame).to_csv(p, index=False),
        )
        self.tables.append(csv)
        links = [csv]
        if md_text is not None:
            md = replace_file(inside(self.out_dir, f"{stem}.md"), lambda p: p.write_text(md_text))
            self.tables.append(md)
            links.append(md)
        if section is not None:
            section.blocks.append(
                Block(
                    "table",
                    caption,
                    frame=frame if show is None else show,
                    links=tuple(links),
                    title=title or stem.replace("_", " "),
                    open=unfolded,
                )
            )

    def compute(self, name: str, step: Callable[[], T], default: T) -> T:
        """``step()``, or ``default`` should it fail unexpectedly: the error is logged and listed
        in ``missing`` (the report must never raise), and the other steps still run."""
        try:
            return step()
        except Exception as exc:  # the report must never raise: record and go on
            log.exception("report section %s failed", name)
            self.missing.append(f"error while making the {name}: {type(exc).__name__}: {exc}")
            return default

    def run(self, name: str, step: Callable[[], object]) -> None:
        """Run one step of the report, as ``compute`` does."""
        self.compute(name, step, None)
