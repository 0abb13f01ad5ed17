"""``pom-study check``: the shader-quality regression gate."""

from __future__ import annotations

import argparse

HELP = ("regression gate: render the fixed check suite, compare every metric "
        "with the committed baseline under per-metric tolerances; exit 1 on a regression")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--baseline", default=None,
                   help="the baseline file (JSON; default: the package's "
                        "study/data/baseline/check.json)")
    p.add_argument("--update", action="store_true",
                   help="rewrite the baseline from this run (atomically) and print the diff")
    p.add_argument("--method-file", action="append", default=[], metavar="NAME=PATH",
                   help="render suite method NAME from this .glsl file instead (repeatable)")
    p.add_argument("--out", default="results/check",
                   help="where error strips of failing renders are written")
    p.add_argument("--dry-run", action="store_true", help="list the suite and what is cached")


def run(args: argparse.Namespace) -> int:
    from study.gates import check

    return check.main(check.CheckRequest(
        baseline=args.baseline, update=args.update, method_files=tuple(args.method_file),
        out=args.out, dry_run=args.dry_run, cache_dir=args.cache_dir, no_cache=args.no_cache))
