"""Hard-shadow disagreement of the marched-shadow methods at their defaults (issue 26).

    python tools/shadow_defaults.py [--methods pom relief contact secant steep]
        [--sets grade quick maps512] [--size 96] [--param NAME=VALUE ...] [--cache-dir DIR]

For every hard-light setting of the grade suites (``grade``), of the quick preset's patch
scenes (``quick``) and of gravel and fbm with their maps at 512 x 512 (``maps512``), renders
each method at its defaults (plus ``--param``) and prints shadow_disagree (percent of the
compared pixels), the floor (the scored truth's hard shadows against the exact shadow ray
from its own points, :func:`study.core.drive.shadow_floor_disagree`: about 0, since the
truth's points are exact), ``mesh`` (the same for the mesh truth, before its points are
made exact: floor.csv's shadow_floor_disagree, for reference; 6.26% on gravel at 512), the
difference of disagree and floor (``excess``), its two parts (``occl``: pixels where both
normals face the light, each renderer's light ray from its own point, so still a mix of the
light march's error and the visible point's; ``term``: pixels where the two disagree on
facing the light, an error of the visible point, docs/metrics.md), ``own`` (the
light march's own error with the view's taken out: over the method's covered pixels that
face the light by its own normal, the fraction whose lit state differs from the exact
shadow ray cast from the method's own visible point, :func:`study.core.drive.
shadow_own_disagree`; its floor is 0), the view and light fetches per pixel (mean; light
also max). Then the worst difference over all rows (the defaults converge where it is at
most 0.5%), the worst occlusion part, the worst ``own`` per method, and per set and
method the views within the floor + 0.5%, the worst excess, term and own and the mean
view and light fetches per pixel (docs/methods.md, Shadow defaults).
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
    print(f"{'setting':<34} {'method':<8} {'disagree':>8} {'floor':>7} {'mesh':>7} {'excess':>7} "
          f"{'occl':>6} {'term':>6} {'own':>6} {'view f/px':>9} {'light f/px':>10} {'max':>5}")
    rows = []
    for which in args.sets:
        for scene, (spp, rays, refine) in scenes_of(which, args.size):
            for setting in drive.settings_of(scene, spp, rays, refine):
                if setting.light is None or setting.light.angular_radius != 0:
                    continue
                truth = drive.truth_of(setting, cache)
                # the floor: the scored truth's own hard shadows against the exact shadow
                # ray from its points (its points are exact, so ~0); the mesh truth's, the
                # study's floor.csv column, printed beside it
                fl = drive.shadow_floor_disagree(drive.depth_map(scene, cache),
                                                 scene.depth_scale, setting.light.direction(),
                                                 truth.buffers) or 0.0
                mesh = (drive.reference_floor(setting, cache, truth) or {}).get(
                    "shadow_floor_disagree") or 0.0
                for method in args.methods:
                    row = measure(setting, truth, method, extra, cache)
                    label = f"{which}:{setting.label()}"
                    if row is None:  # no pixel both cover with a UV error under a texel
                        print(f"{label:<34} {method:<8} no compared pixels")
                        continue
                    rows.append({**row, "set": which, "label": label, "method": method,
                                 "excess": row["disagree"] - fl})
                    print(f"{label:<34} {method:<8} {100 * row['disagree']:>7.2f}% "
                          f"{100 * fl:>6.2f}% {100 * mesh:>6.2f}% "
                          f"{100 * (row['disagree'] - fl):>6.2f}% "
                          f"{100 * row['occl']:>5.2f}% {100 * row['term']:>5.2f}% "
                          f"{_pct(row['own']):>6} {row['view']:>9.1f} {row['light']:>10.1f} "
                          f"{row['light_max']:>5.0f}", flush=True)
    summarize(rows, args.sets, args.methods)
    return 0


def measure(setting, truth, method: str, extra: dict, cache: Cache) -> dict | None:
    """One method's row on one setting at its defaults (plus ``extra``): shadow_disagree,
    its occlusion and terminator parts, ``own`` (None where no covered pixel faces the
    light) and the view and light fetches per covered pixel (light: mean and max). None
    where no pixel is compared."""
    scene = setting.scene
    bufs, _ = drive.render_pom(setting, method, dict(extra), cache)
    m = drive.score(setting, truth, bufs, cache, image=False)
    if m["shadow_disagree"] is None:
        return None
    cov = bufs["coverage"]
    own = drive.shadow_own_disagree(drive.depth_map(scene, cache), scene.depth_scale,
                                    setting.light.direction(), bufs)["own"]
    return {"disagree": m["shadow_disagree"], "occl": m["shadow_occl_disagree"] or 0.0,
            "term": m["shadow_term_disagree"] or 0.0, "own": own,
            "view": float(bufs["fetches_view"][cov].mean()),
            "light": float(bufs["fetches_light"][cov].mean()),
            "light_max": float(bufs["fetches_light"][cov].max())}


def summarize(rows: list[dict], sets: list[str], methods: list[str]) -> None:
    """The worst lines over all rows, then per set and method: the views within the floor +
    0.5%, the worst excess, term and own, and the mean view and light fetches per pixel."""
    def top(key, subset):
        r = max(subset, key=lambda r: r[key] or 0.0)
        return f"{100 * (r[key] or 0.0):.2f}% ({r['label']} {r['method']})"

    if not rows:
        return
    print(f"worst excess over the floor: {top('excess', rows)}")
    print(f"worst occlusion part (both normals face the light): {top('occl', rows)}")
    for method in methods:
        mine = [r for r in rows if r["method"] == method]
        if mine:
            print(f"worst own (the light march from the method's own point, against the "
                  f"exact ray): {method} {top('own', mine)}")
    print(f"{'set':<8} {'method':<8} {'within':>7} {'excess':>7} {'term':>6} {'own':>6} "
          f"{'view f/px':>9} {'light f/px':>10}")
    for which in sets:
        for method in methods:
            mine = [r for r in rows if r["set"] == which and r["method"] == method]
            if not mine:
                continue
            within = sum(r["excess"] <= 0.005 for r in mine)
            print(f"{which:<8} {method:<8} {within:>3} / {len(mine):<2} "
                  f"{100 * max(r['excess'] for r in mine):>6.2f}% "
                  f"{100 * max(r['term'] for r in mine):>5.2f}% "
                  f"{100 * max(r['own'] or 0.0 for r in mine):>5.2f}% "
                  f"{sum(r['view'] for r in mine) / len(mine):>9.1f} "
                  f"{sum(r['light'] for r in mine) / len(mine):>10.1f}")


def _pct(value: float | None) -> str:
    """A fraction as a percentage for the table ('-': none)."""
    return "-" if value is None else f"{100 * value:.2f}%"


if __name__ == "__main__":
    sys.exit(guarded(main))
