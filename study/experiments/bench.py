"""``pom-study bench``: run time against error, per method and step count.

For every setting (scene x view x light) of a preset's scenes, rendered at ``--size``
pixels, and every method at every step count (as the sweep plans them, shadow steps =
steps), the bench measures

* fetches per pixel (view ray, light ray, both: deterministic),
* frame time: the median over ``--repeats`` frames of pom_gl's ``wall_ms`` (wall clock
  around the draw and ``ctx.finish()``), after one warm-up frame; ``gpu_ms`` (GL timer
  query) only where it means something (not on llvmpipe),
* error against the truth of the same view (``study.core.metrics``: silhouette, UV, shadow,
  depth; no image metrics, which cost more than the render),

and writes ``<out>/bench.csv`` (one row per render), ``bench.json`` (summary) and the
figures ``bench_error_vs_time.png`` / ``bench_error_vs_fetches.png`` (one curve per method).
It also measures GL renders per second at ``--rate-size`` (512) per method, the truth's
seconds per view (from the truth's own timing record), and, unless ``--no-study-timing``,
the whole study's time by stage: ``pom-study run`` of ``--study-preset`` in a subprocess with
a fresh cache and results folder (cold), then again (warm), read from its ``run.json``.

The **fetch ratio** is the bench's answer to "how much cheaper is an accelerated method at
the same accuracy": per elevation, each method's cheapest configuration whose p95 UV error is
at most ``--threshold`` texels in every setting at that elevation, its mean view fetches
divided by POM's (same rule). It is a measurement, never asserted in a timed test.
"""

from __future__ import annotations

import json
import math
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from study.core import drive
from study.core.cache import REPO_ROOT, Cache, atomic_path, write_text_atomic
from study.core.heightfield import TEXTURES

CSV_COLUMNS = (
    "scene", "view", "elevation", "azimuth", "light", "method", "steps", "params", "size",
    "resolution", "mesh_refine", "repeats", "fetches_view_mean", "fetches_light_mean", "fetches_mean", "fetches_p95",
    "fetches_max", "wall_ms", "wall_ms_min", "gpu_ms", "wall_ratio_flat", "covered_px",
    "sil_1miou", "uv_err_mean", "uv_err_p95", "uv_err_p99", "uv_err_max", "uv_frac_gt1",
    "shadow_mad", "depth_err_mean", "loop_budget_px", "gl_renderer", "git_commit",
)
FAST_METHODS = ("quadtree", "relaxed_cone")
BASELINE = "pom"
GOAL_RATIO = 0.25       # issue 6: at most a quarter of POM's fetches ...
GOAL_ELEVATION = 30.0   # ... at this elevation and below
RATIO_ELEVATIONS = (30.0, 15.0, 5.0)
RATIO_RESOLUTIONS = (128, 512, 1024)
WARM_GOAL_S = 2.0     # issue 19: the quick preset rerun with nothing changed ...
FULL_GOAL_S = 600.0   # ... and the full preset from a fresh cache, on 2 cores
STAGES = ("heightfield", "mesh", "truth", "gl", "metrics", "images", "floor", "report")


# -- the settings and the renders ---------------------------------------------------------


def bench_settings(preset, scenes: list[str] | None, size: int,
                   elevations: list[float] | None = None) -> list[drive.Setting]:
    """The preset's settings with every view rendered at ``size`` x ``size`` pixels;
    ``elevations`` replaces the views' elevations (one view per elevation and azimuth)."""
    from study.experiments.sweep import select_scenes

    chosen = select_scenes(preset, scenes)
    out = []
    for scene in chosen:
        views = scene.views
        if elevations:
            azimuths = sorted({v.azimuth for v in views})
            views = tuple(replace(views[0], name=f"el{el:g}_az{az:g}", elevation=float(el),
                                  azimuth=az) for el in elevations for az in azimuths)
        views = tuple(replace(v, width=size, height=size) for v in views)
        out.extend(drive.settings_of(replace(scene, views=views), preset.truth_spp,
                                     preset.shadow_rays, preset.mesh_refine))
    return out


def ratio_settings(preset, scenes: list[str] | None, size: int, elevations: list[float],
                   resolution: int) -> list[drive.Setting]:
    """The fetch-ratio sweep's settings: the preset's scenes with generated heightfields at
    ``resolution`` texels (maps from files keep theirs), one view per elevation and azimuth
    and one light per view (UV error and view fetches do not depend on the light). Above
    the preset's own resolution the truth mesh has one vertex per texel center
    (``mesh_refine`` 1: its deviation from the bilinear surface is measured as the floor)."""
    own = preset.heightfield_resolution or resolution
    refine = preset.mesh_refine if resolution <= own else 1
    p = replace(preset, heightfield_resolution=resolution, mesh_refine=refine)
    out, seen = [], set()
    for s in bench_settings(p, scenes, size, elevations):
        if (s.scene.name, s.view.name) not in seen:
            seen.add((s.scene.name, s.view.name))
            out.append(s)
    return out


def _median(values: list[float]) -> float:
    return float(statistics.median(values))


def time_render(setting: drive.Setting, method: str, params: dict[str, Any], cache: Cache,
                repeats: int) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """One warm-up frame, then ``repeats`` timed frames; (buffers, stats) of the last, with
    ``wall_ms`` / ``gpu_ms`` replaced by their medians and ``wall_ms_min`` added."""
    drive.render_pom(setting, method, params, cache)  # compile, upload, warm caches
    walls, gpus = [], []
    bufs, stats = {}, {}
    for _ in range(max(1, repeats)):
        bufs, stats = drive.render_pom(setting, method, params, cache)
        walls.append(stats["wall_ms"])
        gpus.append(stats["gpu_ms"])
    stats = {**stats, "wall_ms": _median(walls), "wall_ms_min": float(min(walls)),
             "gpu_ms": _median(gpus) if stats.get("gpu_ms_meaningful") else None}
    return bufs, stats


