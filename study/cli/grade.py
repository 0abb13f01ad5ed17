"""``pom-study grade``: a parallax method graded against the truth."""

from __future__ import annotations

import argparse

from study.cli.options import METHOD

FORMATS = ("text", "json", "gradescope")
HELP = ("grade a parallax method (a .glsl file or a built-in name) against the "
        "truth on a fixed suite: points per criterion, total, HTML feedback")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", type=METHOD,
                   help="the method: a .glsl file (docs/assignment.md) or a built-in name")
    p.add_argument("--out", default=None,
                   help="folder of the feedback page (default: results/grade/<name> for a built-in, results/grade/<file stem>-<hash of its path> for a file)")
    p.add_argument("--no-builtin-methods", action="store_true",
                   help="refuse a file that includes a built-in method (methods/*.glsl), with "
                        "zero points: for a course, where the submission must be the "
                        "student's own; the library files (march.glsl, ...) stay allowed")
    p.add_argument("--format", choices=FORMATS, default="text",
                   help="text: the table; json: the grade as JSON on stdout; gradescope: "
                        "also write results.json beside the page, in the format Gradescope's "
                        "autograder reads (total score, one test per criterion with its "
                        "feedback; docs/assignment.md, Gradescope)")
    p.add_argument("--json", dest="format", action="store_const", const="json",
                   default=argparse.SUPPRESS, help="the same as --format json")


def run(args: argparse.Namespace) -> int:
    from study.gates import grade

    return grade.main(grade.GradeRequest(
        file=args.file, out=args.out, no_builtin_methods=args.no_builtin_methods,
        format=args.format, cache_dir=args.cache_dir, no_cache=args.no_cache))
