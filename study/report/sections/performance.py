"""The "Performance" section, from the tables ``pom-study bench`` writes (bench.csv,
ratio.csv, photo_ratio.csv, shadow_fetches.csv and bench.json): frame times, view-ray
fetches, the fetch ratio of the accelerated methods to POM, which scene sets each method's
cost, render rates.

The report keeps its own copy of those tables in ``<report>/data/bench/``: a report made
where ``<results root>/bench/`` exists copies them there, and one made where it does not (a
fresh clone's ``make study``) reads the copy, so the section the bench made is remade the
same, not dropped, and a reader can open the tables it cites."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from study.experiments.bench import BENCH_TABLES
from study.report.document import Doc, Report, fmt
from study.report.style import cached_figure

KEPT = Path("data") / "bench"  # the report's copy, relative to its folder


def bench_source(results_dir: Path, report_dir: Path) -> Path | None:
    """The folder the section reads: ``<report>/data/bench/``, first brought up to date
    from ``<results root>/bench/`` where the bench has run there; None when neither has a
    bench.csv."""
    from study.core.cache import write_bytes_atomic

    made = Path(results_dir).parent / "bench"
    kept = Path(report_dir) / KEPT
    if (made / "bench.csv").is_file():
        for name in BENCH_TABLES:
            src, dst = made / name, kept / name
            if src.is_file() and not (dst.is_file() and dst.read_bytes() == src.read_bytes()):
                write_bytes_atomic(dst, src.read_bytes())
    return kept if (kept / "bench.csv").is_file() else None


def write(doc: Doc, report: Report) -> None:
    """The performance section from the bench's tables (:func:`bench_source`), a note
    where there are none. Its figures and the per-scene costs come from the cache when the
    tables' bytes and the code are unchanged."""
    import pandas as pd

    from study.experiments import bench

    results_dir, report_dir = report.results_dir, report.report_dir
    source = bench_source(Path(results_dir), Path(report_dir))
    df = bench.load_table(source) if source is not None else None
    if df is None or not len(df):
        doc.h(3, "Performance")
        doc.p("Not run with these results: `pom-study bench` (or `make bench`) writes the "
              "table this section is made from.")
        _perf_gpu(doc, report)
        return
    bench_dir = KEPT  # cited relative to the report: a link the reader can open
    info = json.loads((source / "bench.json").read_text()) if (
        source / "bench.json").exists() else {}
    cmd = info.get("command") or "pom-study bench"
    figs = Path(report_dir) / "figures"
    _perf_intro(doc, report, df, info, cmd, bench_dir, figs, report_dir)
    ratios = info.get("fetch_ratios") or bench.fetch_ratios(df, info.get("threshold", 0.5))
    th = info.get("threshold", 0.5)
    if ratios:
        _perf_fetch_ratios(doc, report, ratios, th, info, cmd, bench_dir, figs, report_dir)
    costs = info.get("scene_costs")
    if costs is None:
        digest = {n: _digest(source / n) for n in ("bench.csv", "ratio.csv")}
        cache = report.cache

        def compute() -> list:
            ratio_df = bench.load_table(source, "ratio.csv")
            both = df if ratio_df is None else pd.concat([df, ratio_df], ignore_index=True)
            return bench.scene_costs(both, th)

        costs = (cache.json("scene_costs", {"tables": digest, "threshold": th},
                            ("study/experiments/bench.py",), compute)
                 if cache is not None and cache.enabled else compute())
    costs = [c for c in costs if c["elevation"] <= bench.GOAL_ELEVATION]
    if costs:
        _perf_scene_costs(doc, costs)
    _perf_photographed(doc, info, cmd, bench_dir)
    _perf_rates_and_timings(doc, info)
    _perf_gpu(doc, report)
    doc.reproduce([cmd])


def _digest(path: Path) -> str | None:
    import hashlib

    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None


