"""``pom-study report``: the report from a results table."""

from __future__ import annotations

import argparse

HELP = ("write report/index.md and index.html from a results table")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="quick", help="which results/<preset> to report on")
    p.add_argument("--results", default="results", help="results root")
    p.add_argument("--report-dir", default="report", help="where the report is written")
    p.add_argument("--pdf", action="store_true",
                   help="also print the report as index.pdf (headless Chromium)")


def run(args: argparse.Namespace) -> int:
    from study.report import build

    return build.main(build.ReportRequest(
        preset=args.preset, results=args.results, report_dir=args.report_dir,
        cache_dir=args.cache_dir, no_cache=args.no_cache, pdf=args.pdf))
