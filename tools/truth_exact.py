"""The truth against the exact reference of the bilinear surface, before and after its visible
points are made exact (issue 24's done-when).

    python tools/truth_exact.py [--maps bricks cobblestones gravel fbm] [--resolution 512]
        [--elevations 90 45 15 5] [--size 160] [--refine 2] [--spp 16] [--soft N]

For each map (the generators ``bricks``, ``cobblestones``, ``fbm`` and the photographed
``gravel``, at their scenes' depth scales) and each view elevation (azimuth 30, distance 1.8
patch sizes, fov 40, a hard sun at elevation 35, azimuth 200), renders the truth on its
pymeshlab mesh (``--refine``) twice, without and with the exact refinement, and prints per
view: uv p50 / p99 / max in texels against the exact walk (pixels both cover and the walk
finds well-conditioned), coverage mismatch (px), ill-conditioned rays (px, listed by pixel
where there are any), the hard-shadow
disagreement (% of covered px), the seconds per view (buffers, hard shadow and the
image: Mitsuba's direct image at ``--spp`` before, the exact points' shading after, so the
time ratio counts both the exact walk and the render it replaces) and, for the exact truth, the cross-check: Mitsuba's shadow ray on
the mesh from the exact points against the exact shadow ray (``mesh ray %``, of covered px). With ``--soft N``, a second table: a 2-degree light along the
sun with N shadow rays, the truth's visibility before and after against the exact shadow rays
from the exact points (mean |dV| and % of pixels off by more than 0.1; untimed). The mesh
is built once per map, timed cold, and counted in the
per-map time ratio (mesh + views after) / (mesh + views before); Mitsuba's scene is built
and its kernels compiled by an untimed 32 px render first. Nothing is cached.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from study.core import drive  # noqa: E402
from study.core.heightfield import make_heightfield  # noqa: E402
from study.core.mesh import build_mesh  # noqa: E402
from study.core.scene import Light, View  # noqa: E402
from study.core.truth import (  # noqa: E402
    TruthOptions,
    clear_scene_memo,
    cone_directions,
    render_truth,
)

MAPS = {"bricks": ({"generator": "bricks"}, 0.08),
        "cobblestones": ({"generator": "cobblestones"}, 0.08),
        "gravel": ({"texture": "gravel"}, 0.05),
        "fbm": ({"generator": "fbm"}, 0.05)}


def _fmt(v, spec=".2g") -> str:
    return "-" if v is None else format(v, spec)


def soft_residual(depth, ds, cam, light, bufs, rays: int) -> tuple[float, float]:
    """(mean |dV|, fraction off by > 0.1) of a soft-light truth's visibility against the
    fraction of the same ``rays`` directions whose exact shadow ray escapes from the exact
    point (facing by the exact normal), over pixels both cover."""
    import numpy as np

    from pom_gl import reference as ref
    from study.core.metrics import surface_normal

    o, d = cam.primary_rays()
    hit = ref.surface_hit(depth, o, d, ds)
    both = hit["covered"] & bufs["coverage"]
    uv, dep = hit["uv"][both], hit["depth"][both]
    n = surface_normal(depth, uv, ds)
    vis = np.zeros(len(uv))
    for ld in cone_directions(light.direction(), light.angular_radius, rays):
        vis += (n @ ld > 0) & ~ref.exact_shadow(depth, uv, ld, ds, dep)
    diff = np.abs(bufs["visibility"][both] - vis / rays)
    return float(diff.mean()), float((diff > 0.1).mean())


def _soft_table(args, sun: Light) -> None:
    soft = Light("soft", elevation=sun.elevation, azimuth=sun.azimuth, irradiance=3.0,
                 angular_radius=2.0)
    print(f"\nsoft light (2 deg, {args.soft} rays) against the exact shadow rays:")
    print(f"{'map':<13}{'el':>4} {'truth':<7}{'mean |dV|':>10}{'px >0.1 %':>10}")
    for name in args.maps:
        source, ds = MAPS[name]
        depth = make_heightfield(resolution=args.resolution, **source)
        mesh = build_mesh(depth, ds, 1.0, refine=args.refine)
        for el in args.elevations:
            cam = View("v", elevation=el, azimuth=30.0, distance=1.8, fov=40.0,
                       width=args.size, height=args.size).camera(1.0)
            for exact in (False, True):
                tr = render_truth(depth, cam, soft, TruthOptions(
                    ds, mesh=mesh, shadow_rays=args.soft, radiance=False, exact=exact))
                mean, off = soft_residual(depth, ds, cam, soft, tr.buffers, args.soft)
                print(f"{name:<13}{el:>4g} {'exact' if exact else 'mesh':<7}{mean:>10.4f}"
                      f"{100 * off:>10.2f}", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", nargs="+", default=list(MAPS), choices=list(MAPS))
    ap.add_argument("--resolution", type=int, default=512)
    ap.add_argument("--elevations", nargs="+", type=float, default=[90, 45, 15, 5])
    ap.add_argument("--size", type=int, default=160)
    ap.add_argument("--refine", type=int, default=2)
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--soft", type=int, default=0, metavar="N",
                    help="also measure a soft light's visibility with N shadow rays")
    args = ap.parse_args()
    sun = Light("sun", elevation=35.0, azimuth=200.0, irradiance=3.0)
    print(f"{'map':<13}{'el':>4} {'truth':<7}{'uv p50':>9}{'uv p99':>9}{'uv max':>9}"
          f"{'cov mis':>8}{'ill':>5}{'shadow %':>9}{'s/view':>8}{'mesh ray %':>11}")
    for name in args.maps:
        source, ds = MAPS[name]
        depth = make_heightfield(resolution=args.resolution, **source)
        t0 = time.perf_counter()
        mesh = build_mesh(depth, ds, 1.0, refine=args.refine)
        mesh_s = time.perf_counter() - t0
        clear_scene_memo()
        warm = View("w", elevation=45.0, azimuth=30.0, distance=1.8, fov=40.0, width=32,
                    height=32).camera(1.0)
        for exact in (False, True):  # Mitsuba's kernels compiled and the scene built, untimed
            render_truth(depth, warm, sun, TruthOptions(ds, mesh=mesh, shadow_rays=1,
                                                     spp=args.spp, exact=exact))
        total = {False: mesh_s, True: mesh_s}
        for el in args.elevations:
            cam = View("v", elevation=el, azimuth=30.0, distance=1.8, fov=40.0,
                       width=args.size, height=args.size).camera(1.0)
            reference = drive.exact_reference(depth, ds, cam, sun.direction())  # both truths'
            for exact in (False, True):
                t1 = time.perf_counter()
                tr = render_truth(depth, cam, sun, TruthOptions(
                    ds, mesh=mesh, shadow_rays=1, spp=args.spp, exact=exact))
                dt = time.perf_counter() - t1
                total[exact] += dt
                ill: list = []
                r = drive.truth_residual(depth, ds, cam, sun.direction(), tr.buffers,
                                         prefix="r", ill_pixels=ill, exact=reference)
                shadow = r["r_shadow_disagree"]
                counts = tr.meta.get("exact") or {}
                cross = (100 * counts["mesh_shadow_disagree_px"] / counts["covered_px"]
                         if counts.get("covered_px") else None)
                print(f"{name:<13}{el:>4g} {'exact' if exact else 'mesh':<7}"
                      f"{_fmt(r['r_uv_p50']):>9}{_fmt(r['r_uv_p99']):>9}"
                      f"{_fmt(r['r_uv_max']):>9}{r['r_coverage_mismatch']:>8}"
                      f"{r['r_ill_px']:>5}{_fmt(None if shadow is None else 100 * shadow, '.3f'):>9}"
                      f"{dt:>8.3f}{_fmt(cross, '.3f'):>11}", flush=True)
                if ill and exact:
                    print(f"  ill-conditioned rays (row, column): {ill}", flush=True)
        print(f"{name}: mesh build {mesh_s:.2f} s; mesh + {len(args.elevations)} views: "
              f"before {total[False]:.2f} s, after {total[True]:.2f} s, ratio "
              f"{total[True] / total[False]:.2f}", flush=True)
    if args.soft:
        _soft_table(args, sun)
    return 0


if __name__ == "__main__":
    sys.exit(main())