def bench_rows(settings: list[drive.Setting], methods: list[str], steps: tuple[int, ...],
               cache: Cache, repeats: int, progress: bool = True) -> list[dict[str, Any]]:
    """One row per (setting, method, step count): cost, frame time and error."""
    from tqdm import tqdm

    from study.experiments import sweep

    commit = sweep.git_commit()
    plan = [(s, j) for s in settings
            for m in methods for j in sweep.jobs_for(m, steps, True, s.shadows)]
    rows = []
    bar = tqdm(total=len(plan), disable=not progress, unit="render", file=sys.stderr,
               dynamic_ncols=True)
    truths: dict[str, Any] = {}
    for setting, job in plan:
        bar.set_description(f"{setting.label()} {job.label}")
        label = setting.label()
        if label not in truths:
            truths[label] = drive.truth_of(setting, cache)
        truth = truths[label]
        bufs, stats = time_render(setting, job.method, job.params_dict(), cache, repeats)
        light = setting.light
        m = drive.score(setting, truth, bufs, cache, image=False)
        cov = bufs["coverage"]
        fv = bufs["fetches_view"][cov].astype(np.float64)
        fl = bufs["fetches_light"][cov].astype(np.float64)
        rows.append({
            "scene": setting.scene.name, "view": setting.view.name,
            "elevation": setting.view.elevation, "azimuth": setting.view.azimuth,
            "light": light.name if light else None,
            "method": job.method, "steps": job.table_steps,
            "params": json.dumps(stats.get("params", job.params_dict()), sort_keys=True),
            "size": setting.view.width,
            "resolution": int(drive.depth_map(setting.scene, cache).shape[1]),
            "mesh_refine": setting.mesh_refine, "repeats": repeats,
            "fetches_view_mean": float(fv.mean()) if fv.size else None,
            "fetches_light_mean": float(fl.mean()) if fl.size else None,
            "fetches_mean": m["fetches_mean"], "fetches_p95": m["fetches_p95"],
            "fetches_max": m["fetches_max"],
            "wall_ms": stats["wall_ms"], "wall_ms_min": stats["wall_ms_min"],
            "gpu_ms": stats["gpu_ms"], "wall_ratio_flat": None,
            "covered_px": int(cov.sum()),
            **{k: m[k] for k in ("sil_1miou", "uv_err_mean", "uv_err_p95", "uv_err_p99",
                                 "uv_err_max", "uv_frac_gt1", "shadow_mad", "depth_err_mean")},
            "loop_budget_px": stats.get("loop_budget_px"),
            "gl_renderer": stats.get("gl_renderer"), "git_commit": commit,
        })
        bar.update()
    bar.close()
    # frame time as a ratio to flat texturing of the same setting (where flat was timed)
    flat = {(r["scene"], r["view"], r["light"]): r["wall_ms"] for r in rows
            if r["method"] == "flat"}
    for r in rows:
        base = flat.get((r["scene"], r["view"], r["light"]))
        r["wall_ratio_flat"] = r["wall_ms"] / base if base else None
    return rows


def to_frame(rows: list[dict[str, Any]]):
    import pandas as pd

    df = pd.DataFrame(rows, columns=list(CSV_COLUMNS))
    df["steps"] = df["steps"].astype("Int64")
    return df


def load_table(bench_dir: Path, name: str = "bench.csv"):
    """``bench.csv`` (or ``ratio.csv``) of a bench folder as a DataFrame, or None."""
    import pandas as pd

    path = Path(bench_dir) / name
    if not path.exists():
        return None
    df = pd.read_csv(path)
    df["steps"] = df["steps"].astype("Int64")
    return df


# -- summaries ----------------------------------------------------------------------------


def configs(df) -> list[tuple[str, Any]]:
    """(method, steps) pairs in the table; steps is None for a method's own default."""
    keys = zip(df["method"], df["steps"].astype("Float64").fillna(-1), strict=True)
    return [(m, None if s == -1 else int(s)) for m, s in sorted(set(keys))]


def rows_of(df, method: str, steps):
    sel = df["method"] == method
    sel &= df["steps"].isna() if steps is None else (df["steps"] == steps)
    return df[sel.fillna(False)]


def cheapest_passing(df, method: str, threshold: float, metric: str = "uv_err_p95"
                     ) -> dict[str, Any] | None:
    """The configuration of ``method`` with the fewest mean view fetches whose ``metric``
    (default the p95 UV error) is <= ``threshold`` texels in every setting of ``df`` (all of
    them rendered); None if none passes."""
    best = None
    for m, steps in configs(df):
        if m != method:
            continue
        rows = rows_of(df, m, steps)
        if rows[metric].isna().any() or not len(rows):
            continue
        if float(rows[metric].max()) > threshold:
            continue
        cost = float(rows["fetches_view_mean"].mean())
        if best is None or cost < best["fetches_view_mean"]:
            best = {"method": m, "steps": steps, "fetches_view_mean": cost,
                    "fetches_mean": float(rows["fetches_mean"].mean()),
                    "wall_ms": float(rows["wall_ms"].mean()),
                    "uv_err_p95_worst": float(rows["uv_err_p95"].max())}
    return best


def _largest_config(df, method: str) -> dict[str, Any] | None:
    """The configuration of ``method`` with the most mean view fetches in ``df``."""
    best = None
    for m, steps in configs(df):
        if m == method:
            cost = float(rows_of(df, m, steps)["fetches_view_mean"].mean())
            if best is None or cost > best["fetches_view_mean"]:
                best = {"steps": steps, "fetches_view_mean": cost}
    return best


def _by_map_and_elevation(df, *more: str):
    """``df`` grouped by (map resolution, elevation, *more): coarsest map first and, within it,
    from straight down to grazing; resolution 0 where the table has none."""
    res = (df["resolution"].fillna(0).astype(int) if "resolution" in df
           else df["elevation"] * 0).rename("res")
    groups = df.groupby([res, "elevation", *more])
    return sorted(groups, key=lambda g: (g[0][0], -g[0][1], *g[0][2:]))


def fetch_ratios(df, threshold: float = 0.5, methods=FAST_METHODS,
                 baseline: str = BASELINE, metric: str = "uv_err_p95") -> list[dict[str, Any]]:
    """Per heightfield resolution, elevation and method: the cheapest passing configuration
    of the method and of the baseline (POM) and the ratio of their mean view fetches (see
    the module doc). Where POM passes in no configuration but the method does, POM would
    need more than its largest configuration's fetches, so ``fetch_ratio_bound`` (the
    method's fetches over those) bounds the ratio from above; ``goal_met`` then uses it.
    ``metric``: the error judged (default the p95 UV error)."""
    out = []
    for (r, el), sub in _by_map_and_elevation(df):
        base = cheapest_passing(sub, baseline, threshold, metric)
        largest = _largest_config(sub, baseline)
        for m in methods:
            if m not in set(sub["method"]):
                continue
            mine = cheapest_passing(sub, m, threshold, metric)
            ratio = (mine["fetches_view_mean"] / base["fetches_view_mean"]
                     if mine and base and base["fetches_view_mean"] > 0 else None)
            bound = (mine["fetches_view_mean"] / largest["fetches_view_mean"]
                     if mine and not base and largest and largest["fetches_view_mean"] > 0
                     else None)
            judged = ratio if ratio is not None else bound
            out.append({
                "resolution": int(r) or None, "elevation": float(el), "method": m,
                "threshold": threshold, "metric": metric,
                "steps": mine["steps"] if mine else None,
                "fetches_view_mean": mine["fetches_view_mean"] if mine else None,
                "pom_steps": base["steps"] if base else None,
                "pom_fetches_view_mean": base["fetches_view_mean"] if base else None,
                "pom_passes": base is not None,
                "fetch_ratio": ratio, "fetch_ratio_bound": bound,
                "wall_ratio": (mine["wall_ms"] / base["wall_ms"] if mine and base else None),
                "goal_met": (None if el > GOAL_ELEVATION or mine is None or judged is None
                             else bool(judged <= GOAL_RATIO)),
            })
    return out


def scene_costs(df, threshold: float = 0.5, methods=(BASELINE, *FAST_METHODS)
                ) -> list[dict[str, Any]]:
    """Per heightfield resolution, elevation, method and scene: the cheapest configuration
    passing ``threshold`` on that scene alone and its mean view fetches (None where none
    passes): which scene sets a method's cost in :func:`fetch_ratios`."""
    out = []
    for (r, el, scene), sub in _by_map_and_elevation(df, "scene"):
        for m in methods:
            if m not in set(sub["method"]):
                continue
            best = cheapest_passing(sub, m, threshold)
            out.append({"resolution": int(r) or None, "elevation": float(el), "scene": scene,
                        "method": m, "steps": best["steps"] if best else None,
                        "fetches_view_mean": best["fetches_view_mean"] if best else None,
                        "passes": best is not None})
    return out


