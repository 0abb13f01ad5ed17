"""The "Reproduction" section: the commands that remake the page, then the environment it
was made in (Mitsuba variant, GL renderer, commit, versions, the run's counts and stage
timings, where the results are)."""

from __future__ import annotations

from study.report.document import Doc, Report


def write(doc: Doc, report: Report) -> None:
    """The heading, the commands, and one bullet list from run.json (or the run's own
    record)."""
    df, run, results_dir = report.df, report.run, report.results_dir
    doc.h(2, "Reproduction")
    name = report.preset.name
    doc.p("From a clone of the repository, `make study` sets everything up and runs the "
          "quick preset and its tuned schedules; the commands it runs, and the others this "
          "page reads, are:")
    doc.reproduce([f"pom-study run --preset {name}", report.command,
                   "pom-study bench --preset quick   # the performance section",
                   "pom-study stress                 # the numerical stress test"])
    doc.h(3, "Environment")
    versions = run.get("versions", {})
    doc.bullets([
        f"Mitsuba variant: `{run.get('mitsuba_variant', df['mitsuba_variant'].iloc[0])}` "
        f"({run.get('variant_reason', '')})",
        f"GL renderer: `{run.get('gl_renderer', df['gl_renderer'].iloc[0])}` (frame times on "
        "llvmpipe are CPU times, useful only as ratios; GPU timer queries are recorded only "
        "where they mean something)",
        f"git commit `{run.get('git_commit')}`, pom-study {run.get('package_version')}",
        "versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()),
        f"run: {run.get('renders_done', '?')} renders done, {run.get('rows_from_cache', '?')} "
        f"rows from the cache, {run.get('seconds_total', '?')} s; stages (s): "
        + ", ".join(f"{k} {v}" for k, v in run.get("seconds_by_stage", {}).items()),
        f"results: `{results_dir}/results.parquet`, `results.csv`, `floor.csv`, `run.json`",
    ])
