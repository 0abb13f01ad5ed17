"""Frame time of every method at a few step counts, as a ratio to flat texturing.

    python -m pom_gl.bench [--size 512] [--steps 8 32 128] [--repeats 5] [--shadows hard]

One fixed scene: a 256^2 procedural depth map (bumps and ridges, seeded), depth_scale 0.08,
camera 35 deg above the patch at azimuth 30, 1.6 patch sizes away, fov 40 (the patch fills
most of the film). Each configuration is rendered once to compile and warm up, then
``--repeats`` times; the median wall time (render + ctx.finish(), pom_gl's ``wall_ms``) is
reported with the mean view/light fetches per covered pixel. A method's main parameter
(``method_info().main_param``, for POM ``steps``, fixed) takes each step count; methods
without one are timed once. GL timer-query times are printed too; on llvmpipe they mean
nothing (about 1 ms for 16 or 1024 steps, measured), which the output says.

pom_gl does not import study, so the look-at and perspective matrices are built here (the
same OpenGL conventions as study.core.camera).
"""

from __future__ import annotations

import argparse
import math
import statistics

import numpy as np

from pom_gl.context import gl_renderer, timer_queries_meaningful
from pom_gl.methods import list_methods, method_info, step_params
from pom_gl.renderer import Renderer

ORDER = ["flat", "bump", "normal_map", "parallax", "offset_limiting", "steep", "pom",
         "relief", "secant", "contact", "relaxed_cone", "quadtree"]


def bench_depth(size: int = 256, seed: int = 0) -> np.ndarray:
    """(size, size) float32 depth in [0, 1]: random Gaussian bumps plus a ridge pattern."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] / size
    h = 0.25 * (np.sin(2 * math.pi * 3 * x) * np.sin(2 * math.pi * 2 * y) + 1)
    for cx, cy, r, a in zip(rng.random(40), rng.random(40), 0.02 + 0.06 * rng.random(40),
                            rng.random(40), strict=True):
        h += a * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * r * r))
    h = (h - h.min()) / (h.max() - h.min())
    return (1.0 - h).astype(np.float32)  # heights to depths


def orbit_matrices(elevation: float, azimuth: float, distance: float, fov_y: float,
                   width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(view, proj, eye) for a camera on an orbit around the patch center."""
    el, az = math.radians(elevation), math.radians(azimuth)
    eye = distance * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                               math.sin(el)])
    fwd = -eye / np.linalg.norm(eye)
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    right = np.cross(fwd, up)
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    view = np.eye(4)
    view[0, :3], view[1, :3], view[2, :3] = right, up, -fwd
    view[:3, 3] = -view[:3, :3] @ eye
    near, far = max(distance - 1.2, 0.05), distance + 1.2
    f = 1.0 / math.tan(math.radians(fov_y) / 2)
    proj = np.zeros((4, 4))
    proj[0, 0], proj[1, 1] = f * height / width, f
    proj[2, 2], proj[2, 3], proj[3, 2] = (far + near) / (near - far), 2 * far * near / (near - far), -1
    return view, proj, eye


def run(size: int = 512, steps: tuple[int, ...] = (8, 32, 128), repeats: int = 5,
        shadows: str | None = None) -> list[dict]:
    r = Renderer()
    hf = r.heightfield(bench_depth())
    view, proj, eye = orbit_matrices(35.0, 30.0, 1.6, 40.0, size, size)
    light = {}
    if shadows:
        el, az = math.radians(40.0), math.radians(150.0)
        light = dict(light_dir=(math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                                math.sin(el)), irradiance=3.0, shadows=shadows,
                     light_angular_radius=2.0 if shadows == "soft" else 0.0)
    rows = []
    methods = [m for m in ORDER if m in list_methods()]
    methods += [m for m in list_methods() if m not in methods]
    for m in methods:
        info = method_info(m)
        configs = [(None, {})] if info.main_param is None else [
            (n, step_params(info, n, shadow_steps=bool(shadows))) for n in steps]
        for n, params in configs:
            def once(m=m, params=params):
                return r.render(hf, view, proj, eye, size, size, depth_scale=0.08,
                                method=m, params=params, **light)

            buf, _ = once()  # compile + warm up
            walls, gpus = [], []
            for _ in range(repeats):
                buf, st = once()
                walls.append(st["wall_ms"])
                gpus.append(st["gpu_ms"])
            cov = buf["coverage"]
            rows.append({
                "method": m, "steps": n, "wall_ms": statistics.median(walls),
                "gpu_ms": statistics.median(gpus),
                "fetches_view": float(buf["fetches_view"][cov].mean()),
                "fetches_light": float(buf["fetches_light"][cov].mean()),
                "covered": float(cov.mean()),
            })
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m pom_gl.bench", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", type=int, default=512, help="film width = height (default 512)")
    ap.add_argument("--steps", type=int, nargs="+", default=[8, 32, 128],
                    help="step counts for each method's main parameter (default 8 32 128)")
    ap.add_argument("--repeats", type=int, default=5, help="timed frames per config (default 5)")
    ap.add_argument("--shadows", choices=["hard", "soft"], default=None,
                    help="also march shadows, shadow_steps = steps (default: no light)")
    args = ap.parse_args(argv)
    rows = run(args.size, tuple(args.steps), args.repeats, args.shadows)
    base = next(r["wall_ms"] for r in rows if r["method"] == "flat")
    print(f"GL renderer: {gl_renderer()}")
    print(f"film {args.size}x{args.size}, median of {args.repeats} frames, "
          f"shadows: {args.shadows or 'none'}; flat texturing = {base:.2f} ms")
    if not timer_queries_meaningful():
        print("gpu_ms: GL timer query, meaningless on this software renderer")
    print(f"{'method':16s} {'steps':>5s} {'wall_ms':>9s} {'x flat':>7s} {'gpu_ms':>8s} "
          f"{'fetch_v':>8s} {'fetch_l':>8s}")
    for r in rows:
        steps = "-" if r["steps"] is None else str(r["steps"])
        print(f"{r['method']:16s} {steps:>5s} {r['wall_ms']:9.2f} {r['wall_ms'] / base:7.2f} "
              f"{r['gpu_ms']:8.2f} {r['fetches_view']:8.2f} {r['fetches_light']:8.2f}")
    # the ratio table the issue asks for: one row per method, one column per step count
    print()
    print("frame time / flat texturing")
    print(f"{'method':16s} " + " ".join(f"{n:>7d}" for n in args.steps))
    for m in dict.fromkeys(r["method"] for r in rows):
        mine = [r for r in rows if r["method"] == m]
        if mine[0]["steps"] is None:
            cells = [f"{mine[0]['wall_ms'] / base:7.2f}"] * len(args.steps)
        else:
            cells = [f"{r['wall_ms'] / base:7.2f}" for r in mine]
        print(f"{m:16s} " + " ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
