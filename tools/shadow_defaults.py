"""Hard-shadow disagreement of the marched-shadow methods at their defaults (issue 26).

    python tools/shadow_defaults.py [--methods pom relief contact secant steep]
        [--sets grade quick maps512] [--size 96] [--param NAME=VALUE ...] [--cache-dir DIR]

For every hard-light setting of the grade suites (``grade``), of the quick preset's patch
scenes (``quick``) and of gravel and fbm with their maps at 512 x 512 (``maps512``), renders
each method at its defaults (plus ``--param``) and prints shadow_disagree (percent of the
compared pixels), the measured floor (the truth against the exact shadow ray,
shadow_floor_disagree), their difference, its two parts (``occl``: pixels where both
normals face the light, the light march's own error; ``term``: pixels where the two
disagree on facing the light, an error of the visible point, docs/metrics.md), ``own`` (the
light march's own error with the view's taken out: over the method's covered pixels that
face the light by its own normal, the fraction whose lit state differs from the exact
shadow ray cast from the method's own visible point, :func:`study.core.drive.
shadow_own_disagree`; its floor is 0), the view and light fetches per pixel (mean; light
also max). The last lines give the worst difference over all rows (the defaults converge
where it is at most 0.5%), the worst occlusion part and the worst ``own`` per method.
``--size`` sets the images' longer side (the grade suites keep 96).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from study.cli import guarded  # noqa: E402
from study.core import drive  # noqa: E402
from study.core.cache import Cache  # noqa: E402
from study.core.paths import SCENES_DIR  # noqa: E402
from study.core.scene import load_preset, load_scene  # noqa: E402
from study.gates.grade.suite import TRUTH_OPTIONS  # noqa: E402


def scenes_of(which: str, size: int) -> list:
    """(scene, truth options) of one set."""
    def resize(s):
        return replace(s, views=tuple(replace(v, width=size, height=size) for v in s.views))

    if which == "grade":
        grade = TRUTH_OPTIONS  # the grader's own truth options
        options = (grade["truth_spp"], grade["shadow_rays"], grade["mesh_refine"])
        return [(load_scene(SCENES_DIR / "suites" / f"{n}.toml"), options)
                for n in ("grade_bricks", "grade_sine", "grade_stairs")]
    if which == "quick":
        p = load_preset("quick")
        return [(resize(s), (p.truth_spp, p.shadow_rays, p.mesh_refine))
                for s in p.load_scenes() if not s.surface.sweep_only]
    if which == "maps512":
        out = []
        for n in ("gravel", "fbm"):
            s = load_scene(n)
            s = replace(s, heightfield=replace(s.heightfield, resolution=512))
            out.append((resize(s), (8, 32, 1)))
        return out
    raise SystemExit(f"--sets: {which!r}: expected grade, quick or maps512")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", nargs="+", default=["pom", "relief", "contact", "secant",
                                                     "steep"])
    ap.add_argument("--sets", nargs="+", default=["grade", "quick", "maps512"])
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("--param", nargs="*", default=[])
    ap.add_argument("--cache-dir", default=None)
    args = ap.parse_args()
    cache = Cache(Path(args.cache_dir) if args.cache_dir else None)
    extra = drive.parse_params(args.param)
    print(f"{'setting':<34} {'method':<8} {'disagree':>8} {'floor':>7} {'excess':>7} "
          f"{'occl':>6} {'term':>6} {'own':>6} {'view f/px':>9} {'light f/px':>10} {'max':>5}")
    worst = (-1.0, "")
    worst_occl = (-1.0, "")
    worst_own = {m: (-1.0, "") for m in args.methods}
    for which in args.sets:
        for scene, (spp, rays, refine) in scenes_of(which, args.size):
            for setting in drive.settings_of(scene, spp, rays, refine):
                if setting.light is None or setting.light.angular_radius != 0:
                    continue
                truth = drive.truth_of(setting, cache)
                depth = drive.depth_map(scene, cache)
                light_dir = setting.light.direction()
                fl = (drive.reference_floor(setting, cache, truth) or {}).get(
                    "shadow_floor_disagree") or 0.0
                for method in args.methods:
                    bufs, _ = drive.render_pom(setting, method, dict(extra), cache)
                    m = drive.score(setting, truth, bufs, cache, image=False)
                    cov = bufs["coverage"]
                    light = bufs["fetches_light"][cov]
                    view = bufs["fetches_view"][cov]
                    own = drive.shadow_own_disagree(depth, scene.depth_scale, light_dir,
                                                    bufs)["own"]
                    d = m["shadow_disagree"]
                    if d is None:  # no pixel both cover with a UV error under a texel
                        print(f"{which}:{setting.label():<34} {method:<8} no compared pixels")
                        continue
                    occl, term = m["shadow_occl_disagree"] or 0.0, m["shadow_term_disagree"] or 0.0
                    label = f"{which}:{setting.label()}"
                    worst = max(worst, (d - fl, f"{label} {method}"))
                    worst_occl = max(worst_occl, (occl, f"{label} {method}"))
                    worst_own[method] = max(worst_own[method], (own or 0.0, label))
                    print(f"{label:<34} {method:<8} {100 * d:>7.2f}% {100 * fl:>6.2f}% "
                          f"{100 * (d - fl):>6.2f}% {100 * occl:>5.2f}% {100 * term:>5.2f}% "
                          f"{_pct(own):>6} {view.mean():>9.1f} {light.mean():>10.1f} "
                          f"{light.max():>5.0f}", flush=True)
    print(f"worst excess over the floor: {100 * worst[0]:.2f}% ({worst[1]})")
    print(f"worst occlusion part (both normals face the light: the light march's own): "
          f"{100 * worst_occl[0]:.2f}% ({worst_occl[1]})")
    for method, (own, label) in worst_own.items():
        print(f"worst own (the light march from the method's own point, against the exact "
              f"ray): {method} {100 * own:.2f}% ({label})")
    return 0


def _pct(value: float | None) -> str:
    """A fraction as a percentage for the table ('-': none)."""
    return "-" if value is None else f"{100 * value:.2f}%"


if __name__ == "__main__":
    sys.exit(guarded(main))
