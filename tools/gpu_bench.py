"""The GPU numbers of the report's performance section: GL frame time per method (GL timer
queries, which mean something on an NVIDIA GPU) at 1024^2 and 4096^2 height maps, and the
truth's seconds per view with Mitsuba's ``cuda_ad_rgb``.

    python tools/gpu_bench.py [--out results/gpu] [--maps 1024 4096] [--smoke]

Run by ``tools/gpu_bench.sh``, which first checks there is an NVIDIA GPU and sets up the
virtual environment. Here the same checks are made on what the process actually got: GL's
``GL_RENDERER`` must not be a software rasterizer and the Mitsuba variant
(``study.core.variant``, which picks ``cuda_ad_rgb`` where a CUDA device answers its probe)
must be ``cuda_ad_rgb``; otherwise it refuses with one line. ``--smoke`` runs the same code
on whatever is there (llvmpipe, ``llvm_ad_rgb``) on small maps, to test the script, and
marks its output ``smoke``: the report never shows those as GPU numbers.

The settings are the quick preset's ``--scene`` (bricks) with its map generated at each
``--maps`` resolution (``study.experiments.bench.ratio_settings``: one view per elevation,
the scene's hard light, the truth mesh with one vertex per texel center), the GL frames at
``--size`` px, the truth at ``--truth-size`` px (the full preset's film: its exact stage
walks every pixel's ray through the map's cells on the CPU). Writes ``<out>/gpu_bench.csv``
(one row per map, elevation, method and step count) and ``<out>/gpu_bench.json`` (the
device, the rows, the truth's times) and prints them.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

STEPS = (64, 256)  # each searching method at these counts, beside its own default


class Refused(Exception):
    """Not on a GPU: one line, exit 2."""


def device_name() -> str:
    """The NVIDIA GPU's name and driver (``nvidia-smi``), or "" where there is none."""
    try:
        out = subprocess.run(["nvidia-smi", "--query-gpu=name,driver_version",
                              "--format=csv,noheader"], capture_output=True, text=True,
                             timeout=30)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip().splitlines()[0] if out.returncode == 0 and out.stdout.strip() \
        else ""


def check_device(smoke: bool, cache) -> dict[str, Any]:
    """GL renderer, Mitsuba variant and the GPU's name; :class:`Refused` where GL or
    Mitsuba do not run on an NVIDIA GPU (unless ``smoke``)."""
    import pom_gl
    from study.core.variant import active_variant

    renderer = pom_gl.gl_renderer()
    variant = active_variant(cache)
    gpu = device_name()
    if not smoke:
        if not pom_gl.timer_queries_meaningful():  # pom_gl's list of software rasterizers
            raise Refused(f"GL_RENDERER is {renderer!r}, a software rasterizer: EGL did not "
                          "pick the NVIDIA driver (is libEGL_nvidia installed and "
                          "/usr/share/glvnd/egl_vendor.d/10_nvidia.json present?); "
                          "--smoke runs on it anyway")
        if variant.name != "cuda_ad_rgb":
            raise Refused(f"Mitsuba variant is {variant.name} ({variant.reason}), not "
                          "cuda_ad_rgb: no CUDA device answered the probe; --smoke runs "
                          "on it anyway")
    return {"gl_renderer": renderer, "timer_queries_meaningful": pom_gl.timer_queries_meaningful(),
            "mitsuba_variant": variant.name, "variant_reason": variant.reason,
            "gpu": gpu or None, "host": platform.node(), "smoke": smoke}


def settings(scene: str, resolution: int, size: int, elevations: list[float]):
    """The quick preset's ``scene`` at a ``resolution`` map, one view per elevation at
    ``size`` px, its hard light (:func:`study.experiments.bench.ratio_settings`)."""
    from study.core.scene import load_preset
    from study.experiments import bench

    return bench.ratio_settings(load_preset("quick"), [scene], size, elevations, resolution)


def frame_rows(setting, resolution: int, cache, repeats: int) -> list[dict[str, Any]]:
    """Every built-in method at its defaults and each searching one at :data:`STEPS`: the
    median GL timer-query ms (None where timer queries mean nothing) and wall ms of
    ``repeats`` frames after a warm-up, and the mean view fetches per covered pixel."""
    import pom_gl
    from study.experiments import bench, sweep

    rows = []
    for method in pom_gl.list_methods():
        for job in sweep.jobs_for(method, STEPS, True, setting.shadows):
            bufs, stats = bench.time_render(setting, job.method, job.params_dict(), cache,
                                            repeats)
            cov = bufs["coverage"]
            rows.append({"map": resolution, "size": setting.view.width,
                         "elevation": setting.view.elevation, "method": method,
                         "steps": job.table_steps, "label": job.label,
                         "frame_gpu_ms": stats["gpu_ms"], "frame_wall_ms": stats["wall_ms"],
                         "fetches_view_mean": float(bufs["fetches_view"][cov].mean())
                         if cov.any() else None})
    return rows


