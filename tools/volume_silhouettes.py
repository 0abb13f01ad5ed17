"""Silhouettes with volume entry (issue 15): the flat quad against the volume mode.

    python tools/volume_silhouettes.py [--preset full] [--elevations 15 5]
        [--methods pom:256 quadtree] [--scenes bricks sine] [--cache-dir .cache]

For every patch scene of the preset (its view grid restricted to ``--elevations``, its
azimuths and image size) renders each of ``--methods`` (``NAME:STEPS``, or ``NAME`` for its
defaults; default pom at 256 steps and quadtree at its defaults), each with
the flat quad (``entry quad``) and with the height volume's sides drawn (``entry volume``,
``Renderer.render(volume=True)``), against the truth's coverage (no light: silhouettes do
not depend on it), and prints per elevation, method and entry: the mean 1 - IoU and its
worst view, the mean hole and false-surface pixels per view, the worst view's holes as a
fraction of the truth's covered pixels, mean view fetches per covered pixel and the mean
wall frame time (llvmpipe). The done-when of issue 15 reads the volume rows.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from study.cli import guarded  # noqa: E402
from study.core import drive  # noqa: E402
from study.core.cache import Cache  # noqa: E402
from study.core.scene import load_preset  # noqa: E402
from study.experiments.sweep import select_scenes  # noqa: E402


def runs(specs: list[str]) -> list[tuple[str, str, dict]]:
    """(label, method, params) of ``NAME:STEPS`` / ``NAME`` specs."""
    import pom_gl

    out = []
    for spec in specs:
        name, _, steps = spec.partition(":")
        if steps:
            out.append((f"{name} {int(steps)}", name, pom_gl.step_params(name, int(steps))))
        else:
            out.append((f"{name} default", name, {}))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="full")
    ap.add_argument("--elevations", nargs="+", type=float, default=[15.0, 5.0])
    ap.add_argument("--methods", nargs="+", default=["pom:256", "quadtree"])
    ap.add_argument("--scenes", nargs="+", default=None)
    ap.add_argument("--cache-dir", default=None)
    args = ap.parse_args()
    preset = load_preset(args.preset)
    if preset.view_grid is not None:
        preset = replace(preset, view_grid=replace(preset.view_grid,
                                                   elevations=tuple(args.elevations)))
    cache = Cache(Path(args.cache_dir) if args.cache_dir else None)
    rows: dict[tuple[float, str, str], list[dict]] = {}
    for scene in select_scenes(preset, args.scenes):
        for view in scene.views:
            if not any(abs(view.elevation - e) < 1e-9 for e in args.elevations):
                continue
            setting = drive.Setting(scene, view, None, preset.truth_spp, preset.shadow_rays,
                                    preset.mesh_refine)
            truth = drive.truth_of(setting, cache)
            covered = int(truth.buffers["coverage"].sum())
            for label, method, params in runs(args.methods):
                for entry in ("quad", "volume"):
                    bufs, stats = drive.render_pom(setting, method, params, cache,
                                                   volume=entry == "volume")
                    m = drive.score(setting, truth, bufs, cache,
                                    timing={"wall_ms": stats["wall_ms"]})
                    m["hole_frac"] = m["sil_hole_px"] / max(covered, 1)
                    rows.setdefault((view.elevation, label, entry), []).append(m)
                    print(f"  {setting.label():<28} {label:<17} {entry:<6} "
                          f"1-IoU {m['sil_1miou']:.4f} holes {m['sil_hole_px']:5d} "
                          f"false {m['sil_false_px']:4d} of {covered:6d}", flush=True)
    print(f"\n{'elev':>5} {'method':<17} {'entry':<6} {'views':>5} {'1-IoU':>8} {'worst':>8} "
          f"{'holes/view':>10} {'false/view':>10} {'worst hole %':>12} {'fetches':>8} "
          f"{'wall ms':>8}")
    for (el, label, entry), ms in sorted(rows.items(), key=lambda kv: (-kv[0][0], kv[0][1:])):
        col = {k: np.array([r[k] for r in ms], dtype=float) for k in ms[0]}
        print(f"{el:>5g} {label:<17} {entry:<6} {len(ms):>5} {col['sil_1miou'].mean():>8.4f} "
              f"{col['sil_1miou'].max():>8.4f} {col['sil_hole_px'].mean():>10.1f} "
              f"{col['sil_false_px'].mean():>10.1f} {100 * col['hole_frac'].max():>12.3f} "
              f"{col['fetches_mean'].mean():>8.1f} {col['wall_ms'].mean():>8.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(guarded(main))
