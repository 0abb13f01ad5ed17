"""``pom-study run``: the sweep of a preset, its tables and its report."""

from __future__ import annotations

import argparse

from study.cli.options import METHOD, PRESET, SCENE, int_in

HELP = ("sweep scenes x views x lights x methods x steps; write table and report")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="quick", type=PRESET,
                   help="preset name in scenes/ or a path")
    p.add_argument("--scenes", nargs="+", default=None, type=SCENE,
                   help="restrict to these scenes of the preset, or run scene files "
                        "(FILE.toml) with the preset's settings")
    p.add_argument("--methods", nargs="+", default=None, type=METHOD,
                   help="restrict to these methods")
    p.add_argument("--steps", nargs="+", type=int_in(1), default=None,
                   help="override the step counts")
    p.add_argument("--results", default="results", help="results root; writes <root>/<preset>/")
    p.add_argument("--report-dir", default="report", help="where the report is written")
    p.add_argument("--no-report", action="store_true", help="skip the report at the end")
    p.add_argument("--pdf", action="store_true",
                   help="also print the report as index.pdf (headless Chromium)")
    p.add_argument("--images", action="store_true",
                   help="write every computed render's error strip (truth | method | UV error "
                        "| silhouette) under <results>/<preset>/images/, not only those the "
                        "report shows")
    p.add_argument("--dry-run", action="store_true", help="print the plan and what is cached")
    p.add_argument("--workers", type=int_in(0), default=0,
                   help="run settings on a Dask LocalCluster of this many worker processes "
                        "(0: in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask cluster (tcp://host:8786)")


def run(args: argparse.Namespace) -> int:
    from study.experiments import sweep
    from study.report import build

    def listed(items: list | None) -> tuple | None:
        return None if items is None else tuple(items)

    request = sweep.RunRequest(
        cache_dir=args.cache_dir, no_cache=args.no_cache, preset=args.preset,
        scenes=listed(args.scenes), methods=listed(args.methods), steps=listed(args.steps),
        results=args.results, report_dir=args.report_dir, no_report=args.no_report,
        dry_run=args.dry_run, workers=args.workers, scheduler=args.scheduler, images=args.images,
        pdf=args.pdf)
    return sweep.main(request, write_report=build.write_report, needed=build.needed)
