"""``pom-study render``: one view of a scene with one parallax method (pom_gl)."""

from __future__ import annotations

import argparse

from study.cli.options import LIGHT, METHOD, SCENE, VIEW

HELP = ("render one view of a scene with one parallax method (pom_gl)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", type=SCENE, help="scene name in scenes/ or a path")
    p.add_argument("--view", default=None, type=VIEW, help="view name (default: the scene's first)")
    p.add_argument("--light", default=None, type=LIGHT,
                   help="light name (default: the scene's first)")
    p.add_argument("--method", default="pom", type=METHOD,
                   help="method name, or a path to a .glsl file")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a method parameter (repeatable)")
    p.add_argument("--volume", action="store_true",
                   help="the patch's volume mode: the height volume's sides drawn too, so "
                   "silhouettes are right (a method with side entry; as the sweep's "
                   "volume_methods)")
    p.add_argument("--out", required=True,
                   help="output folder: METHOD.exr, METHOD.json, METHOD.png and depth.npy")


def run(args: argparse.Namespace) -> int:
    from study.core import drive

    return drive.render_main(drive.RenderRequest(
        scene=args.scene, view=args.view, light=args.light, method=args.method,
        params=tuple(args.param), volume=args.volume, out=args.out, cache_dir=args.cache_dir,
        no_cache=args.no_cache))
