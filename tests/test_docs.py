"""Every citation of the design document resolves: it names docs/DESIGN.md, and the section it
quotes is a heading of that file."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [
    p
    for d in ("agents", "analysis", "db", "studies", "sweeper", "tests", "benchmarks")
    for p in (ROOT / d).rglob("*.py")
    if p != Path(__file__).resolve()
] + [ROOT / "README.md", ROOT / "pyproject.toml"]


def headings() -> set[str]:
    """The design document's headings and its bold decision names (``**One update rule.**``)."""
    text = (ROOT / "docs" / "DESIGN.md").read_text()
    return {m.group(1).strip() for m in re.finditer(r"^#+\s+(.+)$", text, re.M)} | {
        m.group(1).strip() for m in re.finditer(r"\*\*([^*]+?)\.?\*\*", text)
    }


def test_design_citations_name_the_file_in_the_repository_and_an_existing_section():
    known = headings()
    bad = []
    for path in SOURCES:
        text = path.read_text()
        for m in re.finditer(r"(\S*)DESIGN\.md(?:[\"',]*\s*\(?\"([^\"]*)\")?", text):
            where, section = m.group(1), " ".join((m.group(2) or "").split())
            if not where.endswith("docs/"):
                bad.append(f"{path.relative_to(ROOT)}: {m.group(0)!r} does not name docs/DESIGN.md")
            elif section and section[0].isupper() and not any(h.startswith(section) for h in known):
                bad.append(
                    f"{path.relative_to(ROOT)}: section {section!r} is not a heading of docs/DESIGN.md"
                )
    assert not bad, "\n".join(bad)
