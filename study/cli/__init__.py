"""``pom-study``: the command line. One verb per job; every option shows its default."""

from __future__ import annotations

import argparse
import os
import sys
import textwrap
from collections.abc import Callable

NOT_YET: dict[str, str] = {}

EXAMPLES = """\
Examples:
  pom-study run                          # the quick preset: sweep, table, report
  pom-study run --preset full            # the report-grade sweep
  pom-study run --dry-run                # print the plan: what is cached, what would run
  pom-study run --scenes bricks --methods pom relief
  pom-study run --workers 2              # settings in parallel on a Dask LocalCluster
  pom-study render bricks --view oblique --method pom --param steps=32 --out out/pom
  pom-study truth bricks --view oblique --out out/truth
  pom-study report                       # rebuild report/ from results/quick
  pom-study check                        # the regression gate against study/data/baseline/
  pom-study check --update               # rewrite the baseline, print the diff
  pom-study check --method-file pom=my_pom.glsl   # would this shader pass the gate?
  pom-study grade my_method.glsl         # grade a parallax method; HTML feedback page
  pom-study grade relief --json          # a built-in, machine-readable
  pom-study bench                        # run time against error; cold and warm study time
  pom-study cache info                   # entries and bytes per product kind
  pom-study cache clear
"""


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Shows every default, except where the help already says what the default is."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "(default" in text:
            return text
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """An argument error is one ``pom-study: error:`` line (exit 2, as for any usage
    error), not argparse's usage block."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"pom-study: error: {self.prog}: {message} (see {self.prog} --help)\n")


def int_in(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer in [lo, hi] (hi None: no upper bound)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r}: expected an integer") from None
        if value < lo or (hi is not None and value > hi):
            rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise argparse.ArgumentTypeError(f"{text}: expected an integer {rng}")
        return value

    parse.__name__ = "integer"
    return parse


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected a number") from None
    if not (value > 0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"{text}: expected a finite number > 0")
    return value


def elevation(text: str) -> float:
    """An argparse type: a view elevation in degrees, in (0, 90]."""
    value = positive_float(text)
    if value > 90:
        raise argparse.ArgumentTypeError(f"{text}: expected an elevation in (0, 90] degrees")
    return value


def _not_yet(verb: str) -> Callable[[argparse.Namespace], int]:
    def handler(_args: argparse.Namespace) -> int:
        print(f"pom-study {verb}: not implemented yet; it arrives with {NOT_YET[verb]}.",
              file=sys.stderr)
        return 2

    return handler


def _cmd_run(args: argparse.Namespace) -> int:
    from study.experiments import sweep
    from study.report import document

    return sweep.main(args, write_report=document.write_report)


def _cmd_report(args: argparse.Namespace) -> int:
    from study.report import document as report

    return report.main(args)


def _cmd_render(args: argparse.Namespace) -> int:
    from study.core import drive

    return drive.render_main(args)


def _cmd_truth(args: argparse.Namespace) -> int:
    from study.core import drive

    return drive.truth_main(args)


def _cmd_check(args: argparse.Namespace) -> int:
    from study.gates import check

    return check.main(args)


def _cmd_grade(args: argparse.Namespace) -> int:
    from study.gates import grade

    return grade.main(args)


def _cmd_bench(args: argparse.Namespace) -> int:
    from study.experiments import bench
    from study.report import bench_figures

    return bench.main(args, draw=bench_figures.draw)


def _cmd_stress(args: argparse.Namespace) -> int:
    from study.experiments import stress

    return stress.main(args)


def _cmd_cache(args: argparse.Namespace) -> int:
    from study.core.cache import MARKER, Cache

    cache = Cache(args.cache_dir)
    if args.action == "info":
        info = cache.info()
        other = cache.foreign_files()
        note = (f"; {len(other)} files that are not cache entries (e.g. {other[0]})"
                if other else "")
        if cache.root.is_dir() and not cache.marker.exists():
            note += f"; no {MARKER} marker: not made by pom-study, or from before the marker"
        if not info:
            print(f"cache {cache.root}: empty{note}")
            return 0
        total = sum(v["bytes"] for v in info.values())
        print(f"cache {cache.root}: {total / 1e6:.1f} MB{note}")
        for kind, v in info.items():
            print(f"  {kind:<14} {v['entries']:>6} entries {v['bytes'] / 1e6:>9.1f} MB")
        return 0
    if not cache.root.exists():
        print(f"cache {cache.root}: does not exist, nothing to clear")
        return 0
    done = cache.clear()
    kept = (f"; kept {len(done.kept)} files that are not cache entries (e.g. {done.kept[0]})"
            if done.kept else "")
    print(f"cache {cache.root}: removed {done.removed} files{kept}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="pom-study",
        description="Parallax occlusion mapping measured against a ray-traced ground truth.",
        epilog=EXAMPLES,
        formatter_class=HelpFormatter,
    )
    sub = parser.add_subparsers(dest="verb", metavar="VERB", required=True,
                                parser_class=Parser)

    def verb(name: str, help_: str, handler: Callable[[argparse.Namespace], int]):
        p = sub.add_parser(name, help=help_, description=help_, epilog=EXAMPLES,
                           formatter_class=HelpFormatter)
        p.set_defaults(handler=handler)
        p.add_argument("--cache-dir", default=None,
                       help="cache folder, marked by a .pom-study-cache file; `cache clear` "
                            "deletes only its entries (default: $POM_STUDY_CACHE if set and "
                            "not empty, else .cache/ in the repo)")
        p.add_argument("--no-cache", action="store_true", help="recompute everything, store nothing")
        return p

    p = verb("run", "sweep scenes x views x lights x methods x steps; write table and report",
             _cmd_run)
    p.add_argument("--preset", default="quick", help="preset name in study/data/scenes/ or a path")
    p.add_argument("--scenes", nargs="+", default=None,
                   help="restrict to these scenes of the preset, or run scene files "
                        "(FILE.toml) with the preset's settings")
    p.add_argument("--methods", nargs="+", default=None, help="restrict to these methods")
    p.add_argument("--steps", nargs="+", type=int_in(1), default=None,
                   help="override the step counts")
    p.add_argument("--results", default="results", help="results root; writes <root>/<preset>/")
    p.add_argument("--report-dir", default="report", help="where the report is written")
    p.add_argument("--no-report", action="store_true", help="skip the report at the end")
    p.add_argument("--dry-run", action="store_true", help="print the plan and what is cached")
    p.add_argument("--workers", type=int_in(0), default=0,
                   help="run settings on a Dask LocalCluster of this many worker processes "
                        "(0: in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on an existing Dask cluster (tcp://host:8786)")

    p = verb("report", "write report/index.md and index.html from a results table", _cmd_report)
    p.add_argument("--preset", default="quick", help="which results/<preset> to report on")
    p.add_argument("--results", default="results", help="results root")
    p.add_argument("--report-dir", default="report", help="where the report is written")

    p = verb("render", "render one view of a scene with one parallax method (pom_gl)", _cmd_render)
    p.add_argument("scene", help="scene name in study/data/scenes/ or a path")
    p.add_argument("--view", default=None, help="view name (default: the scene's first)")
    p.add_argument("--light", default=None, help="light name (default: the scene's first)")
    p.add_argument("--method", default="pom", help="method name, or a path to a .glsl file")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a method parameter (repeatable)")
    p.add_argument("--out", required=True, help="output folder")

    p = verb("truth", "ray trace the ground-truth buffers of one view (Mitsuba)", _cmd_truth)
    p.add_argument("scene", help="scene name in study/data/scenes/ or a path")
    p.add_argument("--view", default=None, help="view name (default: the scene's first)")
    p.add_argument("--light", default=None, help="light name (default: the scene's first)")
    p.add_argument("--spp", type=int_in(1, 4096), default=16,
                   help="samples per pixel of the shaded image")
    p.add_argument("--mesh-refine", type=int, choices=(1, 2, 4), default=2,
                   help="sub-cells per texel cell of the truth mesh (the presets use 2)")
    p.add_argument("--out", required=True, help="output folder")

    p = verb("bench", "run time against error: fetches, frame time and error per method and "
             "step count on a preset's scenes; renders/s at 512^2, truth s/view, the study's "
             "time by stage cold and warm; writes <out>/bench.csv, bench.json and "
             "<figures>/bench_*.png. Examples: pom-study bench; pom-study bench --scenes "
             "spikes --methods pom quadtree --elevations 30 20 10 --no-study-timing",
             _cmd_bench)
    p.add_argument("--preset", default="quick", help="preset whose scenes are benchmarked")
    p.add_argument("--scenes", nargs="+", default=None,
                   help="restrict to these scenes of the preset, or run scene files "
                        "(FILE.toml) with the preset's settings")
    p.add_argument("--methods", nargs="+", default=None,
                   help="methods (names or .glsl paths; default: every built-in method)")
    p.add_argument("--steps", nargs="+", type=int_in(1), default=None,
                   help="step counts (default: the preset's)")
    p.add_argument("--elevations", nargs="+", type=elevation, default=None,
                   help="replace the views' elevations (default: the preset's views)")
    p.add_argument("--size", type=int_in(1, 8192), default=256, help="image width = height, pixels")
    p.add_argument("--repeats", type=int_in(1), default=5, help="timed frames per render (median)")
    p.add_argument("--threshold", type=positive_float, default=0.5,
                   help="p95 UV error (texels) of the fetch-ratio comparison")
    from study.experiments import bench as bench_defaults

    p.add_argument("--ratio-resolutions", nargs="*", type=int_in(1, 8192),
                   default=list(bench_defaults.RATIO_RESOLUTIONS),
                   help="heightfield resolutions of the fetch-ratio sweep (POM against the "
                        "accelerated methods; none: skip it)")
    p.add_argument("--ratio-elevations", nargs="+", type=elevation,
                   default=list(bench_defaults.RATIO_ELEVATIONS),
                   help="view elevations of the fetch-ratio sweep")
    p.add_argument("--cone-max-resolution", type=int_in(1, 8192),
                   default=bench_defaults.CONE_MAX_RESOLUTION,
                   help="largest map the sweep runs relaxed_cone on (its cone map takes "
                        "minutes above)")
    p.add_argument("--rate-size", type=int_in(0, 8192), default=512,
                   help="image size of the renders-per-second measurement (0: skip)")
    p.add_argument("--no-study-timing", action="store_true",
                   help="skip timing `pom-study run` cold and warm")
    p.add_argument("--study-preset", default=None,
                   help="preset timed cold and warm (default: --preset)")
    p.add_argument("--out", default="results/bench", help="where bench.csv and bench.json go")
    p.add_argument("--figures", default=None,
                   help="where bench_*.png go (default: <out>/figures; the report draws its "
                        "own from bench.csv)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")

    p = verb("stress", "numerical stress test: every method at grazing views (to 0.5 deg), "
             "depth scales 0.001..0.5, steps 1..4096, maps 1x1..4096^2 (8/16-bit, float, "
             "stairs, spikes), UVs near 1e5, f16 heights and targets; writes <out>/stress.csv; "
             "exit 3 when a render holds NaN/Inf, leaves the patch or the ray, drifts, or "
             "its error grows with steps. Examples: pom-study stress --quick; "
             "pom-study stress --families angles steps --methods pom relief", _cmd_stress)
    p.add_argument("--quick", action="store_true",
                   help="a subset of the cases (under a minute; the test suite runs it)")
    p.add_argument("--out", default="results/stress", help="where stress.csv and run.json go")
    p.add_argument("--methods", nargs="+", default=None,
                   help="methods (names or .glsl paths; default: every built-in method)")
    p.add_argument("--families", nargs="+", default=None,
                   help="only these case families: angles depth steps maps uv_offset precision")
    p.add_argument("--aux-budget", type=positive_float, default=30.0,
                   help="seconds an accelerated method's auxiliary map may take to build; "
                        "past it the method is skipped on that map (a row says so)")
    p.add_argument("--no-progress", action="store_true", help="no progress line on stderr")

    p = verb("check", "regression gate: render the fixed check suite, compare every metric "
             "with the committed baseline under per-metric tolerances; exit 1 on a regression",
             _cmd_check)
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

    p = verb("grade", "grade a parallax method (a .glsl file or a built-in name) against the "
             "truth on a fixed suite: points per criterion, total, HTML feedback", _cmd_grade)
    p.add_argument("file", help="the method: a .glsl file (docs/assignment.md) or a built-in name")
    p.add_argument("--out", default=None,
                   help="folder of the feedback page (default: results/grade/<file stem>)")
    p.add_argument("--json", action="store_true",
                   help="print the grade as JSON on stdout instead of the table")

    p = verb("cache", "inspect or clear the content-keyed cache: `clear` deletes the cache's "
             "own entries only, in a folder carrying its marker, while no run uses it",
             _cmd_cache)
    p.add_argument("action", choices=("info", "clear"), help="what to do")
    return parser


def error_line(exc: BaseException) -> str | None:
    """The one line a user gets for ``exc``, or None where it is not a user-facing error
    (a bug: its traceback is kept). Bad input anywhere raises a ValueError (SceneError,
    HeightfieldError, OutputError, ...), a shader error (refused, not compiling, a bad
    parameter), a CacheError, an OSError (a file, a full disk) or a MemoryError."""
    from study.core.cache import CacheError

    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        text = f"{exc.filename}: {exc.strerror}"
    elif isinstance(exc, MemoryError):
        text = f"out of memory: {exc}" if str(exc) else "out of memory"
    elif isinstance(exc, (ValueError, CacheError, OSError)) or _is_shader_error(exc):
        text = str(exc)
    else:
        return None
    return "pom-study: error: " + textwrap.shorten(" ".join(text.split()), 2000)


def _is_shader_error(exc: BaseException) -> bool:
    pom_gl = sys.modules.get("pom_gl")  # only loaded when something used it
    return pom_gl is not None and isinstance(exc, pom_gl.ShaderError)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except KeyboardInterrupt:
        print("pom-study: interrupted; cached work is kept, rerun to resume", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - user errors become one line, bugs re-raise
        line = error_line(exc)
        if line is None or os.environ.get("POM_STUDY_DEBUG"):
            raise
        print(line, file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