def truth_row(setting, resolution: int, cache) -> dict[str, Any]:
    """The truth of ``setting`` computed now (a fresh cache): its seconds per view without
    the mesh (shared by a map's views), the mesh's, and the exact stage's part."""
    from study.core import drive

    t0 = time.perf_counter()
    truth = drive.truth_of(setting, cache)
    wall = time.perf_counter() - t0
    t = truth.meta.get("timing_s", {})
    mesh = float(t.get("mesh", 0.0))
    return {"map": resolution, "size": setting.view.width,
            "elevation": setting.view.elevation,
            "truth_s_per_view": float(t.get("total", wall)) - mesh, "mesh_s": mesh,
            "exact_s": float(t.get("exact", 0.0)), "geometry_s": t.get("geometry"),
            "radiance_s": t.get("radiance"), "wall_s": wall,
            "mitsuba_variant": truth.meta.get("mitsuba_variant")}


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Everything: the device check, the frames, the truths; the summary written to
    ``<out>/gpu_bench.json``."""
    import pandas as pd

    from study.core.cache import Cache, atomic_path, write_text_atomic

    out = Path(args.out)
    cache = Cache(args.cache_dir or out / "cache")
    device = check_device(args.smoke, cache)
    print(f"GL renderer: {device['gl_renderer']}; Mitsuba variant: {device['mitsuba_variant']}"
          f"; GPU: {device['gpu'] or 'none'}" + ("; SMOKE TEST, not GPU numbers"
                                                 if args.smoke else ""), flush=True)
    frames, truths = [], []
    for res in args.maps:
        for s in settings(args.scene, res, args.size, args.elevations):
            frames += frame_rows(s, res, cache, args.repeats)
            print(f"map {res}^2, {s.view.elevation:g} deg: {len(frames)} frames timed",
                  flush=True)
        if args.truth_size:
            for s in settings(args.scene, res, args.truth_size, args.elevations):
                truths.append(truth_row(s, res, cache))
                print(f"map {res}^2, {s.view.elevation:g} deg: truth "
                      f"{truths[-1]['truth_s_per_view']:.2f} s per view", flush=True)
    with atomic_path(out / "gpu_bench.csv") as tmp:
        pd.DataFrame(frames).to_csv(tmp, index=False)
    summary = {"command": " ".join(["python", "tools/gpu_bench.py", *sys.argv[1:]]),
               "out": str(out), **device, "scene": args.scene, "maps": list(args.maps), "size": args.size,
               "truth_size": args.truth_size, "elevations": list(args.elevations),
               "repeats": args.repeats, "frames": frames, "truths": truths}
    write_text_atomic(out / "gpu_bench.json", json.dumps(summary, indent=1, default=str))
    return summary


def print_summary(summary: dict[str, Any]) -> None:
    """Frame ms per method and map (median over the elevations), then the truth per view."""
    gpu = summary["timer_queries_meaningful"]
    key = "frame_gpu_ms" if gpu else "frame_wall_ms"
    print(f"\nframe ms ({'GL timer query' if gpu else 'wall clock: timer queries mean nothing '}"
          f"{'' if gpu else 'here'}), {summary['size']}^2 px, median over elevations "
          f"{', '.join(f'{e:g}' for e in summary['elevations'])} deg:")
    maps = summary["maps"]
    print(f"{'method':24}" + "".join(f"{f'{m}^2 map':>12}" for m in maps))
    labels = list(dict.fromkeys(r["label"] for r in summary["frames"]))
    for label in labels:
        cells = []
        for m in maps:
            v = [r[key] for r in summary["frames"] if r["label"] == label and r["map"] == m
                 and r[key] is not None]
            cells.append(f"{statistics.median(v):12.3f}" if v else f"{'-':>12}")
        print(f"{label:24}" + "".join(cells))
    for t in summary["truths"]:
        print(f"truth, {t['map']}^2 map, {t['size']}^2 px, {t['elevation']:g} deg: "
              f"{t['truth_s_per_view']:.3f} s per view (exact stage {t['exact_s']:.3f} s; "
              f"mesh {t['mesh_s']:.2f} s, once per map; {t['mitsuba_variant']})")
    out = Path(summary["out"])
    print(f"wrote {out / 'gpu_bench.json'} and {out / 'gpu_bench.csv'}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python tools/gpu_bench.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/gpu", help="where gpu_bench.json/.csv go")
    ap.add_argument("--cache-dir", default=None, help="cache (default: <out>/cache, fresh)")
    ap.add_argument("--maps", type=int, nargs="+", default=[1024, 4096],
                    help="height map resolutions (default 1024 4096)")
    ap.add_argument("--size", type=int, default=1024, help="GL frame width = height, px")
    ap.add_argument("--truth-size", type=int, default=256,
                    help="truth film width = height, px (0: no truth)")
    ap.add_argument("--elevations", type=float, nargs="+", default=[45.0, 15.0])
    ap.add_argument("--scene", default="bricks", help="a scene of the quick preset")
    ap.add_argument("--repeats", type=int, default=5, help="timed frames per render (median)")
    ap.add_argument("--smoke", action="store_true",
                    help="run without a GPU (llvmpipe, llvm_ad_rgb) on 32^2 and 64^2 maps at "
                         "48 px: tests the script; its numbers are marked smoke")
    args = ap.parse_args(argv)
    if args.smoke:
        args.maps = [m for m in args.maps if m <= 64] or [32, 64]
        args.size, args.truth_size = min(args.size, 48), min(args.truth_size, 48)
        args.elevations, args.repeats = args.elevations[:1], min(args.repeats, 2)
    try:
        summary = run(args)
    except Refused as exc:
        print(f"tools/gpu_bench.py: {exc}", file=sys.stderr)
        return 2
    print_summary(summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