def _perf_intro(doc: Doc, report: Report, df, info: dict[str, Any], cmd: str, bench_dir: Path,
                figs: Path, report_dir: Path) -> None:
    """The performance section's heading, what was timed and how, and its two error
    against cost figures (frame time, view-ray fetches)."""
    from study.report import bench_figures

    doc.h(3, "Performance")
    doc.p(f"{len(df)} renders: {df['method'].nunique()} methods at their step counts on "
          f"{df.groupby(['scene', 'view', 'light'], dropna=False).ngroups} settings of "
          f"{df['scene'].nunique()} scenes at {int(df['size'].iloc[0])} px, each timed as the "
          f"median of {int(df['repeats'].iloc[0])} frames (wall clock around the draw and "
          f"`ctx.finish()`, GL renderer `{df['gl_renderer'].iloc[0]}`"
          + ("" if info.get("timer_queries_meaningful") else
             "; a software rasterizer, so times are CPU times, useful as ratios")
          + f"). Made by `{cmd}`; table [{bench_dir / 'bench.csv'}]({bench_dir / 'bench.csv'}).")
    for cost, caption in (("wall_ms", "p95 UV error against frame time"),
                          ("fetches_view_mean", "p95 UV error against view-ray fetches")):
        path = cached_figure(report.cache, bench_figures.fig_bench_error_vs_cost, df, figs, cost)
        doc.figure(str(path.relative_to(report_dir)),
                   f"{caption}, one curve per method over its step counts (mean over "
                   "settings); stars: a method's own default.", cmd)


def _perf_fetch_ratios(doc: Doc, report: Report, ratios: list[dict[str, Any]], th: float,
                       info: dict[str, Any], cmd: str, bench_dir: Path, figs: Path,
                       report_dir: Path) -> None:
    """The fetch ratio of the accelerated methods to POM at accuracy ``th`` (texels): how
    it is measured, the finding, its figure and its table."""
    from study.experiments import bench
    from study.report import bench_figures

    doc.p(f"Fetch ratio of the accelerated methods to POM: per heightfield resolution and "
          f"elevation, the cheapest configuration of each whose p95 UV error is at most "
          f"{th:g} texel in every setting there, its mean view-ray fetches over POM's "
          f"(same rule). The goal is at most {bench.GOAL_RATIO:g} at "
          f"{bench.GOAL_ELEVATION:g} deg and below. Besides the bench's own views (the "
          "preset's maps), a sweep of POM, quadtree and relaxed_cone at the resolutions "
          f"{', '.join(map(str, info.get('ratio_resolutions') or [])) or '-'} and "
          f"elevations {', '.join(f'{e:g}' for e in info.get('ratio_elevations') or [])}"
          f" (table [{bench_dir / 'ratio.csv'}]({bench_dir / 'ratio.csv'})).")
    doc.p(_fetch_ratio_finding(ratios))
    path = cached_figure(report.cache, bench_figures.fig_fetch_ratio, ratios, figs)
    doc.figure(str(path.relative_to(report_dir)),
               "Fetch ratio to POM against elevation, one line per method and map "
               "resolution; hollow markers: POM reaches the accuracy at no step count, so "
               "the ratio is below the point; shaded: the goal.", cmd)
    doc.table(["map", "elevation", "method", "steps", "fetches", "POM steps",
               "POM fetches", "fetch ratio", "frame-time ratio",
               f"goal (<= {bench.GOAL_ELEVATION:g} deg)"],
              [[*_ratio_cells(r), r["wall_ratio"], _goal_cell(r)] for r in ratios])


def _ratio_cells(r: dict[str, Any]) -> list[Any]:
    """A fetch-ratio row's cells: map, elevation, method, steps, fetches, POM's steps and
    fetches, and the ratio (a bound "< x" where POM passes at no step count)."""
    bound = r.get("fetch_ratio_bound")
    return [r.get("resolution") or "", r["elevation"], r["method"],
            _steps_cell(r["steps"], r["fetches_view_mean"]), r["fetches_view_mean"],
            _steps_cell(r["pom_steps"], r["pom_fetches_view_mean"])
            or ("none passes" if bound is not None else ""),
            r["pom_fetches_view_mean"],
            r["fetch_ratio"] if r["fetch_ratio"] is not None else (
                f"< {fmt(bound)}" if bound is not None else None)]


def _goal_cell(r: dict[str, Any]) -> str:
    return "" if r["goal_met"] is None else ("met" if r["goal_met"] else "not met")