def frame_time_ratios(df) -> list[dict[str, Any]]:
    """Per (method, steps): the median over settings of frame time / flat texturing's."""
    out = []
    for m, steps in configs(df):
        rows = rows_of(df, m, steps)
        r = rows["wall_ratio_flat"].dropna()
        out.append({"method": m, "steps": steps,
                    "wall_ms_median": float(rows["wall_ms"].median()),
                    "wall_ratio_flat_median": float(r.median()) if len(r) else None,
                    "fetches_view_mean": float(rows["fetches_view_mean"].mean()),
                    "uv_err_p95_mean": float(rows["uv_err_p95"].mean())})
    return out


def render_rates(setting: drive.Setting, methods: list[str], cache: Cache, size: int,
                 repeats: int) -> list[dict[str, Any]]:
    """GL renders per second at ``size`` x ``size`` per method (its default parameters):
    1000 / median frame time (render + finish), on one setting."""
    s = replace(setting, view=replace(setting.view, width=size, height=size))
    out = []
    for m in methods:
        _, stats = time_render(s, m, {}, cache, repeats)
        out.append({"method": m, "size": size, "setting": s.label(),
                    "params": json.dumps(stats.get("params", {}), sort_keys=True),
                    "wall_ms": stats["wall_ms"], "renders_per_s": 1000.0 / stats["wall_ms"],
                    "gpu_ms": stats["gpu_ms"], "gl_renderer": stats.get("gl_renderer")})
    return out


SHADOW_ELEVATIONS = (60.0, 30.0, 10.0)
SHADOW_MARCH = {"exact_shadow": 0, "shadow_steps": 256}  # quadtree's old hard shadow
SHADOW_GOAL_RATIO = 0.25


def shadow_fetch_rows(preset, scenes: list[str] | None, elevations: list[float],
                      cache: Cache) -> list[dict[str, Any]]:
    """The exact hard shadow (``shadow_exact.glsl``, quadtree's default) against a 256-step
    shadow march from the same visible points (quadtree with ``exact_shadow = 0``): per
    light elevation (each hard-light scene's sun moved there, its azimuth kept), over the
    preset's patch scenes and views, mean light fetches per covered pixel of each, their
    ratio, each one's ``shadow_disagree`` with the truth and the measured shadow floor
    (means over the views)."""
    from study.experiments.sweep import select_scenes

    chosen = [s for s in select_scenes(preset, scenes)
              if s.exercises.shadows and any(lt.angular_radius == 0 for lt in s.lights)]
    rows = []
    for el in elevations:
        acc: dict[str, list[float]] = {k: [] for k in (
            "exact_fetches", "march_fetches", "exact_disagree", "march_disagree", "floor")}
        for scene in chosen:
            sun = next(lt for lt in scene.lights if lt.angular_radius == 0)
            light = replace(sun, name=f"el{el:g}", elevation=float(el))
            for view in scene.views:
                setting = drive.Setting(scene, view, light, preset.truth_spp,
                                        preset.shadow_rays, preset.mesh_refine)
                truth = drive.truth_of(setting, cache)
                floor = drive.reference_floor(setting, cache, truth)
                acc["floor"].append(_nan(floor and floor.get("shadow_floor_disagree")))
                for kind, params in (("exact", {}), ("march", SHADOW_MARCH)):
                    bufs, _ = drive.render_pom(setting, "quadtree", params, cache)
                    cov = bufs["coverage"]
                    acc[f"{kind}_fetches"].append(
                        float(bufs["fetches_light"][cov].mean()) if cov.any() else 0.0)
                    row = drive.score(setting, truth, bufs, cache, image=False)
                    acc[f"{kind}_disagree"].append(_nan(row["shadow_disagree"]))
        if not acc["exact_fetches"]:
            continue
        mean = {k: float(np.nanmean(v)) if np.isfinite(v).any() else None
                for k, v in acc.items()}
        rows.append({"light_elevation": float(el), "views": len(acc["exact_fetches"]),
                     "exact_fetches_light_mean": mean["exact_fetches"],
                     "march256_fetches_light_mean": mean["march_fetches"],
                     "fetch_ratio": mean["exact_fetches"] / mean["march_fetches"]
                     if mean["march_fetches"] else None,
                     "exact_shadow_disagree": mean["exact_disagree"],
                     "march256_shadow_disagree": mean["march_disagree"],
                     "shadow_floor_disagree": mean["floor"]})
    return rows


def _nan(v: Any) -> float:
    return float("nan") if v is None else float(v)


def truth_times(settings: list[drive.Setting], cache: Cache) -> list[dict[str, Any]]:
    """The truth's seconds per view, from the timing each truth recorded when it was
    computed (``meta.timing_s``): per view (scene build + trace + shaded image), the part
    of it that made the visible points exact on the bilinear surface (``exact_s``, 0 for a
    truth without that step) and the mesh it shares with the scene's other views."""
    out = []
    for s in settings:
        t = drive.truth_of(s, cache).meta.get("timing_s", {})
        total = float(t.get("total", float("nan")))
        mesh = float(t.get("mesh", 0.0))
        out.append({"setting": s.label(), "size": s.view.width,
                    "truth_s_per_view": total - mesh, "mesh_s": mesh,
                    "geometry_s": t.get("geometry"), "radiance_s": t.get("radiance"),
                    "exact_s": float(t.get("exact", 0.0))})
    return out


# the tables a benchmark writes (and a report keeps its own copy of)
BENCH_TABLES = ("bench.csv", "ratio.csv", "photo_ratio.csv", "shadow_fetches.csv",
                "bench.json")
WARM_RUNS = 5  # warm reruns timed in each state; their median is the warm line


