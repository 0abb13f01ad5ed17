"""Light fetches of the exact hard shadow against a 256-step shadow march (issue 14).

For the quick preset's patch maps (bricks, sine, spikes at its heightfield resolution) and
view grid, with the scene's hard light moved to elevations 60, 30 and 10 deg (its azimuth
kept), quadtree renders each view twice from the same visible points: hard shadows by
``shadow_exact.glsl`` (``exact_shadow = 1``, the default) and by shadow.glsl's march with
256 samples (``exact_shadow = 0``, ``shadow_steps = 256``). It prints, per light
elevation and over all views and maps: the mean light fetches per covered pixel of each,
their ratio (goal: <= 1/4), and each one's shadow disagreement with the truth (Mitsuba,
``shadow_disagree`` of study.core.metrics, mean over the views) beside the measured floor
(``shadow_floor_disagree``), and ``dis ray``: the disagreement of the numpy exact ray
(reference.exact_shadow, which also darkens a point facing away from the light) from
quadtree's visible points, what the frame gives once its light-facing test uses the
surface's own normal. Usage (from the repository root):

    python tools/shadow_fetches.py [--cache-dir .cache] [--preset quick]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pom_gl import reference  # noqa: E402
from study.core import drive  # noqa: E402
from study.core.cache import Cache  # noqa: E402
from study.core.scene import load_preset  # noqa: E402

ELEVATIONS = (60.0, 30.0, 10.0)
MARCH = {"exact_shadow": 0, "shadow_steps": 256}


def _num(v) -> float:
    return float("nan") if v is None else float(v)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cache-dir", default=".cache")
    ap.add_argument("--preset", default="quick")
    args = ap.parse_args()
    preset = load_preset(args.preset)
    cache = Cache(Path(args.cache_dir))
    scenes = [s for s in preset.load_scenes() if not s.surface.curved and s.exercises.shadows]
    print(f"{'light el':>8} {'exact':>8} {'march256':>9} {'ratio':>6} "
          f"{'dis exact':>9} {'dis march':>9} {'dis ray':>8} {'floor':>7}  (mean over "
          f"{', '.join(s.name for s in scenes)} x {len(scenes[0].views)} views)")
    for el in ELEVATIONS:
        f_exact, f_march, d_exact, d_march, d_ray, floors = [], [], [], [], [], []
        for scene in scenes:
            sun = next(lt for lt in scene.lights if lt.angular_radius == 0)
            light = replace(sun, name=f"el{el:g}", elevation=el)
            for view in scene.views:
                setting = drive.Setting(scene, view, light, preset.truth_spp,
                                        preset.shadow_rays, preset.mesh_refine)
                truth = drive.truth_of(setting, cache)
                floor = drive.reference_floor(setting, cache, truth)
                floors.append(_num(floor["shadow_floor_disagree"]))
                for params, fetches, dis in (({}, f_exact, d_exact), (MARCH, f_march, d_march)):
                    bufs, _ = drive.render_pom(setting, "quadtree", params, cache)
                    cov = bufs["coverage"]
                    fetches.append(bufs["fetches_light"][cov].mean() if cov.any() else 0.0)
                    row = drive.score(setting, truth, bufs, cache, image=False)
                    dis.append(_num(row["shadow_disagree"]))
                    if not params:  # the exact ray from the same points, facing included
                        depth = drive.depth_map(scene, cache)
                        vis = np.zeros_like(bufs["visibility"])
                        vis[cov] = ~reference.exact_shadow(depth, bufs["uv"][cov],
                                                           light.direction(), scene.depth_scale)
                        row = drive.score(setting, truth, dict(bufs, visibility=vis), cache,
                                          image=False)
                        d_ray.append(_num(row["shadow_disagree"]))
        fe, fm = float(np.mean(f_exact)), float(np.mean(f_march))
        print(f"{el:8g} {fe:8.2f} {fm:9.2f} {fe / fm:6.3f} {np.nanmean(d_exact):9.4f} "
              f"{np.nanmean(d_march):9.4f} {np.nanmean(d_ray):8.4f} {np.nanmean(floors):7.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
