"""``pom-study tune``: the cheapest step schedule that meets an error target."""

from __future__ import annotations

import argparse

from study.cli.options import METHOD, PRESET, SCENE, azimuth, elevation, int_in

HELP = ("fit the cheapest step schedule of a method that meets an error target on every "
        "tuning setting (a table per elevation, the classic lerp, steps per texel crossed), "
        "check it on held-out views, scenes and a second map resolution, compare the "
        "engines' defaults; writes schedule.json, tuned_<method>.glsl, parallax_steps.glsl, "
        "settings.csv and a figure. Examples: pom-study tune --method pom --target p95=0.5; "
        "pom-study tune --method relief --target max=1 --scenes my_scene.toml. With --check "
        "SCHEDULE.json --scenes my.toml: render a tuned schedule on your own scenes' views "
        "and report the pass rate, each failing view and the worst; exit 0 when all pass, "
        "3 when any fails")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--method", default="pom", type=METHOD,
                   help="the method (a built-in name or a .glsl file) whose main parameter "
                        "(its step count) is tuned")
    p.add_argument("--target", default="p95=0.5",
                   help="the error target, KEY=LIMIT[,KEY=LIMIT]: p95, p99, max, mean (UV "
                        "error in texels), sil (silhouette 1 - IoU)")
    p.add_argument("--preset", default="quick", type=PRESET,
                   help="the preset whose scenes and settings (map and image size, truth "
                        "samples) are tuned on")
    p.add_argument("--scenes", nargs="+", default=None, type=SCENE,
                   help="tune on these scenes of the preset, or scene files (FILE.toml) "
                        "with the preset's settings")
    p.add_argument("--held-out-scenes", nargs="*", default=["fbm", "stairs"], type=SCENE,
                   help="scenes (names or files) checked but never fitted on")
    p.add_argument("--elevations", nargs="+", type=elevation,
                   default=[90.0, 70.0, 50.0, 35.0, 25.0, 15.0],
                   help="view elevations (deg) fitted on")
    p.add_argument("--azimuths", nargs="+", type=azimuth, default=[30.0, 120.0],
                   help="view azimuths (deg) fitted on")
    p.add_argument("--held-out-elevations", nargs="+", type=elevation,
                   default=[80.0, 60.0, 42.0, 30.0, 20.0], help="held-out view elevations")
    p.add_argument("--held-out-azimuths", nargs="+", type=azimuth, default=[75.0],
                   help="held-out view azimuths")
    p.add_argument("--second-resolution", type=int_in(0, 8192), default=None,
                   help="the map resolution of the held-out resolution check, 0 = none "
                        "(default: twice the preset's heightfield_resolution)")
    p.add_argument("--size", type=int_in(8, 4096), default=None,
                   help="image size in pixels (default: the preset's view grid's)")
    p.add_argument("--no-engines", action="store_true",
                   help="do not render the engines' default schedules")
    p.add_argument("--check", default=None, metavar="SCHEDULE.json",
                   help="check a tune's schedule.json on the --scenes (every view of each, "
                        "at their own map and image size, or --size) against its target, "
                        "and warn where a map is harder than the maps it was fit on; "
                        "exit 0 when every view passes, 3 when any fails (of the other "
                        "options it takes only --scenes, --size and --preset, whose truth "
                        "options score a schedule that records none)")
    p.add_argument("--out", default=None,
                   help="where the outputs go (default: results/tune/<method>)")


def run(args: argparse.Namespace) -> int:
    from study.core.errors import UsageError
    from study.experiments import tune
    from study.report.sections import tuned

    if args.check is not None:
        from study.experiments import tune_check

        if not args.check:
            raise UsageError("--check '': expected the path of a tune's schedule.json")
        if not args.scenes:
            raise UsageError("--check: give the scenes to check it on: --scenes my.toml")
        return tune_check.main(tune_check.CheckRequest(
            schedule=args.check, scenes=tuple(args.scenes), size=args.size,
            preset=args.preset, cache_dir=args.cache_dir, no_cache=args.no_cache))

    request = tune.TuneRequest(
        method=args.method, target=args.target, preset=args.preset,
        scenes=None if args.scenes is None else tuple(args.scenes),
        held_out_scenes=tuple(args.held_out_scenes), elevations=tuple(args.elevations),
        azimuths=tuple(args.azimuths), held_out_elevations=tuple(args.held_out_elevations),
        held_out_azimuths=tuple(args.held_out_azimuths),
        second_resolution=args.second_resolution, size=args.size, no_engines=args.no_engines,
        out=args.out, cache_dir=args.cache_dir, no_cache=args.no_cache)
    return tune.main(request, draw=tuned.draw_figure)
