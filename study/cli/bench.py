"""``pom-study bench``: run time against error; its figures come from the report."""

from __future__ import annotations

import argparse

from study.cli.options import METHOD, PRESET, SCENE, elevation, int_in, positive_float

HELP = ("run time against error: fetches, frame time and error per method and "
        "step count on a preset's scenes; renders/s at 512^2, truth s/view, the study's "
        "time by stage cold and warm; writes <out>/bench.csv, bench.json and "
        "<figures>/bench_*.png. Examples: pom-study bench; pom-study bench --scenes "
        "spikes --methods pom quadtree --elevations 30 20 10 --no-study-timing")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--preset", default="quick", type=PRESET,
                   help="preset whose scenes are benchmarked")
    p.add_argument("--scenes", nargs="+", default=None, type=SCENE,
                   help="restrict to these scenes of the preset, or run scene files "
                        "(FILE.toml) with the preset's settings")
    p.add_argument("--methods", nargs="+", default=None, type=METHOD,
                   help="methods (names or .glsl paths; default: every built-in method)")
    p.add_argument("--steps", nargs="+", type=int_in(1), default=None,
                   help="step counts (default: the preset's)")
    p.add_argument("--elevations", nargs="+", type=elevation, default=None,
                   help="replace the views' elevations (default: the preset's views)")
    p.add_argument("--size", type=int_in(1, 8192), default=256, help="image width = height, pixels")
    p.add_argument("--repeats", type=int_in(1), default=5, help="timed frames per render (median)")
    p.add_argument("--threshold", type=positive_float, default=0.5,
                   help="p95 UV error (texels) of the fetch-ratio comparison")
    _add_sweep_arguments(p)
    _add_study_timing_arguments(p)
    p.add_argument("--out", default="results/bench", help="where bench.csv and bench.json go")
    p.add_argument("--figures", default=None,
                   help="where bench_*.png go (default: <out>/figures; the report draws its "
                        "own from bench.csv)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    """The bench's own sweeps: fetch ratios (synthetic and photographed maps), the cone
    map's build time, the exact shadow's light fetches, renders per second, the relaxed
    cone's convergence table."""
    from study.experiments import bench as bench_defaults

    p.add_argument("--ratio-resolutions", nargs="*", type=int_in(1, 8192),
                   default=list(bench_defaults.RATIO_RESOLUTIONS),
                   help="heightfield resolutions of the fetch-ratio sweep (POM against the "
                        "accelerated methods; none: skip it)")
    p.add_argument("--ratio-elevations", nargs="+", type=elevation,
                   default=list(bench_defaults.RATIO_ELEVATIONS),
                   help="view elevations of the fetch-ratio sweep")
    p.add_argument("--photo-resolutions", nargs="*", type=int_in(1, 8192),
                   default=list(bench_defaults.PHOTO_RESOLUTIONS),
                   help="map resolutions of the fetch-ratio sweep on the photographed "
                        "textures, at --ratio-elevations (none: skip it)")
    p.add_argument("--photo-textures", nargs="+", choices=bench_defaults.PHOTO_TEXTURES,
                   default=list(bench_defaults.PHOTO_TEXTURES),
                   help="photographed textures (scikit-image) of that sweep")
    p.add_argument("--photo-steps", nargs="+", type=int_in(1),
                   default=list(bench_defaults.PHOTO_STEPS),
                   help="step counts of that sweep")
    p.add_argument("--photo-size", type=int_in(1, 8192), default=bench_defaults.PHOTO_SIZE,
                   help="image width = height of that sweep, pixels (its error is measured "
                        "against the exact hit of every pixel's ray)")
    p.add_argument("--photo-repeats", type=int_in(1), default=1,
                   help="timed frames per render of that sweep (its ratios count fetches)")
    p.add_argument("--cone-time-resolutions", nargs="*", type=int_in(1, 8192),
                   default=list(bench_defaults.CONE_TIME_RESOLUTIONS),
                   help="resolutions at which the relaxed cone map's build is timed, on "
                        f"{' and '.join(bench_defaults.CONE_TIME_MAPS)} (none: skip)")
    p.add_argument("--shadow-elevations", nargs="*", type=elevation,
                   default=list(bench_defaults.SHADOW_ELEVATIONS),
                   help="light elevations at which the exact hard shadow's light fetches are "
                        "measured against a 256-step shadow march (none: skip)")
    p.add_argument("--rate-size", type=int_in(0, 8192), default=512,
                   help="image size of the renders-per-second measurement (0: skip)")
    p.add_argument("--no-cone-convergence", action="store_true",
                   help="skip relaxed_cone's convergence table (gravel 256^2, 15 deg: its "
                        "cone map and the variants that remove each cause, against the "
                        "exact hit)")


def _add_study_timing_arguments(p: argparse.ArgumentParser) -> None:
    """How the study itself is timed: cold and warm, and the full preset."""
    from study.experiments.bench import FULL_GOAL_S
    p.add_argument("--no-study-timing", action="store_true",
                   help="skip timing `pom-study run` cold and warm")
    p.add_argument("--full-preset", choices=("estimate", "run", "none"), default="estimate",
                   help="the full preset's time from a fresh cache, printed against the "
                        f"{FULL_GOAL_S:g} s goal: estimated from a sample of its settings (the report not "
                        "included), measured by running `pom-study run --preset full` once "
                        "(report included; 20 minutes on 2 cores), or skipped; "
                        "--no-study-timing skips it too")
    p.add_argument("--full-sample", type=int_in(1), default=2,
                   help="settings per scene the full-preset estimate runs")
    p.add_argument("--study-preset", default=None, type=PRESET,
                   help="preset timed cold and warm (default: --preset)")


def run(args: argparse.Namespace) -> int:
    from study.experiments import bench
    from study.report import bench_figures

    def listed(items: list | None) -> tuple | None:
        return None if items is None else tuple(items)

    request = bench.BenchRequest(
        preset=args.preset, scenes=listed(args.scenes), methods=listed(args.methods),
        steps=listed(args.steps), elevations=listed(args.elevations), size=args.size,
        repeats=args.repeats, threshold=args.threshold,
        ratio_resolutions=tuple(args.ratio_resolutions),
        ratio_elevations=tuple(args.ratio_elevations),
        photo_resolutions=tuple(args.photo_resolutions),
        photo_textures=tuple(args.photo_textures), photo_steps=tuple(args.photo_steps),
        photo_size=args.photo_size, photo_repeats=args.photo_repeats,
        cone_time_resolutions=tuple(args.cone_time_resolutions),
        shadow_elevations=tuple(args.shadow_elevations), rate_size=args.rate_size,
        no_cone_convergence=args.no_cone_convergence, no_study_timing=args.no_study_timing,
        full_preset=args.full_preset, full_sample=args.full_sample,
        study_preset=args.study_preset, out=args.out, figures=args.figures, quiet=args.quiet,
        cache_dir=args.cache_dir, no_cache=args.no_cache)
    return bench.main(request, draw=bench_figures.draw)
