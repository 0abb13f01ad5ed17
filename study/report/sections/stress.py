"""The "Numerical stress test" section, from ``<results root>/stress/stress.csv`` (made by
``pom-study stress``) when it exists; a note otherwise."""

from __future__ import annotations

from pathlib import Path

from study.report.document import Doc, Report


def write(doc: Doc, report: Report) -> None:
    """The numerical stress test's section, from ``<results root>/stress/stress.csv`` (made by
    ``pom-study stress``) when it exists; a note otherwise."""
    from study.experiments import stress

    results_dir = report.results_dir
    df = stress.load_table(Path(results_dir).parent / "stress")
    if df is None or not len(df):
        doc.h(3, "Numerical stress test")
        doc.p("Not run with these results: `pom-study stress` writes the table this section "
              "is made from.")
        return
    failing = int((~df["ok"].astype(bool)).sum())
    skipped = int(stress.skipped_rows(df).sum())
    doc.h(3, "Numerical stress test")
    doc.p(f"{len(df) - skipped} renders ({skipped} skipped) of {df['method'].nunique()} "
          f"methods over {df['case'].nunique()} "
          "cases that push one input at a time to its edge: views down to "
          f"{df['elevation'].min():g} deg, depth scales {df['depth_scale'].min():g} to "
          f"{df['depth_scale'].max():g}, up to {int(df['steps'].max())} steps, maps from "
          f"{int(df['map_h'].min())} x {int(df['map_w'].min())} to {int(df['map_h'].max())} x "
          f"{int(df['map_w'].max())}, UVs translated by up to {df['uv_offset'].abs().max():g}, "
          f"half-float heights and targets. {failing} renders fail a check"
          + (": " + ", ".join(f"{k} ({v})" for k, v in stress.failure_kinds(df).items())
             if failing else "") + ". Checks: no NaN or Inf anywhere, covered UVs inside the "
          "patch and on the ray's footprint, error against the exact hit not growing with "
          "steps, translated and half-float renders agreeing with their float32 twins "
          "(`docs/stability.md`). Made by `pom-study stress`; table "
          f"`{Path(results_dir).parent / 'stress' / 'stress.csv'}`.")
    header, rows = stress.summary_table(df)
    doc.table(header, rows)