def _perf_scene_costs(doc: Doc, costs: list[dict[str, Any]]) -> None:
    """Which scene sets each method's cost: one row per (map, elevation, method), one
    column per scene, steps / mean view fetches of the cheapest passing configuration."""
    doc.p("Which scene sets each method's cost: per map resolution and elevation (30 deg "
          "and below), the cheapest configuration passing on each scene alone, as steps / "
          "mean view fetches ('-': none of the step counts passes). On spikes a linear "
          "search passes with one step in most of these settings: its p95 error is set "
          "by the floor between the "
          "spikes, which a sample at depth 1 hits exactly, while the few pixels on the "
          "thin spikes stay under the 5% the p95 ignores; relaxed cones there converge "
          "geometrically toward the floor next to the tall spikes.")
    scenes = sorted({c["scene"] for c in costs})
    keys = sorted({(c["resolution"] or 0, c["elevation"], c["method"]) for c in costs},
                  key=lambda k: (k[0], -k[1], k[2]))
    cell = {(c["resolution"] or 0, c["elevation"], c["method"], c["scene"]): c
            for c in costs}

    def show(c: dict[str, Any] | None) -> str:
        if c is None or not c["passes"]:
            return "-"
        steps = "default" if c["steps"] is None else str(c["steps"])
        return f"{steps} / {fmt(c['fetches_view_mean'])}"

    doc.table(["map", "elevation", "method", *scenes],
              [[r or "", el, m, *(show(cell.get((r, el, m, sc))) for sc in scenes)]
               for r, el, m in keys])


def _perf_photographed(doc: Doc, info: dict[str, Any], cmd: str, bench_dir: Path) -> None:
    """The fetch ratio on the photographed maps per error criterion (p95, p99, max) and the
    relaxed cone map's build times, where bench.json has them."""
    from study.experiments import bench

    ratios = info.get("photo_fetch_ratios") or []
    if ratios:
        doc.p(f"On photographed relief ({', '.join(info.get('photo_textures') or [])}, "
              "scikit-image, brightness as depth, the gravel scene's depth scale; maps "
              f"{', '.join(f'{r}^2' for r in info.get('photo_resolutions') or [])}; table "
              f"[{bench_dir / 'photo_ratio.csv'}]({bench_dir / 'photo_ratio.csv'})) a ray "
              "travels deep and POM's cost grows with the footprint. The same rule as above, judged three ways: the cheapest "
              "configuration whose p95, p99 or maximum UV error is at most the threshold in "
              "every setting (for the maximum: the best any configuration reaches there plus "
              f"{bench.MAX_SLACK:g} texel; the error is against the exact hit of the bilinear "
              "surface, not the truth mesh). "
              + _photo_finding(ratios, bench.GOAL_RATIO, bench.GOAL_ELEVATION))
        doc.table(["criterion", "map", "elevation", "method", "steps", "fetches",
                   "POM steps", "POM fetches", "fetch ratio",
                   f"goal (<= {bench.GOAL_ELEVATION:g} deg)"],
                  [[f"{r['metric'].removeprefix('uv_err_')} <= {r['threshold']:.3g}",
                    *_ratio_cells(r), _goal_cell(r)] for r in ratios])
    conv = info.get("cone_convergence") or []
    if conv:
        c = conv[0]
        doc.p(f"relaxed_cone does not converge on photographed relief: on {c['texture']} "
              f"{c['resolution']}^2, depth scale {c['depth_scale']:g}, {c['elevation']:g} deg, "
              "against the exact hit, more steps leave pixels more than a texel off, every one "
              "past a thin ridge a cone step jumped. Two causes, each removed alone below: "
              "the cone ratio is interpolated between texels (`cell_min`: each texel takes "
              "its 3 x 3 neighbourhood's least, so no point gets a wider cone than its cell's "
              "corners), and the cones are built for rays from the top of the column while a "
              "step starts below it (`any_depth`: every point where the surface falls away "
              "is an exit). With both (`conservative`) it converges nearly as quadtree does, "
              "at about 4 times the fetches and a larger error at few steps, so the method "
              "keeps Policarpo's cones and this is its stated limit.")
        doc.table(["method", "cone map", "steps", "px > 1 texel", "p99 (texels)",
                   "max (texels)", "view fetches"],
                  [[r["method"], r["cone_map"] or "", r["steps"], r["px_over_1_texel"],
                    r["uv_err_p99"], r["uv_err_max"], r["fetches_view_mean"]] for r in conv])
    times = info.get("cone_map_times") or []
    if times:
        doc.p("Relaxed cone map build time (`pom_gl.accel.relaxed_cone_map`: a GL compute "
              "walk of a pyramid of exits; the same map as the numpy reference, bit for "
              f"bit), made by `{cmd}`: "
              + "; ".join(f"{t['map']} {t['resolution']}^2 {fmt(t['seconds'])} s"
                          for t in times) + ".")