def study_timing(preset: str, keep: Path | None = None, bench_dir: Path | None = None
                 ) -> list[dict[str, Any]]:
    """``pom-study run --preset PRESET`` in a subprocess with a fresh cache and results
    folder: cold once, then warm (nothing changed) :data:`WARM_RUNS` times without a
    ``<results>/bench/``, and, where ``bench_dir`` holds a benchmark's tables, as many times
    again with them copied there (the report then remakes its performance section from
    them). Each entry: run (``cold``, ``warm``, ``warm with bench``), seconds_total and
    seconds_by_stage (the run's own ``run.json``; a warm entry: of its median run),
    renders_done, rows_from_cache, wall_s (the subprocess, imports included; a warm entry:
    the median) and, for a warm entry, walls_s (every run's)."""
    tmp = Path(tempfile.mkdtemp(prefix="pom-bench-", dir=keep))
    cmd = [sys.executable, "-m", "study.cli", "run", "--preset", preset,
           "--cache-dir", str(tmp / "cache"), "--results", str(tmp / "results"),
           "--report-dir", str(tmp / "report")]

    def timed() -> dict[str, Any]:
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO_ROOT)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n"
                               f"{proc.stderr[-3000:]}")
        name = json.loads(next((tmp / "results").glob("*/run.json")).read_text())
        return {"command": " ".join(["pom-study", *cmd[3:]]),
                "seconds_total": name.get("seconds_total"),
                "seconds_by_stage": name.get("seconds_by_stage", {}),
                "renders_done": name.get("renders_done"),
                "rows_from_cache": name.get("rows_from_cache"),
                "truths_computed": name.get("truths_computed"),
                "wall_s": round(wall, 3)}

    def warm(run: str) -> dict[str, Any]:
        runs = sorted((timed() for _ in range(WARM_RUNS)), key=lambda r: r["wall_s"])
        return {"run": run, **runs[len(runs) // 2], "walls_s": [r["wall_s"] for r in runs]}

    out = [{"run": "cold", **timed()}, warm("warm")]
    tables = [Path(bench_dir) / n for n in BENCH_TABLES] if bench_dir else []
    if tables and tables[0].is_file():
        (tmp / "results" / "bench").mkdir(parents=True, exist_ok=True)
        for t in tables:
            if t.is_file():
                shutil.copyfile(t, tmp / "results" / "bench" / t.name)
        out.append(warm("warm with bench"))
    return out


def full_preset_time(preset: str = "full", per_scene: int = 2, run: bool = False,
                     keep: Path | None = None) -> dict[str, Any]:
    """How long ``pom-study run --preset PRESET`` takes from a fresh cache, in seconds, for
    the preset as its file is now (``renders``: its plan's, ``preset_path``: the file).

    ``run``: the very command once, in a subprocess, report included (into a temporary
    folder), its ``seconds_total``. Else an estimate from a sample, in this process on a
    fresh cache: ``per_scene`` settings of each scene are run
    (:func:`study.experiments.sweep.run_group`, no error strips, as a run without
    ``--images``), its first (which also
    builds the scene's mesh) and others spread evenly over the rest (views from overhead to
    grazing), so the estimate is ``t_first + (n - 1) * mean(t_others)`` per scene (n: its
    settings), plus the planning. The report's time is not in the estimate.
    :func:`full_preset_line` says which of the two it is, against :data:`FULL_GOAL_S`."""
    from study.core.scene import load_preset
    from study.experiments import sweep

    tmp = Path(tempfile.mkdtemp(prefix="pom-full-", dir=keep))
    loaded = load_preset(preset)
    if run:
        return _full_preset_run(preset, str(loaded.path), tmp)
    t0 = time.perf_counter()
    plan = sweep.build_plan(loaded)
    plan_s = time.perf_counter() - t0
    cache = Cache(tmp / "cache")
    by_scene: dict[str, list[tuple[Any, list]]] = {}
    for setting, jobs in plan.groups:
        by_scene.setdefault(setting.scene.name, []).append((setting, jobs))
    scenes, total, sampled = [], plan_s, 0
    stages: dict[str, float] = {}
    for name, groups in by_scene.items():
        times, staged = [], []
        k = min(max(1, per_scene), len(groups))
        # the first, then k - 1 spread evenly over the others
        picks = [0, *(1 + int((j + 0.5) * (len(groups) - 1) / (k - 1)) for j in range(k - 1))]
        for setting, jobs in (groups[i] for i in picks):
            t0 = time.perf_counter()
            res = sweep.run_group(setting, jobs, cache, tmp / "results", write_images=False)
            times.append(time.perf_counter() - t0)
            staged.append(res.stats.seconds)
            sampled += len(jobs)
        estimate = _scene_estimate(times, len(groups))
        total += estimate
        for stage in {s for st in staged for s in st}:
            stages[stage] = stages.get(stage, 0.0) + _scene_estimate(
                [st.get(stage, 0.0) for st in staged], len(groups))
        scenes.append({"scene": name, "settings": len(groups), "sampled": len(times),
                       "first_s": round(times[0], 3),
                       "other_s": round(statistics.mean(times[1:] or times), 3),
                       "estimate_s": round(estimate, 2)})
    return {"kind": "estimate", "preset": preset, "preset_path": str(loaded.path),
            "seconds": round(total, 1),
            "renders": plan.total, "renders_sampled": sampled, "plan_s": round(plan_s, 3),
            "per_scene": per_scene, "scenes": scenes, "score_threads": sweep.SCORE_THREADS,
            "seconds_by_stage": {s: round(stages[s], 3) for s in STAGES + ("angles",)
                                 if s in stages}}


def _full_preset_run(preset: str, preset_path: str, tmp: Path) -> dict[str, Any]:
    """:func:`full_preset_time` measured: ``pom-study run --preset PRESET`` in a subprocess,
    fresh cache, results and report under ``tmp``."""
    cmd = [sys.executable, "-m", "study.cli", "run", "--preset", preset,
           "--cache-dir", str(tmp / "cache"), "--results", str(tmp / "results"),
           "--report-dir", str(tmp / "report")]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO_ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n"
                           f"{proc.stderr[-3000:]}")
    info = json.loads(next((tmp / "results").glob("*/run.json")).read_text())
    return {"kind": "run", "preset": preset, "preset_path": preset_path,
            "seconds": info.get("seconds_total"), "renders": info.get("renders_done"),
            "command": " ".join(["pom-study", *cmd[3:]]),
            "seconds_by_stage": info.get("seconds_by_stage", {})}


def full_preset_line(full: dict[str, Any]) -> str:
    """The bench's full-preset line(s) from :func:`full_preset_time`'s record: a measured run
    or an estimate (said first, and how it was made), its seconds against
    :data:`FULL_GOAL_S`, the renders of the preset file it planned; then its seconds by
    stage."""
    seconds = full["seconds"]
    measured = full["kind"] == "run"
    if seconds is None:
        verdict = "no time recorded"
    else:
        verdict = (f"within the goal of {FULL_GOAL_S:g} s" if seconds <= FULL_GOAL_S else
                   f"over the goal of {FULL_GOAL_S:g} s by {seconds - FULL_GOAL_S:.0f} s")
    how = (f"the run `{full['command']}`, report included" if measured else
           f"from {full['renders_sampled']} of its renders: per scene its first setting "
           f"and {full['per_scene'] - 1} more spread over its views, on a fresh cache, "
           "a scene = first + (settings - 1) x mean(others); the report not included")
    minutes = "" if seconds is None else f" = {seconds / 60:.1f} min"
    line = (f"full preset, {'MEASURED' if measured else 'ESTIMATED'}: {seconds} s{minutes}, "
            f"{full['renders']} renders of {full.get('preset_path') or full['preset']} from "
            f"a fresh cache; {verdict} ({'measured by' if measured else 'estimated'} {how})")
    stages = full.get("seconds_by_stage") or {}
    if stages:
        line += ("\n  by stage" + ("" if measured else ", estimated the same way")
                 + " (thread-seconds: scoring runs on threads beside the GL thread, so they "
                 "add up to more than the wall time): "
                 + ", ".join(f"{k} {v:.1f}" for k, v in stages.items()))
    return line


def _scene_estimate(seconds: list[float], settings: int) -> float:
    """A scene's total from its sampled settings' seconds: the first (which also builds
    the scene's mesh) plus (settings - 1) x the mean of the others."""
    return seconds[0] + (settings - 1) * statistics.mean(seconds[1:] or seconds)


@dataclass(frozen=True)
class BenchRequest:
    """What ``pom-study bench`` measures (study/cli/bench.py fills every field; its help says
    what each is, and its defaults are this module's constants where the bench has one):
    the preset and its scenes, methods, steps and elevations (None: the preset's, every
    built-in method), the image ``size`` and ``repeats``, the fetch-ratio ``threshold``
    (p95 UV error, texels), the fetch-ratio and photographed-map sweeps, the cone map's
    build times, the shadow fetches, the render rate (``rate_size`` 0: skipped), the cone
    convergence table, the study's timing (``full_preset``: estimate, run or none),
    ``out``, ``figures`` (None: <out>/figures), ``quiet``, ``cache_dir`` and ``no_cache``."""

    preset: str
    scenes: tuple[str, ...] | None
    methods: tuple[str, ...] | None
    steps: tuple[int, ...] | None
    elevations: tuple[float, ...] | None
    size: int
    repeats: int
    threshold: float
    ratio_resolutions: tuple[int, ...]
    ratio_elevations: tuple[float, ...]
    photo_resolutions: tuple[int, ...]
    photo_textures: tuple[str, ...]
    photo_steps: tuple[int, ...]
    photo_size: int
    photo_repeats: int
    cone_time_resolutions: tuple[int, ...]
    shadow_elevations: tuple[float, ...]
    rate_size: int
    no_cone_convergence: bool
    no_study_timing: bool
    full_preset: str
    full_sample: int
    study_preset: str | None
    out: str
    figures: str | None
    quiet: bool
    cache_dir: str | None
    no_cache: bool


def _listed(items: tuple | None) -> list | None:
    return None if items is None else list(items)


def run_bench(request: BenchRequest, draw: Callable[[Any, list, Path], list[Path]] | None = None
              ) -> dict[str, Any]:
    """Everything ``pom-study bench`` does; returns the summary written to bench.json."""
    import pandas as pd

    import pom_gl
    from study.core.paths import check_outputs, output_dir
    from study.core.scene import load_preset
    from study.experiments.sweep import check_step_option, resolve_methods

    preset = load_preset(request.preset)
    cache = Cache(request.cache_dir, enabled=not request.no_cache)
    methods = (resolve_methods(list(request.methods), "--methods") if request.methods
               else resolve_methods(["all"]))
    steps = tuple(sorted(set(request.steps))) if request.steps else preset.steps
    if request.steps:  # past POM_MAX_STEPS: refused before the bench, as `run` does
        check_step_option(methods, steps, "--steps")
    if request.photo_resolutions:
        check_step_option(list(PHOTO_METHODS), list(request.photo_steps), "--photo-steps")
    settings = bench_settings(preset, _listed(request.scenes), request.size,
                              _listed(request.elevations))
    out = output_dir(request.out, "--out")
    figures = output_dir(request.figures if request.figures is not None else out / "figures",
                         "--figures")
    check_outputs(out, ["bench.csv", "ratio.csv", "bench.json", "shadow_fetches.csv",
                        "photo_ratio.csv"], "--out")
    t0 = time.perf_counter()
    rows = bench_rows(settings, methods, steps, cache, request.repeats,
                      progress=not request.quiet)
    bench_s = time.perf_counter() - t0
    df = to_frame(rows)
    with atomic_path(out / "bench.csv") as tmp:  # atomic_path makes the folder
        df.to_csv(tmp, index=False)
    ratio_df = None
    if request.ratio_resolutions:
        ratio_df = to_frame(ratio_rows(preset, request, methods, steps, cache))
        with atomic_path(out / "ratio.csv") as tmp:
            ratio_df.to_csv(tmp, index=False)
    both = df if ratio_df is None else pd.concat([df, ratio_df], ignore_index=True)
    ratios = fetch_ratios(both, request.threshold)
    figs = draw(df, ratios, figures) if draw is not None else []
    rates = []
    if request.rate_size > 0:  # on the setting nearest 45 deg: neither head-on nor grazing
        middle = min(settings, key=lambda s: abs(s.view.elevation - 45.0))
        rates = render_rates(middle, methods, cache, request.rate_size, request.repeats)
    shadow_fetches = _shadow_table(preset, request, cache, out)
    photo = _photo_table(preset, request, cache, out)
    summary: dict[str, Any] = {
        "command": " ".join(["pom-study", *sys.argv[1:]]) if sys.argv else "pom-study bench",
        "preset": preset.name, "size": request.size, "repeats": request.repeats,
        "methods": methods, "steps": list(steps), "settings": [s.label() for s in settings],
        "gl_renderer": pom_gl.gl_renderer(),
        "timer_queries_meaningful": pom_gl.timer_queries_meaningful(),
        "bench_seconds": round(bench_s, 2),
        "threshold": request.threshold,
        "ratio_resolutions": list(request.ratio_resolutions),
        "ratio_elevations": list(request.ratio_elevations),
        "fetch_ratios": ratios,
        "scene_costs": scene_costs(both, request.threshold),
        "frame_time_ratios": frame_time_ratios(df),
        "render_rates": rates,
        "truth_times": truth_times(settings, cache),
        "shadow_fetches": shadow_fetches,
        "study_timing": [] if request.no_study_timing else study_timing(
            request.study_preset or request.preset, bench_dir=out),
        "full_preset": (None if request.no_study_timing or request.full_preset == "none" else
                        full_preset_time(run=request.full_preset == "run",
                                         per_scene=request.full_sample)),
        "figures": [str(p) for p in figs],
        **photo,
    }
    write_text_atomic(out / "bench.json", json.dumps(summary, indent=1, default=_json_default))
    return summary


def _shadow_table(preset, request: BenchRequest, cache: Cache, out: Path) -> list[dict[str, Any]]:
    """:func:`shadow_fetch_rows` at ``--shadow-elevations`` (none: skipped), also written
    to ``<out>/shadow_fetches.csv``."""
    import pandas as pd

    if not request.shadow_elevations:
        return []
    rows = shadow_fetch_rows(preset, _listed(request.scenes), list(request.shadow_elevations),
                             cache)
    with atomic_path(out / "shadow_fetches.csv") as tmp:
        pd.DataFrame(rows).to_csv(tmp, index=False)
    return rows


def _photo_table(preset, request: BenchRequest, cache: Cache, out: Path) -> dict[str, Any]:
    """The summary's photographed-map entries: :func:`photo_ratio_rows` (also written to
    ``<out>/photo_ratio.csv``) and their ratios per criterion, and :func:`cone_map_times`
    at ``--cone-time-resolutions``; each skipped where its option lists nothing."""
    out_: dict[str, Any] = {"photo_textures": list(request.photo_textures),
                            "photo_resolutions": list(request.photo_resolutions),
                            "photo_fetch_ratios": [], "cone_map_times": []}
    if out_["photo_resolutions"] and out_["photo_textures"]:
        df = to_frame(photo_ratio_rows(preset, request, cache))
        with atomic_path(out / "photo_ratio.csv") as tmp:
            df.to_csv(tmp, index=False)
        out_["photo_fetch_ratios"] = photo_fetch_ratios(df)
    if request.cone_time_resolutions:
        out_["cone_map_times"] = cone_map_times(tuple(request.cone_time_resolutions))
    out_["cone_convergence"] = ([] if request.no_cone_convergence
                                else cone_convergence(preset, cache))
    return out_


def ratio_rows(preset, request: BenchRequest, methods: list[str], steps: tuple[int, ...], cache: Cache
               ) -> list[dict[str, Any]]:
    """The fetch-ratio sweep: POM and the accelerated methods among ``methods`` at every
    step count, at each of ``--ratio-resolutions`` and ``--ratio-elevations``
    (:func:`ratio_settings`)."""
    rows = []
    for res in sorted(set(request.ratio_resolutions)):
        chosen = [m for m in (BASELINE, *FAST_METHODS) if m in methods]
        if len(chosen) < 2 or BASELINE not in chosen:
            continue
        settings = ratio_settings(preset, _listed(request.scenes), request.size,
                                  list(request.ratio_elevations), res)
        rows += bench_rows(settings, chosen, steps, cache, request.repeats,
                           progress=not request.quiet)
    return rows


# -- photographed maps and the cone map's build time (issue 19) -----------------------------

PHOTO_TEXTURES = TEXTURES  # scikit-image's photographs: brick, gravel, grass
PHOTO_RESOLUTIONS = (512, 1024)
PHOTO_STEPS = (4, 8, 16, 32, 64, 128, 256, 512, 1024)  # POM at 5 deg crosses ~600 texels
PHOTO_METHODS = (BASELINE, *FAST_METHODS)
# (error column, threshold in texels): the accuracies at which fetches are compared; None:
# the best any configuration of any method reaches there (worst setting) + MAX_SLACK texels
# (no method's max reaches a few texels on these maps: measured, quadtree's converged max
# is 0 to 76 texels against the exact hit, on 0 to 1.1% of pixels beyond a texel)
PHOTO_CRITERIA = (("uv_err_p95", 0.5), ("uv_err_p99", 1.0), ("uv_err_max", None))
MAX_SLACK = 1.0
PHOTO_SIZE = 128  # px: the exact hit of every pixel is the sweep's slow part
CONE_TIME_RESOLUTIONS = (512, 2048)
CONE_TIME_MAPS = ("gravel", "fbm")  # a photograph, and the slowest generator measured


def photo_settings(preset, textures: tuple[str, ...], resolution: int,
                   elevations: tuple[float, ...], size: int) -> list[drive.Setting]:
    """One setting per photographed texture and elevation: the shipped ``gravel`` scene
    (its depth scale and azimuth) with the texture as depth and albedo at ``resolution``
    texels, a ``size`` px view and no light (UV error and view fetches do not depend on
    it); the truth mesh has one vertex per texel center (``mesh_refine`` 1)."""
    from study.core.scene import load_scene

    template = load_scene("gravel")
    base_view = template.views[0]
    views = tuple(replace(base_view, name=f"el{el:g}_az{base_view.azimuth:g}",
                          elevation=float(el), width=size, height=size) for el in elevations)
    out = []
    for tex in textures:
        scene = replace(template, name=f"photo_{tex}", views=views, lights=(),
                        heightfield=replace(template.heightfield, texture=tex,
                                            resolution=int(resolution)),
                        albedo=replace(template.albedo, texture=tex))
        out.extend(drive.Setting(scene, v, None, preset.truth_spp, preset.shadow_rays, 1)
                   for v in views)
    return out


def exact_hits(setting: drive.Setting, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The exact first hit of every pixel's ray with the bilinear surface of ``depth``
    (:func:`pom_gl.reference.exact_hit`, float64, exact per cell): (H, W, 2) UV and (H, W)
    bool coverage, for a patch setting."""
    from pom_gl import reference as ref

    h, w = depth.shape
    ds = setting.scene.depth_scale
    f, _ = drive.requests(setting)
    uv0, view_ts, inside = ref.entry_points(f.view, f.proj, f.eye, f.width, f.height,
                                            setting.scene.patch_size, depth.shape)
    idx = np.nonzero(inside)
    hit = ref.exact_hit(depth, uv0[idx], view_ts[idx], ds)
    uv = np.zeros(uv0.shape)
    covered = np.zeros(inside.shape, bool)
    uv[idx], covered[idx] = hit["uv"], hit["covered"]
    return uv, covered


def _errors_to_exact(bufs: dict[str, np.ndarray], exact: tuple[np.ndarray, np.ndarray],
                     shape: tuple[int, int]) -> np.ndarray:
    """UV error in texels of a render against :func:`exact_hits`, over pixels both cover."""
    h, w = shape
    uv, covered = exact
    both = bufs["coverage"] & covered
    return np.hypot((bufs["uv"][..., 0] - uv[..., 0]) * w,
                    (bufs["uv"][..., 1] - uv[..., 1]) * h)[both]


def photo_rows(settings: list[drive.Setting], steps: tuple[int, ...], cache: Cache,
               repeats: int, progress: bool = True) -> list[dict[str, Any]]:
    """:func:`bench_rows`' columns for POM and the accelerated methods, with the UV error
    measured against the exact hit of the bilinear surface (:func:`exact_hits`), not the
    truth mesh: on a photograph at one vertex per texel the mesh's own deviation from the
    bilinear surface (tens of texels at grazing silhouettes, measured) would set every p99
    and max and hide the methods' convergence. Silhouette, shadow and depth columns stay
    empty."""
    from tqdm import tqdm

    from study.experiments import sweep

    commit = sweep.git_commit()
    plan = [(s, j) for s in settings for m in PHOTO_METHODS
            for j in sweep.jobs_for(m, steps, True, False)]
    bar = tqdm(total=len(plan), disable=not progress, unit="render", file=sys.stderr,
               dynamic_ncols=True)
    exact: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    rows = []
    for setting, job in plan:
        depth = drive.depth_map(setting.scene, cache)
        if setting.label() not in exact:
            exact[setting.label()] = exact_hits(setting, depth)
        bufs, stats = time_render(setting, job.method, job.params_dict(), cache, repeats)
        err = _errors_to_exact(bufs, exact[setting.label()], depth.shape)
        cov = bufs["coverage"]
        fv = bufs["fetches_view"][cov].astype(np.float64)
        p95, p99 = (np.percentile(err, (95, 99)).tolist() if err.size else (None, None))
        rows.append({
            "scene": setting.scene.name, "view": setting.view.name,
            "elevation": setting.view.elevation, "azimuth": setting.view.azimuth,
            "light": None, "method": job.method, "steps": job.table_steps,
            "params": json.dumps(stats.get("params", job.params_dict()), sort_keys=True),
            "size": setting.view.width, "resolution": int(depth.shape[1]),
            "mesh_refine": None, "repeats": repeats,
            "fetches_view_mean": float(fv.mean()) if fv.size else None,
            "fetches_mean": float(fv.mean()) if fv.size else None,
            "fetches_p95": float(np.percentile(fv, 95)) if fv.size else None,
            "fetches_max": float(fv.max()) if fv.size else None,
            "wall_ms": stats["wall_ms"], "wall_ms_min": stats["wall_ms_min"],
            "gpu_ms": stats["gpu_ms"], "covered_px": int(cov.sum()),
            "uv_err_mean": float(err.mean()) if err.size else None,
            "uv_err_p95": p95, "uv_err_p99": p99,
            "uv_err_max": float(err.max()) if err.size else None,
            "uv_frac_gt1": float((err > 1).mean()) if err.size else None,
            "loop_budget_px": stats.get("loop_budget_px"),
            "gl_renderer": stats.get("gl_renderer"), "git_commit": commit,
        })
        bar.update()
    bar.close()
    return rows


def photo_ratio_rows(preset, request: BenchRequest, cache: Cache) -> list[dict[str, Any]]:
    """The fetch-ratio sweep on the photographed maps: POM, quadtree and relaxed_cone at
    every ``--photo-steps`` on :func:`photo_settings` at each ``--photo-resolutions``,
    ``--photo-size`` px, error against the exact hit (:func:`photo_rows`)."""
    rows = []
    for res in sorted(set(request.photo_resolutions)):
        settings = photo_settings(preset, tuple(request.photo_textures), res,
                                  tuple(request.ratio_elevations), request.photo_size)
        rows += photo_rows(settings, tuple(request.photo_steps), cache, request.photo_repeats,
                           progress=not request.quiet)
    return rows


def photo_fetch_ratios(df, criteria=PHOTO_CRITERIA) -> list[dict[str, Any]]:
    """:func:`fetch_ratios` of the photographed maps' table once per (error column,
    threshold) of ``criteria``: the ratio at equal p95, p99 and max UV error. A threshold
    of None is set per (map, elevation): the lowest worst-setting value any configuration
    of any method reaches there, plus :data:`MAX_SLACK` texels."""
    out = []
    for metric, th in criteria:
        if th is not None:
            out += fetch_ratios(df, th, metric=metric)
            continue
        for _, sub in _by_map_and_elevation(df):
            worst = sub.groupby(["method", sub["steps"].astype("Float64").fillna(-1)],
                                dropna=False)[metric].max()
            if worst.notna().any():
                out += fetch_ratios(sub, float(worst.min()) + MAX_SLACK, metric=metric)
    return out


def cone_map_times(resolutions=CONE_TIME_RESOLUTIONS, maps=CONE_TIME_MAPS
                   ) -> list[dict[str, Any]]:
    """Seconds to build the relaxed cone map (:func:`pom_gl.accel.relaxed_cone_map`, no
    cache) of each map at each resolution: a photographed texture (resampled) or a
    generator of the shipped scenes (its scene's seed and parameters)."""
    from pom_gl import accel
    from study.core.heightfield import TEXTURES, make_heightfield
    from study.core.scene import load_scene

    out = []
    for name in maps:
        for res in resolutions:
            if name in TEXTURES:
                depth = make_heightfield(texture=name, resolution=res)
            else:
                hf = load_scene(name).heightfield
                depth = make_heightfield(generator=hf.generator, resolution=res, seed=hf.seed,
                                         params=hf.params_dict(), invert=hf.invert)
            t0 = time.perf_counter()
            cone = accel.relaxed_cone_map(depth)
            out.append({"map": name, "resolution": int(res),
                        "seconds": round(time.perf_counter() - t0, 3),
                        "cone_ratio_mean": float(cone.mean())})
    return out


CONE_VARIANTS = ("policarpo", "cell_min", "any_depth", "conservative")


def _cone_variant(name: str, depth: np.ndarray) -> np.ndarray:
    """The cone maps :func:`cone_convergence` compares: the method's own (Policarpo's
    exits, ratios interpolated between texels), each cause of non-convergence removed
    alone, and both (:func:`pom_gl.accel.conservative_cone_map`)."""
    from pom_gl import accel

    if name == "policarpo":
        return accel.relaxed_cone_map(depth)
    if name == "cell_min":
        return accel.cell_min(accel.relaxed_cone_map(depth))
    if name == "any_depth":
        return accel.relaxed_cone_map(depth, slope=0.0)
    return accel.conservative_cone_map(depth)


def cone_convergence(preset, cache: Cache, texture: str = "gravel", resolution: int = 256,
                     depth_scale: float = 0.06, elevation: float = 15.0, size: int = 256,
                     steps: tuple[int, ...] = (16, 64, 256)) -> list[dict[str, Any]]:
    """Why relaxed_cone does not converge on a photographed map (issue 19): quadtree and
    relaxed_cone with each :data:`CONE_VARIANTS` cone map at ``steps``, on ``texture`` at
    ``resolution`` texels, ``depth_scale``, one ``size`` px view at ``elevation`` (the
    gravel scene's azimuth), against the exact hit of the bilinear surface
    (:func:`pom_gl.reference.exact_hit`, float64, exact per cell). Per row: pixels more than a texel off, p99 and max UV error (texels),
    mean view fetches over covered pixels."""
    import pom_gl

    [setting] = photo_settings(preset, (texture,), resolution, (elevation,), size)
    setting = replace(setting, scene=replace(setting.scene, depth_scale=float(depth_scale)))
    depth = drive.depth_map(setting.scene, cache)
    exact = exact_hits(setting, depth)
    frame, light = drive.requests(setting)
    geometry = setting.scene.surface.geometry(drive.surface_of(setting.scene, cache))
    runs = [("quadtree", None)] + [("relaxed_cone", v) for v in CONE_VARIANTS]
    rows = []
    for method, variant in runs:
        r = pom_gl.Renderer()  # its own textures: a variant's cone map stays its own
        hf = r.heightfield(depth)
        for kind in r.aux_kinds(method):
            r.set_aux(hf, kind, drive.aux_map(depth, kind, cache) if variant is None
                      else _cone_variant(variant, depth))
        for n in steps:
            bufs, _ = r.draw(hf, frame, light, method, {"steps": int(n)}, geometry=geometry)
            err = _errors_to_exact(bufs, exact, depth.shape)
            rows.append({"method": method, "cone_map": variant, "steps": int(n),
                         "texture": texture, "resolution": int(resolution),
                         "depth_scale": float(depth_scale), "elevation": float(elevation),
                         "px_over_1_texel": int((err > 1).sum()), "covered_px": int(err.size),
                         "uv_err_p99": float(np.percentile(err, 99)) if err.size else None,
                         "uv_err_max": float(err.max()) if err.size else None,
                         "fetches_view_mean": float(bufs["fetches_view"][bufs["coverage"]].mean())})
    return rows


def print_photo_and_cone(summary: dict[str, Any]) -> None:
    """The cone map's build times and the photographed maps' fetch ratios per criterion."""
    if summary.get("cone_map_times"):
        print("\nrelaxed cone map build time (pom_gl.accel.relaxed_cone_map, GL compute, "
              "uncached):")
        for r in summary["cone_map_times"]:
            print(f"  {r['map']:8} {r['resolution']:5d}^2 {r['seconds']:8.2f} s")
    conv = summary.get("cone_convergence") or []
    if conv:
        c = conv[0]
        print(f"\nrelaxed_cone convergence on {c['texture']} {c['resolution']}^2, depth scale "
              f"{c['depth_scale']:g}, {c['elevation']:g} deg, against the exact hit:")
        print(f"  {'method':13} {'cone map':13} {'steps':>5} {'px > 1 texel':>12} {'p99':>7} "
              f"{'max':>7} {'fetches':>8}")
        for r in conv:
            print(f"  {r['method']:13} {r['cone_map'] or '-':13} {r['steps']:5d} "
                  f"{r['px_over_1_texel']:12d} {_fmt(r['uv_err_p99'], '.3f'):>7} "
                  f"{_fmt(r['uv_err_max'], '.2f'):>7} {r['fetches_view_mean']:8.2f}")
    ratios = summary.get("photo_fetch_ratios") or []
    if not ratios:
        return
    print(f"\nfetch ratio on photographed maps ({', '.join(summary['photo_textures'])}), "
          "cheapest passing config in every setting, view-ray fetches:")
    print(f"{'criterion':>16} {'map':>5} {'elev':>5} {'method':13} {'steps':>5} "
          f"{'fetches':>8} {'pom steps':>9} {'pom fetches':>11} {'ratio':>6} goal")
    for r in ratios:
        goal = "" if r["goal_met"] is None else ("met" if r["goal_met"] else "NOT met")
        if r.get("fetch_ratio_bound") is not None:
            goal += f" (POM never passes: ratio < {r['fetch_ratio_bound']:.3f})"
        crit = f"{r['metric'].removeprefix('uv_err_')} <= {r['threshold']:.3g}"
        print(f"{crit:>16} {r.get('resolution') or '-'!s:>5} {r['elevation']:5g} "
              f"{r['method']:13} {_steps(r['steps'], r['fetches_view_mean']):>5} "
              f"{_fmt(r['fetches_view_mean'], '.2f'):>8} "
              f"{_steps(r['pom_steps'], r['pom_fetches_view_mean']):>9} "
              f"{_fmt(r['pom_fetches_view_mean'], '.2f'):>11} "
              f"{_fmt(r['fetch_ratio'], '.3f'):>6} {goal}")


def _json_default(v: Any) -> Any:
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return None if not math.isfinite(float(v)) else float(v)
    if isinstance(v, (np.bool_,)):
        return bool(v)
    return str(v)


def _fmt(v: Any, spec: str) -> str:
    return "-" if v is None else format(v, spec)


def _steps(steps: int | None, cost: float | None) -> str:
    """A configuration's step count; ``dflt`` for the method's default, ``-`` for none."""
    return "-" if cost is None else ("dflt" if steps is None else str(steps))


def print_summary(summary: dict[str, Any], out: Path) -> None:
    print(f"GL renderer: {summary['gl_renderer']}"
          + ("" if summary["timer_queries_meaningful"] else
             " (timer queries meaningless here: frame times are wall clock)"))
    print(f"{len(summary['settings'])} settings at {summary['size']} px, median of "
          f"{summary['repeats']} frames; {summary['bench_seconds']} s")
    if summary.get("shadow_fetches"):
        print("\nexact hard shadow (quadtree's shadow_exact.glsl) against a 256-step shadow "
              f"march, light fetches per covered pixel (goal: ratio <= {SHADOW_GOAL_RATIO:g}):")
        print(f"{'light el':>8} {'exact':>7} {'march256':>8} {'ratio':>6} {'disagree exact':>14} "
              f"{'march256':>8} {'floor':>7}")
        for r in summary["shadow_fetches"]:
            print(f"{r['light_elevation']:8g} {r['exact_fetches_light_mean']:7.2f} "
                  f"{r['march256_fetches_light_mean']:8.2f} {r['fetch_ratio']:6.3f} "
                  f"{_fmt(r['exact_shadow_disagree'], '.4f'):>14} "
                  f"{_fmt(r['march256_shadow_disagree'], '.4f'):>8} "
                  f"{_fmt(r['shadow_floor_disagree'], '.4f'):>7}")
    print(f"\nfetch ratio at p95 UV error <= {summary['threshold']:g} texel "
          f"(cheapest passing config in every setting; view-ray fetches):")
    print(f"{'map':>5} {'elevation':>9} {'method':14} {'steps':>5} {'fetches':>8} "
          f"{'pom steps':>9} {'pom fetches':>11} {'ratio':>6} {'time ratio':>10} goal")
    for r in summary["fetch_ratios"]:
        goal = "" if r["goal_met"] is None else ("met" if r["goal_met"] else "NOT met")
        if r.get("fetch_ratio_bound") is not None:
            goal += f" (POM never passes: ratio < {r['fetch_ratio_bound']:.3f})"
        print(f"{r.get('resolution') or '-'!s:>5} {r['elevation']:9g} {r['method']:14} "
              f"{_steps(r['steps'], r['fetches_view_mean']):>5} "
              f"{_fmt(r['fetches_view_mean'], '.2f'):>8} "
              f"{_steps(r['pom_steps'], r['pom_fetches_view_mean']):>9} "
              f"{_fmt(r['pom_fetches_view_mean'], '.2f'):>11} {_fmt(r['fetch_ratio'], '.3f'):>6} "
              f"{_fmt(r['wall_ratio'], '.3f'):>10} {goal}")
    print_photo_and_cone(summary)
    print("\nframe time / flat texturing (median over settings):")
    for r in summary["frame_time_ratios"]:
        steps = "dflt" if r["steps"] is None else r["steps"]
        print(f"  {r['method']:16} {steps!s:>5} {r['wall_ms_median']:8.2f} ms "
              f"x{_fmt(r['wall_ratio_flat_median'], '.2f'):>6} flat, "
              f"{r['fetches_view_mean']:7.2f} fetches, p95 UV {r['uv_err_p95_mean']:.3f}")
    if summary["render_rates"]:
        print(f"\nGL renders per second at {summary['render_rates'][0]['size']}^2 "
              f"(default parameters, {summary['render_rates'][0]['setting']}):")
        for r in summary["render_rates"]:
            print(f"  {r['method']:16} {r['renders_per_s']:8.1f} /s ({r['wall_ms']:.2f} ms)")
    tt = summary["truth_times"]
    if tt:
        per = [t["truth_s_per_view"] for t in tt if np.isfinite(t["truth_s_per_view"])]
        exact = [t.get("exact_s", 0.0) for t in tt if np.isfinite(t["truth_s_per_view"])]
        print(f"\ntruth: {statistics.median(per):.3f} s per view (median of {len(per)}, "
              f"{tt[0]['size']} px; of it, making the visible points exact "
              f"{statistics.median(exact):.3f} s; mesh {max(t['mesh_s'] for t in tt):.2f} s at most, "
              "shared by a scene's views)")
    for r in summary["study_timing"]:
        stages = ", ".join(f"{k} {v:.1f}" for k, v in r["seconds_by_stage"].items())
        print(f"\nstudy {r['run']}: {r['seconds_total']} s ({r['renders_done']} renders, "
              f"{r['rows_from_cache']} rows from cache; subprocess {r['wall_s']} s)\n"
              f"  by stage (s): {stages}\n  {r['command']}")
    for r in summary["study_timing"]:
        if r["run"].startswith("warm"):
            where = ("with results/bench present" if r["run"] == "warm with bench"
                     else "without results/bench")
            print(f"\nwarm rerun (nothing changed), {where}: median of "
                  f"{len(r.get('walls_s') or [0])} runs {r['wall_s']} s, imports included "
                  f"(goal <= {WARM_GOAL_S:g} s; the run's own {r['seconds_total']} s)")
    if summary.get("full_preset"):
        print(full_preset_line(summary["full_preset"]))
    print(f"\nwrote {out / 'bench.csv'}, {out / 'bench.json'}, "
          + ", ".join(summary["figures"]))


def main(request: BenchRequest, draw: Callable[[Any, list, Path], list[Path]] | None = None
         ) -> int:
    """The bench verb. ``draw(bench_df, fetch_ratios, folder)`` draws its figures (the CLI
    passes the report's :func:`study.report.bench_figures.draw`: an experiment writes
    tables and never imports the report)."""
    summary = run_bench(request, draw)
    print_summary(summary, Path(request.out))
    return 0
