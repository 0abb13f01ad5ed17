"""The README is the map: every verb and every page of docs/ is reachable from it."""

from __future__ import annotations

import re
from pathlib import Path

from study.cli import build_parser

REPO = Path(__file__).resolve().parent.parent
README = (REPO / "README.md").read_text()


def verbs() -> list[str]:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return sorted(sub.choices)


def test_every_verb_is_in_the_readme():
    missing = [v for v in verbs() if not re.search(rf"pom-study {v}\b", README)]
    assert not missing, f"verbs the README does not show: {missing}"


def test_every_docs_page_is_linked_from_the_readme():
    pages = sorted(p.name for p in (REPO / "docs").glob("*.md"))
    missing = [p for p in pages if f"(docs/{p})" not in README]
    assert not missing, f"docs pages the README does not link: {missing}"
