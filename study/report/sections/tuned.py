"""The "Tuned schedules" section, from ``<results root>/tune/<method>/`` (made by
``pom-study tune``) for pom, relief and quadtree when they exist; a note otherwise. Also
the figure of steps and fetches against elevation that ``pom-study tune`` writes."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from study.report.document import Doc, Report

METHODS = ("pom", "relief", "quadtree")
TARGET = "p95=0.5"


def draw_figure(record: dict[str, Any], settings, path: Path) -> None:
    """Steps (left: the tuned schedules and the engines' at the reference map, a ray at the
    view's center) and mean fetches per pixel (right: measured, the fit scenes' views at
    their own resolution; an open marker where the schedule misses the target) against
    view elevation. ``settings``: the tune's settings.csv rows."""
    import matplotlib.pyplot as plt

    from study.experiments.tune import Schedule
    from study.report import style

    ref = record["reference_map"]
    els = np.linspace(5, 90, 86)
    texels = ref["depth_scale"] * ref["resolution"] / np.tan(np.radians(els))
    curves = [(f"tuned: {f}" + (" (chosen)" if f == record["form"] else ""),
               f, Schedule.from_record(f, d["constants"])) for f, d in record["forms"].items()]
    curves += [("engine: " + e["engine"], "engine: " + e["engine"],
                Schedule.from_record(e["form"], e["constants"])) for e in record["engines"]]
    colors = style.colors([c[0] for c in curves])
    fig, (ax_s, ax_f) = plt.subplots(1, 2, figsize=(11, 4))
    rows = settings[settings["group"].isin(["fit", "views"])] if settings is not None else None
    for label, key, sched in curves:
        tuned = label.startswith("tuned")
        n = sched.count(np.sin(np.radians(els)).astype(np.float32), texels.astype(np.float32))
        ax_s.plot(els, n, color=colors[label], lw=2.2 if tuned else 1.0,
                  ls="-" if tuned else "--", label=label)
        if rows is None:
            continue
        mine = rows[rows["schedule"] == key]
        if not len(mine):
            continue
        g = mine.groupby("elevation").agg(fetches=("fetches_mean", "mean"), met=("met", "all"))
        ax_f.plot(g.index, g["fetches"], color=colors[label], lw=2.2 if tuned else 1.0,
                  ls="-" if tuned else "--")
        ax_f.scatter(g.index[g["met"]], g["fetches"][g["met"]], color=colors[label], s=14)
        ax_f.scatter(g.index[~g["met"]], g["fetches"][~g["met"]], facecolors="none",
                     edgecolors=colors[label], s=30)
    ax_s.set(xlabel="view elevation (deg)", ylabel="steps", yscale="log",
             title=f"steps ({ref['scene']}: depth_scale {ref['depth_scale']:g}, "
                   f"{ref['resolution']} texels)")
    ax_f.set(xlabel="view elevation (deg)", ylabel="mean fetches per pixel", yscale="log",
             title=f"measured ({record['method']}; open: misses {record['target']['label']})")
    for ax in (ax_s, ax_f):
        ax.grid(alpha=0.3)
    ax_s.legend(fontsize=7)
    style.savefig(fig, path)


def _pct(v: float | None) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{100 * v:.0f}%"


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


