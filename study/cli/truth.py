"""``pom-study truth``: the ground-truth buffers of one view (Mitsuba)."""

from __future__ import annotations

import argparse

from study.cli.options import LIGHT, SCENE, VIEW, int_in

HELP = ("ray trace the ground-truth buffers of one view (Mitsuba)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", type=SCENE, help="scene name in scenes/ or a path")
    p.add_argument("--view", default=None, type=VIEW, help="view name (default: the scene's first)")
    p.add_argument("--light", default=None, type=LIGHT,
                   help="light name (default: the scene's first)")
    p.add_argument("--spp", type=int_in(1, 4096), default=16,
                   help="samples per pixel of the shaded image")
    p.add_argument("--mesh-refine", type=int, choices=(1, 2, 4), default=2,
                   help="sub-cells per texel cell of the truth mesh (the presets use 2)")
    p.add_argument("--out", required=True, help="output folder")


def run(args: argparse.Namespace) -> int:
    from study.core import drive

    return drive.truth_main(drive.TruthRequest(
        scene=args.scene, view=args.view, light=args.light, spp=args.spp,
        mesh_refine=args.mesh_refine, out=args.out, cache_dir=args.cache_dir,
        no_cache=args.no_cache))
