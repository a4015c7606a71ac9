"""The report's offline page, ``index.html``: a contents bar, what is missing, the notes, then
each section with its figures first and its tables folded; inline CSS, images by relative path,
no scripts and no links out.
"""

from __future__ import annotations

import html
from pathlib import Path

import pandas as pd

from analysis import finals_kind, safe_text
from analysis.writer import Block, Writer, replace_file, slug

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1320px; margin: 0 auto; padding: 0 1.2em 3em;
  color: #222; line-height: 1.4; }
h1 { margin: 0.6em 0 0.2em; } h2 { border-bottom: 1px solid #bbb; margin: 1.8em 0 0.5em; padding-bottom: 0.1em; }
.lede { color: #444; margin: 0.2em 0 0.8em; }
nav ol { display: flex; flex-wrap: wrap; gap: 0.3em 1.2em; list-style: none; padding: 0.5em 0.8em; margin: 0;
  background: #f4f4f4; border-radius: 4px; }
.status { margin: 0.8em 0; } .status h2 { font-size: 1.05em; border: none; margin: 0.6em 0 0.2em; }
.missing li { color: #8a3b00; } .missing { margin: 0.2em 0; }
.intro { max-width: 75em; }
.figures { display: flex; flex-wrap: wrap; gap: 0 1.5em; align-items: flex-start; }
figure { margin: 0.6em 0 1.2em; max-width: 100%; } figure img { width: 100%; height: auto; border: 1px solid #ddd; }
figcaption, .caption { font-size: 0.92em; color: #444; margin: 0.3em 0; max-width: 75em; }
details { margin: 0.5em 0; border: 1px solid #ddd; border-radius: 4px; padding: 0.3em 0.7em; background: #fcfcfc; }
summary { cursor: pointer; font-weight: 600; } summary .rows { font-weight: normal; color: #666; }
.scroll { overflow-x: auto; }
table { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0; }
th, td { border: 1px solid #ccc; padding: 2px 6px; text-align: right; vertical-align: top; } th { background: #f0f0f0; }
table.text td, table.text th { text-align: left; } table.text td:last-child { color: #555; }
table.text td:nth-child(-n+2) { white-space: nowrap; }
"""


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _anchor(title: str, taken: set[str]) -> str:
    base = slug(title.lower().replace(" ", "-")) or "section"
    name, k = base, 2
    while name in taken:
        name, k = f"{base}-{k}", k + 1
    taken.add(name)
    return name


def _table_html(frame: pd.DataFrame) -> str:
    texty = any(isinstance(v, str) and len(v) > 40 for col in frame.columns for v in frame[col])
    table = frame.to_html(
        index=False, na_rep="", float_format=_fmt, border=0, classes="text" if texty else None
    )
    return table.replace(' border="0"', "")  # an obsolete attribute in HTML5


FIGURE_SCALE = (
    0.75  # figures are shown at this fraction of their pixel size (sharp, and two fit side by side)
)


def _png_size(path: Path) -> tuple[int, int] | None:
    """A PNG's pixel width and height, from its header (None if it is no PNG)."""
    try:
        with open(path, "rb") as f:
            head = f.read(24)
    except OSError:
        return None
    if len(head) < 24 or not head.startswith(b"\x89PNG\r\n\x1a\n"):
        return None
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def _block_html(w: Writer, b: Block) -> str:
    if b.kind == "figure" and b.path is not None:
        rel = html.escape(b.path.relative_to(w.out_dir).as_posix())
        cap = html.escape(b.caption)
        size = _png_size(b.path)
        if size is None:
            return f"<figure><a href='{rel}'><img src='{rel}' alt='{cap}'></a><figcaption>{cap}</figcaption></figure>"
        width, height = (round(v * FIGURE_SCALE) for v in size)
        return (
            f"<figure style='width: {width}px'><a href='{rel}'><img src='{rel}' alt='{cap}' width='{width}' "
            f"height='{height}'></a><figcaption>{cap}</figcaption></figure>"
        )
    if b.kind == "table" and b.frame is not None:
        links = ", ".join(
            f"<a href='{html.escape(p.name)}'>{html.escape(p.name)}</a>" for p in b.links
        )
        rows = f"{len(b.frame)} row{'' if len(b.frame) == 1 else 's'}"
        body = (
            f"<div class='scroll'>{_table_html(b.frame)}</div>"
            if len(b.frame)
            else "<p><em>empty</em></p>"
        )
        caption = f"{html.escape(b.caption)} " if b.caption else ""
        return (
            f"<details{' open' if b.open else ''}><summary>{html.escape(b.title)} <span class='rows'>({rows})"
            f"</span></summary><p class='caption'>{caption}Files: {links}.</p>{body}</details>"
        )
    if b.kind == "text":
        return f"<p>{html.escape(b.caption)}</p>"
    return ""


def write_index(w: Writer, reps: int, seed: int, kind: str) -> None:
    """index.html: a contents bar, what is missing, the notes (folded), then each section with its
    figures first and its tables folded (``<details>``); images by relative path, no scripts."""
    taken: set[str] = set()
    anchors = [_anchor(s.title, taken) for s in w.sections]
    parts = [
        "<!DOCTYPE html>",
        "<html lang='en'><head><meta charset='utf-8'>",
        "<meta name='viewport' content='width=device-width, initial-scale=1'>",
        f"<title>Outer-PPO report</title><style>{_CSS}</style></head><body>",
        "<header><h1>Outer-PPO sweep report</h1>",
        f"<p class='lede'>{len(w.figures)} figures, {len(w.tables)} tables; bootstrap: {reps} replications, seed "
        f"{seed}. Figures first (click one for full size), tables folded below them; every table is also a CSV / "
        f"markdown file next to this page. {html.escape(finals_kind.describe(kind))}</p>",
    ]
    contents = "".join(
        f"<li><a href='#{a}'>{html.escape(s.title)}</a></li>" for a, s in zip(anchors, w.sections)
    )
    parts.append(f"<nav aria-label='Contents'><ol>{contents}</ol></nav></header>")
    parts.append("<div class='status'><h2>Missing</h2>")
    if w.missing:
        parts.append(
            "<ul class='missing'>"
            + "".join(f"<li>{html.escape(m)}</li>" for m in w.missing)
            + "</ul>"
        )
    else:
        parts.append("<p>Nothing: every section could be computed.</p>")
    if w.notes:
        parts.append(
            f"<details class='notes'><summary>Notes <span class='rows'>({len(w.notes)})</span></summary>"
            "<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in w.notes) + "</ul></details>"
        )
    parts.append("</div>")
    order = {"figure": 0, "text": 1, "table": 2}
    for a, s in zip(anchors, w.sections):
        parts.append(f"<section id='{a}'><h2>{html.escape(s.title)}</h2>")
        if s.intro:
            parts.append(f"<p class='intro'>{html.escape(s.intro)}</p>")
        blocks = sorted(
            s.blocks, key=lambda b: order.get(b.kind, 3)
        )  # stable: figures, then text, then tables
        figures = [_block_html(w, b) for b in blocks if b.kind == "figure"]
        if figures:
            parts.append("<div class='figures'>" + "".join(figures) + "</div>")
        parts.extend(_block_html(w, b) for b in blocks if b.kind != "figure")
        parts.append("</section>")
    parts.append("</body></html>")
    try:
        text = safe_text.page("\n".join(parts))  # names from the storage: no raw control characters
        replace_file(w.out_dir / "index.html", lambda p: p.write_text(text, encoding="utf-8"))
    except OSError as exc:
        w.missing.append(f"cannot write index.html: {exc}")
