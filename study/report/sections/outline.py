"""The part headings of the page that hold no text of their own but one sentence: the
results, grouped by error kind below them."""

from __future__ import annotations

from study.report.document import Doc, Report


def results(doc: Doc, report: Report) -> None:
    """The "Results" heading: the subsections after it are its parts."""
    doc.h(2, "Results")
    doc.p("Occlusion and silhouette error against step count, cost and view elevation; what "
          "the errors look like; silhouettes with the volume's sides; numerical stability; "
          "cost. Each figure says which command made it.")
