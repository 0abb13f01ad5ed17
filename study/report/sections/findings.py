"""The "Findings" section: sentences answering the study's question, each computed from the
results table, with the hard shadows' breakdown and what a method's own normal costs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from study.report.document import (
    Doc,
    Report,
    adaptive_rows,
    baseline_methods,
    fetch_front,
    fmt,
    step_methods,
)


def write(doc: Doc, report: Report) -> None:
    """The heading and the bullets (the Pareto front is :func:`fetch_front`'s, the one the
    error-against-cost figure draws)."""
    df = report.df
    doc.h(3, "Findings")
    words = findings(df, fetch_front(df), report.df_volume)
    breakdown = shadow_breakdown(df)
    if breakdown:
        words.append(breakdown)
    residual = exact_search_residual(df, report.floor)
    if residual:
        words.append(residual)
    normal_cost = method_normal_cost(report)
    if normal_cost:
        words.append(normal_cost)
    doc.bullets(words)


def worst_p95(df):
    """The largest p95 UV error per (method, elevation, steps) over the swept rows (worst
    case over scenes, azimuths and lights): what "steps needed" reads, grouped once per
    table (the last table's is kept)."""
    if _WORST and _WORST[0] is df:
        return _WORST[1]
    worst = df[df["steps"].notna()].groupby(["method", "elevation", "steps"])[
        "uv_err_p95"].max()
    _WORST[:] = [df, worst]
    return worst


_WORST: list = []


def worst_by_steps(df, method: str, elevation: float):
    """:func:`worst_p95` of one method and elevation, by step count (empty: none swept)."""
    worst = worst_p95(df)
    try:
        return worst.loc[(method, elevation)]
    except KeyError:
        return worst.iloc[0:0].droplevel([0, 1])


def steps_needed(df, method: str, elevation: float, threshold: float) -> int | None:
    worst = worst_by_steps(df, method, elevation)
    ok = worst[worst <= threshold]
    return int(ok.index.min()) if len(ok) else None



def _steps_findings(df, methods: list[str], max_steps: int | None) -> list[str]:
    """Per elevation, the steps each method needs for p95 UV error <= 1 (and 0.5) texel;
    then where a method fails even at ``max_steps``."""
    out = []
    for el in sorted(df["elevation"].unique(), reverse=True):
        parts = []
        for m in methods:
            n1 = steps_needed(df, m, el, 1.0)
            n05 = steps_needed(df, m, el, 0.5)
            parts.append(f"{m} {n1 if n1 else f'> {max_steps}'}"
                         f" ({n05 if n05 else f'> {max_steps}'} for 0.5)")
        out.append(f"**Steps needed at {el:g} deg** for p95 UV error <= 1 texel in every "
                   f"setting: " + ", ".join(parts) + ".")
    # where each method fails at its largest step count
    if max_steps:
        top = df[df["steps"] == max_steps]
        for m in methods:
            g = top[top["method"] == m].groupby("elevation")[["uv_err_p95", "sil_1miou"]].max()
            bad = g[g["uv_err_p95"] > 1.0]
            if len(bad):
                out.append(f"**{m} fails** even at {max_steps} steps at elevation "
                           f"{', '.join(f'{e:g}' for e in bad.index)} deg (worst p95 UV error "
                           f"{fmt(bad['uv_err_p95'].max())} texels).")
    return out


def _baseline_findings(df) -> list[str]:
    """What no parallax at all costs; methods with the same numbers share a line."""
    out = []
    groups: dict[str, list[str]] = {}
    for b in baseline_methods(df):
        g = df[df["method"] == b].groupby("elevation")["uv_err_p95"].mean()
        text = ", ".join(f"{fmt(v)} at {e:g} deg" for e, v in g.sort_index(ascending=False).items())
        groups.setdefault(text, []).append(b)
    for text, names in groups.items():
        what = " and ".join(f"**{n}**" for n in names)
        out.append(f"{what} (no search) {'have' if len(names) > 1 else 'has'} mean p95 UV "
                   f"error {text}.")
    return out


def _silhouette_findings(df, max_steps: int, df_volume=None) -> list[str]:
    """Per elevation at ``max_steps``: silhouettes that match the truth, or their mean
    holes and false-surface pixels, which of the two dominates, whether more steps still
    remove them (1 - IoU at ``max_steps`` against an eighth of it: "more steps do not" only
    where it changed by less than a tenth), and what the volume mode leaves of them where the
    run drew the volume's sides."""
    out = []
    top = df[(df["steps"] == max_steps)]
    g = top.groupby("elevation")[["sil_1miou", "sil_hole_px", "sil_false_px"]].mean()
    fewer = df[df["steps"] == max(1, max_steps // 8)].groupby("elevation")["sil_1miou"].mean()
    volume = None
    if df_volume is not None and len(df_volume):
        from study.report.sections.volume import pairs

        both = pairs(df, df_volume)
        volume = both[both["steps"] == max_steps].groupby("elevation")[
            ["sil_1miou_volume", "sil_hole_px_volume"]].mean()
    for el, r in g.sort_index(ascending=False).iterrows():
        if r["sil_hole_px"] + r["sil_false_px"] < 1:
            out.append(f"**Silhouettes at {el:g} deg** with {max_steps} steps match the "
                       "truth (less than one wrong pixel per view on average).")
            continue
        holes = r["sil_hole_px"] >= r["sil_false_px"]
        worse = "holes (the truth sees relief entering through the patch's side, which "
        worse += "the flat quad never rasterizes)" if holes \
            else "false surface (POM keeps fragments whose ray the truth sees leave)"
        text = (f"**Silhouettes at {el:g} deg** with {max_steps} steps on the flat quad: "
                f"1 - IoU {fmt(r['sil_1miou'])}, {fmt(r['sil_hole_px'])} hole and "
                f"{fmt(r['sil_false_px'])} false-surface pixels per view on average, "
                f"mostly {worse}")
        before = fewer.get(el)
        if before is not None and abs(before - r["sil_1miou"]) < 0.1 * max(before, 1e-12):
            text += f"; {max_steps // 8} steps give the same ({fmt(before)}): more steps do "
            text += "not remove them"
        if volume is not None and el in volume.index:
            v = volume.loc[el]
            text += (f"; with the height volume's sides drawn, 1 - IoU "
                     f"{fmt(v['sil_1miou_volume'])} and {fmt(v['sil_hole_px_volume'])} hole "
                     "pixels")
        out.append(text + ".")
    return out


def _shadow_findings(df) -> list[str]:
    """How the shadows' mean |visibility difference| and the fetches grow with the steps,
    and whether it plateaus from 32 steps on (empty without shadow rows)."""
    sh = df[df["shadow_mad"].notna() & df["steps"].notna()]
    if not len(sh):
        return []
    g = sh.groupby("steps")["shadow_mad"].mean()
    f = sh.groupby("steps")["fetches_mean"].mean()
    lo, hi = int(g.index.min()), int(g.index.max())
    mid = [int(n) for n in g.index if n >= 32]
    plateau = ""
    if len(mid) >= 2:
        spread = float(g[mid].max() - g[mid].min())
        plateau = (f" From {mid[0]} steps on it changes by only {fmt(spread)}: the rest "
                   "does not come from the step count (the strips show it along shadow "
                   "edges).") if spread < 0.25 * float(g[mid].mean()) else ""
    return [f"**Shadows**: mean |visibility difference| goes from {fmt(g[lo])} at "
            f"{lo} step{'s' if lo > 1 else ''} to {fmt(g[hi])} at {hi} (light march "
            f"steps = view steps), while fetches per pixel grow from {fmt(f[lo])} to "
            f"{fmt(f[hi])}.{plateau}"]


def _default_findings(df) -> list[str]:
    """Each adaptive method at its own defaults: p95 UV error and fetches per elevation."""
    out = []
    ad = adaptive_rows(df)
    for m in sorted(ad["method"].unique()):
        rows = ad[ad["method"] == m]
        params = json.loads(rows["params"].iloc[0])
        shown = ", ".join(f"{k} = {v}" for k, v in params.items() if not k.startswith("shadow"))
        g = rows.groupby("elevation")[["uv_err_p95", "fetches_mean"]].mean()
        out.append(f"**{m} at its defaults** ({shown}): "
                   + ", ".join(f"{fmt(r['uv_err_p95'])} texels for {fmt(r['fetches_mean'])} "
                               f"fetches at {e:g} deg"
                               for e, r in g.sort_index(ascending=False).iterrows()) + ".")
    return out


def findings(df, front, df_volume=None) -> list[str]:
    """Sentences answering the study's question, each computed from the table (and the
    volume mode's rows, where the run drew the volume's sides)."""
    methods = step_methods(df)
    max_steps = int(df["steps"].max()) if df["steps"].notna().any() else None
    out = _steps_findings(df, methods, max_steps)
    out += _baseline_findings(df)
    if max_steps:
        out += _silhouette_findings(df, max_steps, df_volume)
    out += _shadow_findings(df)
    if front:
        out.append("**Pareto frontier** (mean p95 UV error against fetches): "
                   + ", ".join(f"{lab} ({fmt(c)} fetches, {fmt(e)} texels)" for c, e, lab in front)
                   + ".")
    out += _default_findings(df)
    return out


EXACT_SEARCH = "quadtree"  # the search that stops at the hit of the bilinear surface


def exact_search_residual(df, floor) -> str | None:
    """Whose error the exact search's residual is: quadtree at its default against the
    exact truth, per scene (its largest UV error over the scene's views), beside how far the
    truth's own mesh hits are from the exact surface (floor.csv's ``mesh_hit_*``) and how
    far the truth is (``truth_hit_uv_max``). Said only where the run has them and the mesh
    alone is off by more than a hundredth of a texel: then what a mesh truth charged the
    search there was the mesh's, and a miss left is the search's own."""
    rows = df[(df["method"] == EXACT_SEARCH) & df["steps"].isna()]
    if not len(rows) or floor is None or "mesh_hit_uv_max" not in floor \
            or "truth_hit_uv_max" not in floor:
        return None
    mesh_max = floor["mesh_hit_uv_max"].max()
    if not mesh_max > 0.01:
        return None
    worst = rows.groupby("scene")[["uv_err_max", "uv_frac_gt1"]].max()
    exact = [s for s, r in worst.iterrows() if r["uv_err_max"] < 0.01]
    missed = [f"{s} (max {fmt(r['uv_err_max'])} texels, {100 * r['uv_frac_gt1']:.3f}% of its "
              "pixels over 1 texel at worst)" for s, r in worst.iterrows()
              if r["uv_err_max"] >= 0.01]
    text = (f"**{EXACT_SEARCH} at its default against the exact truth**: within 0.01 texel "
            f"on every view of {len(exact)} of {len(worst)} scenes"
            + (f" ({', '.join(exact)})" if exact else "")
            + f"; Mitsuba's mesh hits alone are off the exact surface by up to "
            f"{fmt(mesh_max)} texels (p99 up to {fmt(floor['mesh_hit_uv_p99'].max())}) on "
            "the same views, so the misses a mesh truth charged it there were the mesh's")
    if missed:
        text += (f". Its own misses, the truth being within "
                 f"{fmt(floor['truth_hit_uv_max'].max())} texels of the exact surface: "
                 + "; ".join(missed))
    return text + "."


def shadow_breakdown(df) -> str | None:
    """Where the hard shadows of each searching method at its largest step count still
    disagree with the truth, from the table: the total ``shadow_disagree`` and its two
    parts, occlusion (both face the light, the light ray's answer differs) and terminator
    (the two normals disagree on facing the light), as means over the hard-light settings.
    One sentence, or None without hard shadows."""
    if "shadow_occl_disagree" not in df:  # a table from before the split
        return None
    sub = df[df["shadow_occl_disagree"].notna() & df["steps"].notna()]
    if sub.empty:
        return None
    parts = []
    for m in step_methods(sub):
        rows = sub[sub["method"] == m]
        top = rows[rows["steps"] == rows["steps"].max()]
        parts.append(f"{m} at {int(top['steps'].iloc[0])} steps "
                     f"{100 * top['shadow_disagree'].mean():.2f}% (occlusion "
                     f"{100 * top['shadow_occl_disagree'].mean():.2f}%, terminator "
                     f"{100 * top['shadow_term_disagree'].mean():.2f}%)")
    if not parts:
        return None
    return ("**Hard shadows, split** (fraction of compared pixels whose lit state differs, "
            "mean over hard-light settings; occlusion: both renderers face the light and "
            "the light ray's answer differs; terminator: their normals disagree on facing "
            "it): " + "; ".join(parts) + ".")


HEIGHT_NORMAL_POM = Path(__file__).parent.parent / "pom_height_normal.glsl"  # study/report/


NORMAL_COST_STEPS = 256  # view and shadow steps of the normal's-cost renders


def needs(report: Report) -> list:
    """The renders the normal's-cost sentence reads (:func:`normal_cost_request`)."""
    request = normal_cost_request(report.preset)
    return [] if request is None else [request]


def normal_cost_request(preset, steps: int = NORMAL_COST_STEPS):
    """What a method's own normal costs, as renders the run makes and scores
    (:class:`study.experiments.products.Rows`): pom with the frame's exact normal
    (surfaceNormal) and the same pom with the one-texel central difference (heightNormal,
    as its METHOD_NORMAL: ``study/report/pom_height_normal.glsl``), at ``steps`` view and
    shadow steps, on every setting of the preset's patch scenes with a hard light; None
    where it has none."""
    from study.core import drive
    from study.experiments.products import Rows
    from study.experiments.sweep import select_scenes

    settings = tuple(
        (scene.name, setting.view.name, setting.light.name)
        for scene in select_scenes(preset)
        for setting in drive.settings_of(scene, preset.truth_spp, preset.shadow_rays,
                                         preset.mesh_refine)
        if setting.shadows and setting.light.angular_radius == 0)
    if not settings:
        return None
    params = (("shadow_steps", steps), ("steps", steps))
    return Rows("normal_cost", settings, (("exact", "pom", params),
                                          ("central", str(HEIGHT_NORMAL_POM), params)))


def method_normal_cost(report: Report) -> str | None:
    """What a method's own normal costs, from the renders of :func:`normal_cost_request`
    the run made: one sentence with the mean hard-shadow disagreement (and its terminator
    part) and PSNR of each normal, or None where the preset has no hard light (or the
    run made no such table)."""
    from study.experiments.products import product_path, read_rows

    request = normal_cost_request(report.preset)
    if request is None or not product_path(report.results_dir, request).is_file():
        return None
    table = read_rows(product_path(report.results_dir, request))
    steps = dict(request.renders[0][2])["steps"]

    def mean(key: str, col: str) -> float:
        vals = [float(v) for v in table.loc[table["label"] == key, col] if not np.isnan(v)]
        return float(np.mean(vals)) if vals else float("nan")

    def part(key: str) -> str:
        return (f"{100 * mean(key, 'shadow_disagree'):.2f}% of pixels disagree on hard "
                f"shadow (terminator {100 * mean(key, 'shadow_term_disagree'):.2f}%), PSNR "
                f"{mean(key, 'psnr'):.2f} dB")

    return (f"**What a method's own normal costs** (pom at {steps} steps, mean over "
            f"{int((table['label'] == 'exact').sum())} hard-light settings): with the "
            f"surface's exact normal {part('exact')}; with the one-texel central-difference "
            f"normal (heightNormal as its METHOD_NORMAL, `study/report/{HEIGHT_NORMAL_POM.name}`) "
            f"{part('central')}. The smeared normal turns flat tops beside a wall away "
            "from the light, so they are never marched (the terminator part).")
