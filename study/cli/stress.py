"""``pom-study stress``: the numerical stress test."""

from __future__ import annotations

import argparse

from study.cli.options import METHOD, positive_float

HELP = ("numerical stress test: every method at grazing views (to 0.5 deg), "
        "depth scales 0.001..0.5, steps 1..4096, maps 1x1..4096^2 (8/16-bit, float, "
        "stairs, spikes), UVs near 1e5, f16 heights and targets; writes <out>/stress.csv; "
        "exit 3 when a render holds NaN/Inf, leaves the patch or the ray, drifts, or "
        "its error grows with steps. Examples: pom-study stress --quick; "
        "pom-study stress --families angles steps --methods pom relief")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true",
                   help="a subset of the cases (under a minute; the test suite runs it)")
    p.add_argument("--out", default="results/stress", help="where stress.csv and run.json go")
    p.add_argument("--methods", nargs="+", default=None, type=METHOD,
                   help="methods (names or .glsl paths; default: every built-in method)")
    p.add_argument("--families", nargs="+", default=None,
                   help="only these case families: angles depth steps maps uv_offset precision")
    from study.experiments.stress import AUX_BUDGET_S

    p.add_argument("--aux-budget", type=positive_float, default=AUX_BUDGET_S,
                   help="seconds an accelerated method's auxiliary map may take to build; "
                        "past it the method is skipped on that map (a row says so)")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")


def run(args: argparse.Namespace) -> int:
    from study.experiments import stress

    return stress.main(stress.StressRequest(
        quick=args.quick, methods=None if args.methods is None else tuple(args.methods),
        families=None if args.families is None else tuple(args.families), out=args.out,
        aux_budget=args.aux_budget, no_progress=args.no_progress))
