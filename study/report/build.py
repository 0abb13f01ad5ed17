"""The study report: ``report/index.md`` and ``report/index.html`` with figures.

:data:`SECTIONS` is the page, in order: each entry is a section module's
``write(doc, report)`` (``study/report/sections/``), which reads the
:class:`~study.report.document.Report` context's tables and draws its own figures. A new
section or figure is one module there plus one entry here (docs/architecture.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from study.core.cache import Cache, write_text_atomic
from study.report.document import Doc, Report, load_results, split_entries, split_surfaces
from study.report.sections import (
    abstract,
    curved,
    environment,
    errors,
    findings,
    floor,
    intro,
    limitations,
    method,
    outline,
    performance,
    steps,
    stress,
    tuned,
    volume,
)
from study.report.style import use_agg

# The paper's order: title, abstract and contents; method (with the truth's floor);
# results; tuned schedules; curved surfaces; limitations; reproduction.
SECTIONS: tuple[Callable[[Doc, Report], None], ...] = (
    intro.write,
    abstract.write,
    method.write,
    floor.write,
    outline.results,
    findings.write,
    errors.kind_section("occlusion"),
    steps.write,
    errors.kind_section("silhouette"),
    volume.write,
    errors.kind_section("shadow"),
    errors.write_elevation,
    steps.write_strips,
    errors.write_cost,
    performance.write,
    stress.write,
    tuned.write,
    curved.write,
    limitations.write,
    environment.write,
)


def load_report(results_dir: Path, report_dir: Path, cache: Cache | None = None,
                preset_name: str | None = None, run_info: dict | None = None) -> Report:
    """The :class:`Report` context of ``results_dir``'s tables (``run_info``, the run's own
    record, defaults to run.json; the preset to the one the run names, else the folder's
    name), writing to ``report_dir``."""
    from study.core.scene import load_preset

    df, floor_table, run = load_results(results_dir)
    df, df_curved = split_surfaces(df)
    df, df_volume = split_entries(df)
    run = run_info or run
    preset = load_preset(preset_name or run.get("preset_path") or results_dir.name)
    return Report(results_dir=results_dir, report_dir=report_dir, df=df, df_curved=df_curved,
                  df_volume=df_volume,
                  floor=floor_table, run=run, preset=preset, cache=cache or Cache(),
                  command=f"pom-study report --preset {preset.name}")


def write_report(results_dir: Path, report_dir: Path, cache: Cache | None = None,
                 preset_name: str | None = None, run_info: dict | None = None,
                 pdf: bool = False) -> Path:
    """Write ``report_dir/index.md``, ``index.html`` and ``figures/`` from the results: every
    entry of :data:`SECTIONS` in order, on one :class:`Doc`; with ``pdf``, ``index.pdf``
    too, printed from the HTML by headless Chromium (:mod:`study.report.browser`).

    ``run_info`` (the run's options, versions and timings) defaults to ``run.json``."""
    use_agg()
    report = load_report(results_dir, report_dir, cache, preset_name, run_info)
    report.figures.mkdir(parents=True, exist_ok=True)
    doc = Doc()
    for section in SECTIONS:
        section(doc, report)
    report_dir.mkdir(parents=True, exist_ok=True)
    md = report_dir / "index.md"
    write_text_atomic(md, doc.markdown())
    write_text_atomic(report_dir / "index.html", doc.html(intro.TITLE))
    print(f"wrote {md} and {report_dir / 'index.html'}")
    if pdf:
        from study.report.browser import print_pdf

        print(f"wrote {print_pdf(report_dir / 'index.html', report_dir / 'index.pdf')}")
    return md


# the report's fixed files (its figures are named after what they show)
REPORT_FILES = ["index.md", "index.html"]


@dataclass(frozen=True)
class ReportRequest:
    """What ``pom-study report`` writes (study/cli/report.py fills every field): the report of
    ``<results>/<preset's name>/`` into ``report_dir``; ``preset`` a name or a preset file;
    ``cache_dir`` (None: the default) and ``no_cache`` the cache's; ``pdf``: index.pdf too."""

    preset: str
    results: str
    report_dir: str
    cache_dir: str | None
    no_cache: bool
    pdf: bool = False


def main(request: ReportRequest) -> int:
    """``pom-study report``: :func:`write_report` of a run's results table."""
    from study.core.errors import as_usage
    from study.core.paths import OutputError, check_name, check_outputs, output_dir
    from study.core.scene import load_preset

    cache = Cache(request.cache_dir, enabled=not request.no_cache)
    if Path(request.preset).suffix == ".toml":
        name = load_preset(request.preset).name
    else:
        with as_usage(OutputError):  # a name as typed that would leave --results
            name = check_name(request.preset, "--preset")
    results = Path(output_dir(request.results, "--results")) / name
    check_outputs(output_dir(request.report_dir, "--report-dir"),
                  REPORT_FILES + (["index.pdf"] if request.pdf else []), "--report-dir")
    if not (results / "results.parquet").is_file():
        raise FileNotFoundError(2, "no results table here (run `pom-study run --preset "
                                f"{request.preset}` first)", str(results / "results.parquet"))
    write_report(results, output_dir(request.report_dir, "--report-dir"), cache=cache,
                 preset_name=request.preset if Path(request.preset).suffix == ".toml" else None,
                 pdf=request.pdf)
    return 0
