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

# The sections that show what the table alone does not hold (images, extra renders): each
# ``needs(report)`` names, from the tables, the products it reads
# (study.experiments.products); the run makes them after the table, before the report.
NEEDS: tuple[Callable[[Report], list], ...] = (findings.needs, volume.needs, steps.needs)


def load_report(results_dir: Path, report_dir: Path, cache: Cache | None = None,
                preset_name: str | None = None, run_info: dict | None = None) -> Report:
    """The :class:`Report` context of ``results_dir``'s tables (``run_info``, the run's own
    record, defaults to run.json; the preset to the one the run names, else the folder's
    name), writing to ``report_dir``."""
    df, floor_table, run = load_results(results_dir)
    df, df_curved = split_surfaces(df)
    df, df_volume = split_entries(df)
    run = run_info or run
    preset = load_preset_of(results_dir, preset_name, run)
    return Report(results_dir=results_dir, report_dir=report_dir, df=df, df_curved=df_curved,
                  df_volume=df_volume,
                  floor=floor_table, run=run, preset=preset, cache=cache or Cache(),
                  command=f"pom-study report --preset {preset.name}")


def needed(results_dir: Path, preset_name: str | None = None) -> list:
    """The products the report's sections read (:data:`NEEDS`), for the tables of
    ``results_dir``: what ``pom-study run`` makes after its table (it is handed this)."""
    report = load_report(Path(results_dir), Path(results_dir), preset_name=preset_name)
    return [request for need in NEEDS for request in need(report)]


def make_needed(results_dir: Path, cache: Cache, preset_name: str | None = None) -> None:
    """The products :func:`needed` names, made for the settings of the run that wrote
    ``results_dir`` (run.json's preset and options; the preset's own scenes, so renders of
    a scene file given to ``--scenes`` are not found and their sections say so)."""
    from study.experiments import sweep

    run = load_results(Path(results_dir))[2]
    options = run.get("options", {}) if isinstance(run.get("options"), dict) else {}
    preset = load_preset_of(results_dir, preset_name, run)
    listed = [options.get(k) if isinstance(options.get(k), list) else None
              for k in ("methods", "steps")]
    try:
        plan = sweep.build_plan(preset, None, *listed)
    except ValueError:  # options of another version: the preset's own plan
        plan = sweep.build_plan(preset)
    made = sweep.make_products(plan, needed(results_dir, str(preset.path)), cache,
                               Path(results_dir))
    print(f"products the report reads: {made.served} from cache, {made.made} made"
          + (f", {made.missing} not found in the run's plan" if made.missing else ""))


def load_preset_of(results_dir: Path, preset_name: str | None, run: dict):
    """The preset of a results folder: ``preset_name``, else the one its run names, else
    the folder's name."""
    from study.core.scene import load_preset

    return load_preset(preset_name or run.get("preset_path") or Path(results_dir).name)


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
    preset_name = request.preset if Path(request.preset).suffix == ".toml" else None
    make_needed(results, cache, preset_name)
    write_report(results, output_dir(request.report_dir, "--report-dir"), cache=cache,
                 preset_name=preset_name, pdf=request.pdf)
    return 0
