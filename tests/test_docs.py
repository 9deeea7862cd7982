"""The repository stands on its own: every document the code cites is in it."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted((ROOT / "omniloc").rglob("*.py")) + sorted((ROOT / "benchmarks").glob("*.py")) + [ROOT / "README.md"]


def test_every_cited_document_exists():
    cited = set()
    for path in SOURCES:
        cited |= set(re.findall(r"docs/[\w./-]+\.md", path.read_text()))
    assert "docs/conventions.md" in cited and "docs/paper.md" in cited
    missing = sorted(c for c in cited if not (ROOT / c).is_file())
    assert not missing, f"cited but not in the repository: {missing}"


def test_no_citation_of_files_outside_the_repository():
    offenders = [
        str(p.relative_to(ROOT))
        for p in SOURCES
        if re.search(r"PAPER-NOTES|CONVENTIONS\b|\.\./shared", p.read_text())
    ]
    assert not offenders, f"these cite documents that a clone does not have: {offenders}"