def write(doc: Doc, report: Report) -> None:
    """Tuned schedules of pom, relief and quadtree (node budget) for this preset at p95 <= 0.5
    texel, from ``<results root>/tune/<method>/``; a note for those not tuned."""
    from study.experiments import tune

    root = Path(report.results_dir).parent / "tune"
    preset = getattr(report.preset, "name", "quick")
    doc.h(2, "Tuned schedules")
    found = {}
    for m in METHODS:
        rec = tune.load_record(root / m)
        if rec is not None and rec["target"]["label"] == TARGET:
            found[m] = rec
    missing = [m for m in METHODS if m not in found]
    doc.p("The cheapest step schedule that keeps the UV error's p95 at or under 0.5 texel on "
          "every tuning setting (docs/tune.md): per setting, the fewest fixed steps by "
          "bisection; then three forms fitted through them, rendered as method files and "
          "grown where a pixel's own elevation needed more, and checked on settings the fit "
          "never saw (other elevations and azimuths, other scenes, the maps at twice the "
          "resolution). The cheapest form that meets the target on every tuning setting is "
          "the answer; it ships as a method file and as a GLSL function an engine can paste. "
          + (f"Not tuned yet: {', '.join(missing)} (`pom-study tune --preset {preset} "
             f"--method M --out {root}/M`)." if missing else ""))
    if not found:
        return
    _schedules_table(doc, found)
    for m, rec in found.items():
        if rec["engines"]:
            _engines_against_tuned(doc, report, m, rec, root, preset)
    doc.reproduce([f"pom-study tune --method {m} --preset {preset}"
                   + ("" if found[m]["engines"] else " --no-engines") for m in found])


def _schedules_table(doc: Doc, found: dict[str, dict]) -> None:
    """One row per tuned method: its form, schedule, fit and held-out results."""
    rows = []
    for m, rec in found.items():
        f = rec["forms"]
        rows.append([m, rec["main_parameter"], rec["form"], rec["describe"],
                     f"{f[rec['form']]['fit']['passed']}/{f[rec['form']]['fit']['settings']}",
                     _pct(rec["held_out_pass_rate"]), _num(rec["held_out_mean_fetches"]),
                     " / ".join(f"{k} {_num(v['fit']['mean_fetches'])}"
                                + ("" if v["meets_all_fit"] else " (misses)")
                                for k, v in f.items()),
                     len(rec["unreachable"])])
    doc.table(["method", "tuned", "form", "schedule", "fit met", "held-out pass",
               "held-out fetches", "fit mean fetches per form", "unreachable"], rows)


def _engines_against_tuned(doc: Doc, report: Report, m: str, rec: dict, root: Path,
                           preset: str) -> None:
    """The engines' step schedules of one method against its tuned one, with the figure."""
    from study.core.cache import write_bytes_atomic

    chosen = rec["forms"][rec["form"]]
    erows = [["tuned (" + rec["form"] + ")", rec["describe"],
              _pct(chosen["held_out"]["pass_rate"]), _num(chosen["held_out"]["mean_fetches"]),
              ", ".join(f"{x:g}" for x in chosen.get("missed_elevations", [])) or "none"]]
    for e in rec["engines"]:
        erows.append([e["engine"], e["schedule"], _pct(e["held_out"]["pass_rate"]),
                      _num(e["held_out"]["mean_fetches"]),
                      ", ".join(f"{x:g}" for x in e["missed_elevations"]) or "none"])
    passing = [e for e in rec["engines"] if e["held_out"]["pass_rate"] is not None
               and e["held_out"]["pass_rate"] >= 0.95]
    cheaper = [e["engine"] for e in passing
               if e["held_out"]["mean_fetches"] < chosen["held_out"]["mean_fetches"]]
    doc.p(f"**{m}: engine defaults against the tuned schedule** (the same method, only the "
          "step schedule differs; pass rate and mean fetches per pixel on the held-out "
          "settings; elevations where a schedule misses the target on any setting). "
          + (f"Cheaper than the tuned one and passing >= 95%: {', '.join(cheaper)}: the "
             "tuned schedule meets the target on every tuning setting, and pays for its "
             "worst case there." if cheaper else
             "Every engine schedule that passes >= 95% of the held-out settings spends "
             "more fetches than the tuned one." if passing else
             "No engine schedule passes >= 95% of the held-out settings."))
    doc.table(["schedule", "steps", "held-out pass", "held-out fetches",
               "misses at (deg)"], erows)
    fig_src = root / m / "steps_vs_elevation.png"
    if fig_src.is_file():
        dest = report.figures / f"tuned_{m}.png"
        write_bytes_atomic(dest, fig_src.read_bytes())
        doc.figure(report.rel(dest), f"{m}: steps and measured fetches against view "
                   "elevation, tuned and engine schedules",
                   f"pom-study tune --preset {preset} --method {m} --out {root / m}")