def _photo_finding(ratios: list[dict[str, Any]], goal: float, top: float) -> str:
    """One sentence per criterion: where quadtree meets the goal on the photographed maps."""
    parts = []
    for metric in dict.fromkeys(r["metric"] for r in ratios):
        mine = [r for r in ratios if r["metric"] == metric and r["method"] == "quadtree"
                and r["elevation"] <= top]
        met = [f"{r['resolution']}^2 at {r['elevation']:g} deg" for r in mine if r["goal_met"]]
        judged = [r for r in mine if r["goal_met"] is not None]
        if not judged:
            parts.append(f"at equal {metric.removeprefix('uv_err_')} error quadtree passes "
                         "nowhere")
            continue
        parts.append(f"at equal {metric.removeprefix('uv_err_')} error quadtree is within "
                     f"{goal:g} of POM's fetches in {len(met)} of {len(judged)} judged "
                     f"(map, elevation) pairs" + (f" ({', '.join(met)})" if met else ""))
    return "Quadtree at 30 deg and below: " + "; ".join(parts) + "."


def _perf_rates_and_timings(doc: Doc, info: dict[str, Any]) -> None:
    """GL renders per second per method, then the truth's seconds per view and the study
    runs' timings by stage and the full preset's time, where bench.json has them."""
    from study.experiments import bench

    rates = info.get("render_rates") or []
    if rates:
        doc.p(f"GL renders per second at {rates[0]['size']}^2 with each method's default "
              f"parameters ({rates[0]['setting']}):")
        doc.table(["method", "frame ms", "renders / s"],
                  [[r["method"], r["wall_ms"], r["renders_per_s"]] for r in rates])
    truth = [t for t in info.get("truth_times") or [] if t.get("truth_s_per_view") is not None]
    lines = []
    if truth:
        per = sorted(t["truth_s_per_view"] for t in truth)
        lines.append(f"truth: {fmt(per[len(per) // 2])} s per view (median of {len(per)} "
                     f"views at {truth[0]['size']} px; the mesh, shared by a scene's views, "
                     f"at most {fmt(max(t['mesh_s'] for t in truth))} s)")
    for r in info.get("study_timing") or []:
        stages = ", ".join(f"{k} {fmt(v)}" for k, v in r["seconds_by_stage"].items())
        walls = r.get("walls_s")
        wall = (f" (the command's wall time, imports included: median {fmt(r['wall_s'])} s of "
                f"{len(walls)} runs, goal {fmt(bench.WARM_GOAL_S)} s"
                + ("; with the bench's tables in `<results>/bench/`, so the report remakes "
                   "this section" if r["run"] == "warm with bench" else
                   "; no `<results>/bench/`, as in a fresh clone") + ")") if walls else ""
        lines.append(f"study {r['run']} (`{r['command']}`): {fmt(r['seconds_total'])} s"
                     f"{wall}, {r['renders_done']} renders, {r['rows_from_cache']} rows from "
                     f"the cache; by stage (s): {stages}")
    full = info.get("full_preset")
    if full and full.get("seconds") is not None:
        how = (f"measured by `{full['command']}`, its report included" if full["kind"] == "run"
               else f"estimated from {full['renders_sampled']} of its renders: per scene, its "
               "first setting plus the others at the mean of the sampled ones, on a fresh "
               "cache, the report not included")
        stages = ", ".join(f"{k} {fmt(v)}" for k, v in (full.get("seconds_by_stage")
                                                         or {}).items())
        lines.append(f"the full preset from a fresh cache: {fmt(full['seconds'])} s "
                     f"({full['renders']} renders; {how}; the goal is "
                     f"{fmt(bench.FULL_GOAL_S)} s)"
                     + (f"; by stage in thread-seconds (scoring runs on threads beside "
                        f"the GL thread, so they add up to more than the wall time): {stages}"
                        if stages else ""))
    if lines:
        doc.bullets(lines)


GPU_JSON = Path("gpu") / "gpu_bench.json"  # under the results root; the report keeps a copy
GPU_COMMAND = "bash tools/gpu_bench.sh"


