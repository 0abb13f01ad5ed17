"""The page's title (the abstract and the method follow as their own sections)."""

from __future__ import annotations

from study.report.document import Doc, Report

TITLE = "How many steps does parallax occlusion mapping need?"


def write(doc: Doc, report: Report) -> None:
    """The title."""
    doc.h(1, TITLE)
