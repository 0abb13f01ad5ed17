"""The part headings of the page that hold no text of their own but one sentence: the
results, grouped by error kind below them."""

from __future__ import annotations

from study.report.document import Doc, Report


def results(doc: Doc, report: Report) -> None:
    """The "Results" heading: the subsections after it are its parts."""
    doc.h(2, "Results")
    doc.p("By kind of error: occlusion (where the visible point lands, and the steps each "
          "method needs), silhouettes (and what drawing the volume's sides removes), "
          "self-shadows; then every kind against the view's elevation, what the errors look "
          "like, and the cost (error against fetches and frame time, the benchmark, numerical "
          "stability). Each figure says which command made it.")
    doc.reproduce([f"pom-study run --preset {report.preset.name}", report.command])