def gpu_source(results_dir: Path, report_dir: Path) -> dict[str, Any] | None:
    """``tools/gpu_bench.sh``'s summary: ``<results root>/gpu/gpu_bench.json`` copied to
    ``<report>/data/gpu_bench.json`` where a GPU run made it (a ``--smoke`` run's never),
    then read from the copy; None where there is none."""
    from study.core.cache import write_bytes_atomic

    made = Path(results_dir).parent / GPU_JSON
    kept = Path(report_dir) / "data" / GPU_JSON.name
    if made.is_file():
        data = made.read_bytes()
        if not json.loads(data).get("smoke") and not (kept.is_file()
                                                      and kept.read_bytes() == data):
            write_bytes_atomic(kept, data)
    return json.loads(kept.read_text()) if kept.is_file() else None


def _perf_gpu(doc: Doc, report: Report) -> None:
    """Frame ms per method on each map and the truth's seconds per view on a GPU, marked
    with the device, where :func:`gpu_source` has them; else where they will come from."""
    import statistics

    info = gpu_source(Path(report.results_dir), Path(report.report_dir))
    if info is None:
        doc.p(f"On a GPU: none measured yet. `{GPU_COMMAND}` on a machine with an NVIDIA GPU "
              "(EGL on its driver, Mitsuba's `cuda_ad_rgb`) writes `results/gpu/"
              "gpu_bench.json`: GL frame ms per method from timer queries at 1024^2 and "
              "4096^2 maps and the truth's seconds per view, which this section then shows "
              "here with the device (docs/scaling.md). Every time above is llvmpipe's.")
        return
    maps = info["maps"]
    doc.p(f"On a GPU: {info.get('gpu') or 'an NVIDIA GPU'} (GL renderer "
          f"`{info['gl_renderer']}`, Mitsuba `{info['mitsuba_variant']}`), made by "
          f"`{GPU_COMMAND}` (`{info['command']}`): GL frame ms from timer queries, median of "
          f"{info['repeats']} frames at {info['size']}^2 px on {info['scene']} with its map "
          "at each resolution, median over the elevations "
          f"{', '.join(f'{e:g}' for e in info['elevations'])} deg:")
    rows = []
    for label in dict.fromkeys(r["label"] for r in info["frames"]):
        cells = []
        for m in maps:
            v = [r["frame_gpu_ms"] for r in info["frames"]
                 if r["label"] == label and r["map"] == m and r["frame_gpu_ms"] is not None]
            cells.append(statistics.median(v) if v else None)
        rows.append([label, *cells])
    doc.table(["method", *[f"{m}^2 map (ms)" for m in maps]], rows)
    if info.get("truths"):
        doc.bullets([f"truth, {t['map']}^2 map, {t['size']}^2 px, {t['elevation']:g} deg: "
                     f"{fmt(t['truth_s_per_view'])} s per view (its exact stage, on the CPU, "
                     f"{fmt(t['exact_s'])} s; the mesh {fmt(t['mesh_s'])} s, once per map)"
                     for t in info["truths"]])


def _fetch_ratio_finding(ratios: list[dict[str, Any]]) -> str:
    """One generated sentence per accelerated method: where it meets the fetch-ratio goal
    (map resolution x elevation) and its best ratio at the goal's highest elevation."""
    from study.experiments import bench

    parts = []
    for m in sorted({r["method"] for r in ratios}):
        mine = [r for r in ratios if r["method"] == m and r["goal_met"] is not None]
        if not mine:
            continue
        met = [f"{r['resolution'] or '?'}^2 at {r['elevation']:g} deg" for r in mine
               if r["goal_met"]]
        top = max(r["elevation"] for r in mine)
        at_top = [r["fetch_ratio"] for r in mine
                  if r["elevation"] == top and r["fetch_ratio"] is not None]
        parts.append(f"**{m}** meets it " + (f"on {', '.join(met)}" if met else "nowhere")
                     + (f"; at {top:g} deg its ratio is {fmt(min(at_top))} at best"
                        if at_top else "") + ".")
    return (f"Where the goal (at most {bench.GOAL_RATIO:g} of POM's fetches at "
            f"{bench.GOAL_ELEVATION:g} deg and below) holds: " + " ".join(parts)
            + " A linear search needs steps in proportion to the texels the ray crosses, "
            "a hierarchy about one more level per doubling, so the ratio falls with the map's "
            "resolution and the view's obliquity; at moderate angles POM, which starts at "
            "the map's minimum depth and stops at the first sample below it, is already "
            "cheap.")


def _steps_cell(steps: Any, cost: Any) -> str:
    return "" if cost is None else ("default" if steps is None else str(steps))
