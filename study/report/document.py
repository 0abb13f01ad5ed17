"""The study report: ``report/index.md`` and ``report/index.html`` with figures.

Every figure and table has one function named after it; each takes the results and returns
what it made, and the report says which command made it. Every sentence with a number in it
is generated from the results table, so the text stays true when the numbers change.
Nothing in ``report/`` is edited by hand.
"""

from __future__ import annotations

import html
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from study.core import metrics as metric_registry
from study.core.cache import Cache, write_text_atomic
from study.core.metrics import LABELS, Metric
from study.report.style import EPS, legend_if_any, savefig
from study.report.style import colors as method_colors

STEP_METHOD_ORDER = ("steep", "pom", "relief", "secant", "contact")
BASELINES = ("flat", "bump", "normal_map", "parallax", "offset_limiting")


def error_metrics(registry: tuple[Metric, ...] | None = None) -> dict[str, str]:
    """{metric: axis label} of the error-vs-steps figure's rows: every metric of the
    registry (default :data:`study.core.metrics.METRICS`) marked ``plotted``, in order."""
    reg = metric_registry.METRICS if registry is None else registry
    return {m.name: m.label for m in reg if m.plotted}


ERROR_METRICS = error_metrics()
THRESHOLDS = (1.0, 0.5)
STRIP_STEPS = (2, 8, 32)


# -- the document model: blocks rendered to both Markdown and HTML ------------------------


@dataclass
class Doc:
    blocks: list[tuple[str, Any]] = field(default_factory=list)

    def h(self, level: int, text: str) -> None:
        self.blocks.append(("h", (level, text)))

    def p(self, text: str) -> None:
        self.blocks.append(("p", text))

    def bullets(self, items: list[str]) -> None:
        self.blocks.append(("ul", items))

    def figure(self, path: str, caption: str, command: str) -> None:
        self.blocks.append(("fig", (path, caption, command)))

    def table(self, header: list[str], rows: list[list[Any]]) -> None:
        self.blocks.append(("table", (header, rows)))

    def code(self, text: str) -> None:
        self.blocks.append(("code", text))

    def markdown(self) -> str:
        out: list[str] = []
        for kind, val in self.blocks:
            if kind == "h":
                out.append("#" * val[0] + " " + val[1])
            elif kind == "p":
                out.append(val)
            elif kind == "ul":
                out.append("\n".join(f"- {x}" for x in val))
            elif kind == "fig":
                path, caption, command = val
                out.append(f"![{caption}]({path})\n\n*{caption}* Made by `{command}`.")
            elif kind == "table":
                header, rows = val
                out.append("| " + " | ".join(header) + " |\n|" + "---|" * len(header) + "\n"
                           + "\n".join("| " + " | ".join(_cell(c) for c in r) + " |" for r in rows))
            elif kind == "code":
                out.append("```\n" + val + "\n```")
        return "\n\n".join(out) + "\n"

    def html(self, title: str) -> str:
        out = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
               "</title><style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;"
               "line-height:1.45;padding:0 1em}img{max-width:100%}table{border-collapse:"
               "collapse;font-size:90%}td,th{border:1px solid #bbb;padding:2px 6px;text-align:"
               "right}figcaption{font-size:90%;color:#333}code,pre{background:#f4f4f4}"
               "</style></head><body>"]
        for kind, val in self.blocks:
            if kind == "h":
                out.append(f"<h{val[0]}>{_inline(val[1])}</h{val[0]}>")
            elif kind == "p":
                out.append(f"<p>{_inline(val)}</p>")
            elif kind == "ul":
                out.append("<ul>" + "".join(f"<li>{_inline(x)}</li>" for x in val) + "</ul>")
            elif kind == "fig":
                path, caption, command = val
                out.append(f"<figure><img src='{html.escape(path)}' alt='{html.escape(caption)}'>"
                           f"<figcaption>{_inline(caption)} Made by <code>"
                           f"{html.escape(command)}</code>.</figcaption></figure>")
            elif kind == "table":
                header, rows = val
                out.append("<table><tr>" + "".join(f"<th>{_inline(h)}</th>" for h in header)
                           + "</tr>" + "".join("<tr>" + "".join(
                               f"<td>{_inline(_cell(c))}</td>" for c in r) + "</tr>" for r in rows)
                           + "</table>")
            elif kind == "code":
                out.append(f"<pre>{html.escape(val)}</pre>")
        out.append("</body></html>")
        return "\n".join(out)


def _inline(text: str) -> str:
    """Escape, then render `code` spans and **bold** like Markdown does."""
    import re

    t = html.escape(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)


def _cell(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, float):
        if v.is_integer() and abs(v) < 1e6:
            return str(int(v))
        if abs(v) >= 100 or abs(v) < 1e-3:
            return f"{v:.3g}"
        return f"{v:.3f}"
    return str(v)


def fmt(v: float, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if v == 0:
        return "0"
    return f"{v:.{digits}g}"


# -- data --------------------------------------------------------------------------------


def load_results(results_dir: Path):
    import pandas as pd

    pq = results_dir / "results.parquet"
    if not pq.exists():
        raise FileNotFoundError(f"{pq}: no results table; run `pom-study run` first")
    df = _read_table(pq, pd.read_parquet)
    floor_csv, run_json = results_dir / "floor.csv", results_dir / "run.json"
    floor = _read_table(floor_csv, pd.read_csv) if floor_csv.exists() else None
    run = _read_table(run_json, lambda p: json.loads(p.read_text())) if run_json.exists() else {}
    if not isinstance(run, dict):
        raise ValueError(f"{run_json}: expected a JSON object (the run's record); rerun "
                         "`pom-study run`")
    missing = [c for c in ("scene", "view", "method", "steps") if c not in df.columns]
    if missing:
        raise ValueError(f"{pq}: not a pom-study results table (no column {missing[0]!r}); "
                         "rerun `pom-study run`")
    return df, floor, run


def _read_table(path: Path, read):
    """``read(path)``, or one clear error naming the file (a corrupt or foreign file)."""
    try:
        return read(path)
    except Exception as exc:  # noqa: BLE001 - pyarrow, pandas and json raise many kinds
        raise ValueError(f"{path}: cannot read it ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else 'unreadable'}); "
                         "rerun `pom-study run` to rewrite it") from None


def step_methods(df) -> list[str]:
    present = sorted(df.loc[df["steps"].notna(), "method"].unique())
    return [m for m in STEP_METHOD_ORDER if m in present] + [
        m for m in present if m not in STEP_METHOD_ORDER]


def baseline_methods(df) -> list[str]:
    present = set(df.loc[df["steps"].isna() & ~df["method"].isin(step_methods(df)), "method"])
    return [m for m in BASELINES if m in present] + sorted(present - set(BASELINES))


def adaptive_rows(df):
    """Rows of a step method rendered with its own default (POM's adaptive count)."""
    return df[df["steps"].isna() & df["method"].isin(step_methods(df))]


# -- figures -----------------------------------------------------------------------------


def fig_error_vs_steps(df, out: Path, floor=None) -> Path:
    """Error against step count, one curve per method; rows: silhouette, occlusion,
    shadow (mean |dV|, the hard-shadow disagreement and its two parts); columns: view
    elevation. Mean over scenes, azimuths and lights. The measured shadow floor (``floor``:
    the floor table's ``shadow_floor_disagree``, the truth against the exact shadow ray) is
    a grey band, its range over the column's views, on the total's row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = step_methods(df)
    base = baseline_methods(df)
    colors = method_colors(methods + base)
    elevations = sorted(df["elevation"].unique(), reverse=True)
    metrics = [m for m in ERROR_METRICS if m in df and df[m].notna().any()]
    fig, axes = plt.subplots(len(metrics), len(elevations), squeeze=False,
                             figsize=(3.2 * len(elevations), 2.6 * len(metrics)), sharex=True)
    for r, metric in enumerate(metrics):
        for c, el in enumerate(elevations):
            ax = axes[r][c]
            sub = df[df["elevation"] == el]
            for m in methods:
                g = sub[(sub["method"] == m) & sub["steps"].notna()].groupby("steps")[metric].mean()
                if g.notna().any():
                    ax.plot(g.index.astype(float), np.maximum(g.values, EPS), "o-", ms=3,
                            color=colors[m], label=m)
            for m in base:
                v = sub[sub["method"] == m][metric].mean()
                if not math.isnan(v):
                    ax.axhline(max(v, EPS), color=colors[m], ls="--", lw=1, label=m)
            band = _floor_band(floor, el) if metric == "shadow_disagree" else None
            if band is not None:
                ax.axhspan(max(band[0], EPS), max(band[1], EPS * 1.2), color="0.85", zorder=0,
                           label="shadow floor")
            ax.set_xscale("log", base=2)
            ax.set_yscale("log")
            if r == 0:
                ax.set_title(f"elevation {el:g} deg")
            if c == 0:
                ax.set_ylabel(ERROR_METRICS[metric])
            if r == len(metrics) - 1:
                ax.set_xlabel("steps")
            ax.grid(alpha=0.3, which="both")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=min(len(labels), 10),
               bbox_to_anchor=(0.5, 1.04))
    path = out / "error_vs_steps.png"
    savefig(fig, path)
    return path


def _floor_band(floor, elevation: float) -> tuple[float, float] | None:
    """(min, max) of the shadow floor over the floor table's views at ``elevation``."""
    if floor is None or "shadow_floor_disagree" not in floor:
        return None
    v = floor[floor["elevation"] == elevation]["shadow_floor_disagree"].dropna()
    return (float(v.min()), float(v.max())) if len(v) else None


def pareto_front(points: list[tuple[float, float, str]]) -> list[tuple[float, float, str]]:
    """The points no other point beats in both cost and error (lower is better)."""
    front = []
    best = math.inf
    for cost, err, label in sorted(points, key=lambda p: (p[0], max(p[1], EPS))):
        if max(err, EPS) < best:
            front.append((cost, err, label))
            best = max(err, EPS)
    return front


def cost_points(df, cost: str, metric: str = "uv_err_p95") -> list[tuple[float, float, str]]:
    """(mean cost, mean error, label) per method and step count, over all settings."""
    pts = []
    swept = set(step_methods(df))
    for (m, s), g in df.groupby(["method", df["steps"].astype("float").fillna(-1)]):
        c, e = g[cost].mean(), g[metric].mean()
        if not (math.isnan(c) or math.isnan(e)):
            label = f"{m} {int(s)}" if s >= 0 else (f"{m} default" if m in swept else m)
            pts.append((float(c), float(e), label))
    return pts


def fig_error_vs_cost(df, out: Path) -> tuple[Path, list[tuple[float, float, str]]]:
    """UV error p95 against fetches per pixel and against frame time, every method and step
    count (mean over all settings), with the Pareto frontier."""
    import matplotlib.pyplot as plt

    methods = step_methods(df) + baseline_methods(df)
    colors = method_colors(methods)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    front_fetch: list = []
    for ax, cost, xlabel in ((axes[0], "fetches_mean", LABELS["fetches_mean"]),
                             (axes[1], "wall_ms", LABELS["wall_ms"] + " (llvmpipe)")):
        pts = cost_points(df, cost)
        for m in methods:
            mp = [p for p in pts if p[2].split(" ")[0] == m]
            if mp:
                ax.scatter([max(p[0], 0.5 if cost == "fetches_mean" else 1e-3) for p in mp],
                           [max(p[1], EPS) for p in mp], s=18, color=colors[m], label=m)
        front = pareto_front([p for p in pts if p[0] > 0] if cost == "fetches_mean" else pts)
        if cost == "fetches_mean":
            front_fetch = front
        ax.step([p[0] for p in front], [max(p[1], EPS) for p in front], where="post",
                color="k", lw=1.2, label="Pareto frontier")
        for p in front:
            ax.annotate(p[2], (p[0], max(p[1], EPS)), fontsize=6, xytext=(3, 3),
                        textcoords="offset points")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ERROR_METRICS["uv_err_p95"])
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7, loc="lower left")
    path = out / "error_vs_cost.png"
    savefig(fig, path)
    return path, front_fetch


def fig_error_vs_elevation(df, out: Path, steps: int = 16) -> Path:
    """Error against view elevation at a fixed step count (and POM's adaptive default),
    mean over scenes, azimuths and lights."""
    import matplotlib.pyplot as plt

    methods = step_methods(df)
    base = baseline_methods(df)
    colors = method_colors(methods + base)
    metrics = [m for m in ERROR_METRICS if m in df and df[m].notna().any()]
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 3.6), squeeze=False)
    for ax, metric in zip(axes[0], metrics, strict=True):
        for m in methods:
            g = df[(df["method"] == m) & (df["steps"] == steps)].groupby("elevation")[metric].mean()
            if g.notna().any():
                ax.plot(g.index, np.maximum(g.values, EPS), "o-", ms=3, color=colors[m],
                        label=f"{m} {steps}")
        for m in base:
            g = df[df["method"] == m].groupby("elevation")[metric].mean()
            if g.notna().any():
                ax.plot(g.index, np.maximum(g.values, EPS), "--", color=colors[m], label=m)
        ad = adaptive_rows(df)
        for m in sorted(ad["method"].unique()):
            g = ad[ad["method"] == m].groupby("elevation")[metric].mean()
            ax.plot(g.index, np.maximum(g.values, EPS), "s:", ms=4, color=colors[m],
                    label=f"{m} default")
        ax.set_yscale("log")
        ax.set_xlabel("view elevation (deg; 90 = straight down)")
        ax.set_ylabel(ERROR_METRICS[metric])
        ax.invert_xaxis()
        ax.grid(alpha=0.3, which="both")
    legend_if_any(axes[0][0])
    fig.tight_layout()
    path = out / "error_vs_elevation.png"
    savefig(fig, path)
    return path


@dataclass(frozen=True)
class StripCase:
    kind: str  # "silhouette", "occlusion", "shadow"
    scene: str
    view: str
    light: str | None
    method: str
    value: float


def pick_strip_cases(df, method: str = "pom", steps: int = 8) -> list[StripCase]:
    """The settings where ``method`` at ``steps`` shows each kind of error the most."""
    sub = df[(df["method"] == method) & (df["steps"] == steps)]
    cases = []
    for kind, metric in (("silhouette", "sil_1miou"), ("occlusion", "uv_err_p95"),
                         ("shadow", "shadow_mad")):
        s = sub[sub[metric].notna()]
        if s.empty:
            continue
        r = s.loc[s[metric].idxmax()]
        cases.append(StripCase(kind, r["scene"], r["view"],
                               None if r["light"] is None or r["light"] != r["light"] else r["light"],
                               method, float(r[metric])))
    return cases


def fig_strip(case: StripCase, preset, cache: Cache, out: Path,
              steps: tuple[int, ...] = STRIP_STEPS) -> Path:
    """Truth | method | error heat map at a few step counts for one setting."""
    import matplotlib.pyplot as plt

    from study.core import drive, metrics
    from study.core.buffers import exposure as buffers_exposure
    from study.core.buffers import picture

    look = "visibility" if case.kind == "shadow" else "shaded"

    scene = next(s for s in preset.load_scenes() if s.name == case.scene)
    setting = next(st for st in drive.settings_of(scene, preset.truth_spp, preset.shadow_rays,
                                                  preset.mesh_refine)
                   if st.view.name == case.view and (st.light.name if st.light else None)
                   == case.light)
    truth = drive.truth_of(setting, cache)
    depth_shape = drive.depth_map(scene, cache).shape
    fig, axes = plt.subplots(len(steps), 3, figsize=(8.4, 2.9 * len(steps)), squeeze=False)
    exposure = buffers_exposure(truth.buffers)  # one exposure for the whole strip
    for r, n in enumerate(steps):
        params = {"steps": n}
        if setting.shadows:
            params["shadow_steps"] = n
        bufs, _ = drive.render_pom(setting, case.method, params, cache)
        errs = metrics.error_images(truth.buffers, bufs, depth_shape)
        for c, (img, title) in enumerate((
            (picture(truth.buffers, look, exposure), "truth (Mitsuba)"),
            (picture(bufs, look, exposure), f"{case.method}, {n} steps"),
        )):
            axes[r][c].imshow(img)
            axes[r][c].set_title(title, fontsize=9)
        ax = axes[r][2]
        if case.kind == "silhouette":
            ax.imshow(metrics.SILHOUETTE_COLORS[errs["silhouette"].astype(int)])
            ax.set_title("red: false surface, blue: hole", fontsize=9)
        elif case.kind == "shadow" and "shadow_err" in errs:
            im = ax.imshow(errs["shadow_err"], cmap="magma", vmin=0, vmax=1)
            ax.set_title("|visibility difference|", fontsize=9)
            fig.colorbar(im, ax=ax, fraction=0.046)
        else:
            im = ax.imshow(np.minimum(errs["uv_err"], 8), cmap="magma", vmin=0, vmax=8)
            ax.set_title("UV error (texels, clipped at 8)", fontsize=9)
            fig.colorbar(im, ax=ax, fraction=0.046)
        for a in axes[r]:
            a.set_xticks([])
            a.set_yticks([])
    fig.suptitle(f"{case.kind}: {case.scene} / {case.view}"
                 f"{' / ' + case.light if case.light else ''}", fontsize=10)
    path = out / f"strip_{case.kind}.png"
    savefig(fig, path)
    return path


# -- tables ------------------------------------------------------------------------------


def table_steps_needed(df, threshold: float) -> tuple[list[str], list[list[Any]]]:
    """Fewest swept steps at which a method's p95 UV error is <= threshold in *every*
    setting at that elevation (worst case over scenes, azimuths and lights)."""
    elevations = sorted(df["elevation"].unique(), reverse=True)
    header = ["method"] + [f"{e:g} deg" for e in elevations]
    rows = []
    for m in step_methods(df):
        row: list[Any] = [m]
        for el in elevations:
            sub = df[(df["method"] == m) & (df["elevation"] == el) & df["steps"].notna()]
            worst = sub.groupby("steps")["uv_err_p95"].max()
            ok = worst[worst <= threshold]
            row.append(int(ok.index.min()) if len(ok) else f"> {int(worst.index.max())}")
        rows.append(row)
    return header, rows


def steps_needed(df, method: str, elevation: float, threshold: float) -> int | None:
    sub = df[(df["method"] == method) & (df["elevation"] == elevation) & df["steps"].notna()]
    worst = sub.groupby("steps")["uv_err_p95"].max()
    ok = worst[worst <= threshold]
    return int(ok.index.min()) if len(ok) else None


# -- words -------------------------------------------------------------------------------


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


def _silhouette_findings(df, max_steps: int) -> list[str]:
    """Per elevation at ``max_steps``: silhouettes that match the truth, or their mean
    holes and false-surface pixels and which of the two dominates."""
    out = []
    top = df[(df["steps"] == max_steps)]
    g = top.groupby("elevation")[["sil_1miou", "sil_hole_px", "sil_false_px"]].mean()
    for el, r in g.sort_index(ascending=False).iterrows():
        if r["sil_hole_px"] + r["sil_false_px"] < 1:
            out.append(f"**Silhouettes at {el:g} deg** with {max_steps} steps match the "
                       "truth (less than one wrong pixel per view on average).")
            continue
        worse = "holes (the truth sees relief entering through the patch's side, which "
        worse += "the flat quad never rasterizes)" if r["sil_hole_px"] >= r["sil_false_px"] \
            else "false surface (POM keeps fragments whose ray the truth sees leave)"
        out.append(f"**Silhouettes at {el:g} deg** with {max_steps} steps: 1 - IoU "
                   f"{fmt(r['sil_1miou'])}, {fmt(r['sil_hole_px'])} hole and "
                   f"{fmt(r['sil_false_px'])} false-surface pixels per view on average, "
                   f"mostly {worse}; more steps do not remove them.")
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


def findings(df, front) -> list[str]:
    """Sentences answering the study's question, each computed from the table."""
    methods = step_methods(df)
    max_steps = int(df["steps"].max()) if df["steps"].notna().any() else None
    out = _steps_findings(df, methods, max_steps)
    out += _baseline_findings(df)
    if max_steps:
        out += _silhouette_findings(df, max_steps)
    out += _shadow_findings(df)
    if front:
        out.append("**Pareto frontier** (mean p95 UV error against fetches): "
                   + ", ".join(f"{lab} ({fmt(c)} fetches, {fmt(e)} texels)" for c, e, lab in front)
                   + ".")
    out += _default_findings(df)
    return out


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
    for m in [m for m in STEP_METHOD_ORDER if m in set(sub["method"])]:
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


HEIGHT_NORMAL_POM = Path(__file__).with_name("pom_height_normal.glsl")


def method_normal_cost(preset, cache: Cache, steps: int = 256) -> str | None:
    """What a method's own normal costs: pom with the frame's exact normal (surfaceNormal)
    against the same pom with the one-texel central difference (heightNormal, as its
    METHOD_NORMAL: ``pom_height_normal.glsl`` beside this file), rendered here through
    :mod:`study.core.drive` on the preset's patch scenes and hard lights at ``steps`` view
    and shadow steps. One sentence with the mean hard-shadow disagreement (and its
    terminator part) and PSNR of each, or None where the preset has no hard light."""
    from study.core import drive
    from study.experiments.sweep import select_scenes

    rows: dict[str, list[dict[str, Any]]] = {"exact": [], "central": []}
    for scene in select_scenes(preset):
        for setting in drive.settings_of(scene, preset.truth_spp, preset.shadow_rays,
                                         preset.mesh_refine):
            if not setting.shadows or setting.light.angular_radius != 0:
                continue
            truth = drive.truth_of(setting, cache)
            for key, method in (("exact", "pom"), ("central", HEIGHT_NORMAL_POM)):
                bufs, _ = drive.render_pom(setting, method,
                                           {"steps": steps, "shadow_steps": steps}, cache)
                rows[key].append(drive.score(setting, truth, bufs, cache))
    if not rows["exact"]:
        return None

    def mean(key: str, col: str) -> float:
        vals = [r[col] for r in rows[key] if r.get(col) is not None]
        return float(np.mean(vals)) if vals else float("nan")

    def part(key: str) -> str:
        return (f"{100 * mean(key, 'shadow_disagree'):.2f}% of pixels disagree on hard "
                f"shadow (terminator {100 * mean(key, 'shadow_term_disagree'):.2f}%), PSNR "
                f"{mean(key, 'psnr'):.2f} dB")

    return (f"**What a method's own normal costs** (pom at {steps} steps, mean over "
            f"{len(rows['exact'])} hard-light settings): with the surface's exact normal "
            f"{part('exact')}; with the one-texel central-difference normal (heightNormal "
            f"as its METHOD_NORMAL, `study/report/{HEIGHT_NORMAL_POM.name}`) "
            f"{part('central')}. The smeared normal turns flat tops beside a wall away "
            "from the light, so they are never marched (the terminator part).")


# -- the report --------------------------------------------------------------------------


def _section_findings(doc: Doc, df, preset, cache: Cache, figs: Path) -> Path:
    """The "Findings" bullets (with the shadow breakdown and what a method's own normal
    costs); returns the error-against-cost figure, drawn first for its Pareto front."""
    path, front = fig_error_vs_cost(df, figs)
    doc.h(2, "Findings")
    words = findings(df, front)
    breakdown = shadow_breakdown(df)
    if breakdown:
        words.append(breakdown)
    normal_cost = method_normal_cost(preset, cache)
    if normal_cost:
        words.append(normal_cost)
    doc.bullets(words)
    return path


def _section_error_figures(doc: Doc, df, figs: Path, floor, cost_fig: Path, report_dir: Path,
                           rep_cmd: str) -> None:
    """The three figure sections: error against step count, against cost, against view
    elevation."""
    doc.h(2, "Error against step count")
    doc.figure(str(fig_error_vs_steps(df, figs, floor).relative_to(report_dir)),
               "Silhouette, occlusion (UV) and shadow error against steps, per elevation; "
               "dashed lines: methods without a search; grey band: the measured shadow floor "
               "(the truth against an exact shadow ray). Shadow error counts only pixels whose "
               "UV is within a texel of the truth's, so for the methods without a search it "
               "covers little more than the top of the relief and is not comparable. The hard "
               "shadows' disagreement is split into occlusion (both renderers face the light; "
               "does the light ray escape?) and terminator (they disagree on facing it): the "
               "first converges with the light march, the second is set by the normals.",
               rep_cmd)
    doc.h(2, "Error against cost")
    doc.figure(str(cost_fig.relative_to(report_dir)),
               "p95 UV error against height fetches per pixel (deterministic) and wall frame "
               "time (llvmpipe, noisy), with the Pareto frontier.", rep_cmd)
    doc.h(2, "Error against view elevation")
    doc.figure(str(fig_error_vs_elevation(df, figs).relative_to(report_dir)),
               "Error against elevation at 16 steps, down to grazing.", rep_cmd)


def _section_steps_and_strips(doc: Doc, df, preset, cache: Cache, figs: Path,
                              report_dir: Path, rep_cmd: str) -> None:
    """The "Steps needed" section (one table per UV threshold) and "What the errors look like" (the
    error strips of the settings where POM at 8 steps shows each kind of error most)."""
    doc.h(2, "Steps needed")
    for th in THRESHOLDS:
        header, rows = table_steps_needed(df, th)
        doc.p(f"Fewest steps with p95 UV error <= {th:g} texel in every setting at that "
              "elevation (worst case over scenes, azimuths, lights):")
        doc.table(header, rows)

    doc.h(2, "What the errors look like")
    for case in pick_strip_cases(df):
        try:
            p = fig_strip(case, preset, cache, figs)
        except (StopIteration, KeyError):
            continue
        doc.figure(str(p.relative_to(report_dir)),
                   f"{case.kind}: the setting where POM at 8 steps shows it most "
                   f"({case.scene}, {case.view}); rows: {', '.join(map(str, STRIP_STEPS))} steps.",
                   rep_cmd)


def _section_floor(doc: Doc, floor) -> None:
    """The "The reference floor" section: how well the truth mesh, the surface function and GL agree,
    and the table of it per setting (nothing but the heading without a floor table)."""
    doc.h(2, "The reference floor")
    if floor is not None and len(floor):
        doc.p("How well the references agree with the surface function and with each other: "
              f"the truth mesh deviates from the bilinear surface by at most "
              f"{fmt(floor['mesh_floor_max'].max())} depth units (mean "
              f"{fmt(floor['mesh_floor_mean'].mean())}); the same mesh drawn as GL geometry "
              f"disagrees with Mitsuba's coverage on at most "
              f"{int(floor['gl_mesh_coverage_mismatch'].max())} pixels of a view "
              f"(p95 UV difference at most {fmt(floor['gl_mesh_uv_p95'].max())} texels). "
              "Errors below these are not resolved by this study.")
        doc.table(["scene", "view", "light", "faces", "mesh floor max", "mesh floor mean",
                   "truth px", "GL mesh mismatch px", "GL mesh UV p95"],
                  [[r["scene"], r["view"], r["light"], int(r["mesh_faces"]),
                    r["mesh_floor_max"], r["mesh_floor_mean"], int(r["truth_covered_px"]),
                    int(r["gl_mesh_coverage_mismatch"]), r["gl_mesh_uv_p95"]]
                   for _, r in floor.iterrows()])


def _section_environment(doc: Doc, df, run: dict, results_dir: Path) -> None:
    """The "Environment" section: Mitsuba variant, GL renderer, commit, versions, the run's counts and
    stage timings, where the results are."""
    doc.h(2, "Environment")
    versions = run.get("versions", {})
    doc.bullets([
        f"Mitsuba variant: `{run.get('mitsuba_variant', df['mitsuba_variant'].iloc[0])}` "
        f"({run.get('variant_reason', '')})",
        f"GL renderer: `{run.get('gl_renderer', df['gl_renderer'].iloc[0])}` (frame times on "
        "llvmpipe are CPU times, useful only as ratios; GPU timer queries are recorded only "
        "where they mean something)",
        f"git commit `{run.get('git_commit')}`, pom-study {run.get('package_version')}",
        "versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()),
        f"run: {run.get('renders_done', '?')} renders done, {run.get('rows_from_cache', '?')} "
        f"rows from the cache, {run.get('seconds_total', '?')} s; stages (s): "
        + ", ".join(f"{k} {v}" for k, v in run.get("seconds_by_stage", {}).items()),
        f"results: `{results_dir}/results.parquet`, `results.csv`, `floor.csv`, `run.json`",
    ])


def write_report(results_dir: Path, report_dir: Path, cache: Cache | None = None,
                 preset_name: str | None = None, run_info: dict | None = None) -> Path:
    """Write ``report_dir/index.md``, ``index.html`` and ``figures/`` from the results.

    ``run_info`` (the run's options, versions and timings) defaults to ``run.json``."""
    import matplotlib

    matplotlib.use("Agg")
    from study.core.scene import load_preset

    df, floor, run = load_results(results_dir)
    df, df_curved = split_surfaces(df)
    run = run_info or run
    preset = load_preset(preset_name or run.get("preset_path") or results_dir.name)
    preset_name = preset.name
    cache = cache or Cache()
    figs = report_dir / "figures"
    figs.mkdir(parents=True, exist_ok=True)
    run_cmd = f"pom-study run --preset {preset_name}"
    rep_cmd = f"pom-study report --preset {preset_name}"

    doc = Doc()
    doc.h(1, "How many steps does parallax occlusion mapping need?")
    doc.p(f"Preset `{preset_name}`: {df['scene'].nunique()} scenes, "
          f"{df.groupby(['scene', 'view', 'light'], dropna=False).ngroups} settings "
          f"(scene x view x light), {len(df)} renders, view elevations "
          f"{', '.join(f'{e:g}' for e in sorted(df['elevation'].unique(), reverse=True))} deg. "
          "Every render is compared per pixel with a Mitsuba 3 ray trace of the same "
          "heightfield displaced into a mesh by pymeshlab, from the same camera. "
          f"Made by `{run_cmd}`; this page by `{rep_cmd}`.")
    cost_fig = _section_findings(doc, df, preset, cache, figs)
    _section_error_figures(doc, df, figs, floor, cost_fig, report_dir, rep_cmd)
    _section_steps_and_strips(doc, df, preset, cache, figs, report_dir, rep_cmd)
    _section_floor(doc, floor)
    section_curved(doc, df_curved, results_dir, report_dir, rep_cmd)
    stress_section(doc, results_dir)
    section_performance(doc, results_dir, report_dir)
    _section_environment(doc, df, run, results_dir)

    report_dir.mkdir(parents=True, exist_ok=True)
    md = report_dir / "index.md"
    write_text_atomic(md, doc.markdown())
    write_text_atomic(report_dir / "index.html", doc.html("pom-study report"))
    print(f"wrote {md} and {report_dir / 'index.html'}")
    return md


# -- curved surfaces (issue 9, docs/curved.md) ------------------------------------------


def split_surfaces(df):
    """(patch rows, curved-surface rows) of the results table; every section but "Curved
    surfaces" reads the patch rows (a table without a ``surface`` column is all patch)."""
    if "surface" not in df.columns:
        return df, df.iloc[0:0]
    patch = df["surface"].fillna("patch") == "patch"
    return df[patch].reset_index(drop=True), df[~patch].reset_index(drop=True)


def load_angles(results_dir: Path):
    """The per-angle table of the curved renders (``angles.parquet``), or None."""
    import pandas as pd

    pq = Path(results_dir) / "angles.parquet"
    return _read_table(pq, pd.read_parquet) if pq.exists() else None


def curved_best(angles):
    """Each method's rows at its largest step count (methods without steps as they are):
    the configuration the curved figures and the finding compare."""
    import pandas as pd

    parts = []
    for _, g in angles.groupby("method"):
        if g["steps"].notna().any():
            g = g[g["steps"] == g["steps"].max()]
        parts.append(g)
    return pd.concat(parts) if parts else angles


def _curved_order(methods) -> list[str]:
    order = [*BASELINES, *STEP_METHOD_ORDER, "relaxed_cone", "quadtree", "pom_curved"]
    present = list(dict.fromkeys(methods))
    return [m for m in order if m in present] + sorted(m for m in present if m not in order)


def _angle_curves(g, value: str):
    """(bin centers, per-bin value): pixel counts summed over views, UV errors averaged over
    views weighted by the pixels both cover."""
    g = g.assign(center=0.5 * (g["angle_lo"] + g["angle_hi"]))
    if value.endswith("_px"):
        v = g.groupby("center")[value].sum()
    else:
        w = (g["pixels"] - g["hole_px"]).where(g[value].notna(), 0)
        v = (g[value].fillna(0) * w).groupby(g["center"]).sum() / w.groupby(g["center"]).sum()
    return v.index.to_numpy(float), v.to_numpy(float)


def fig_curved_silhouette_vs_angle(angles, out: Path) -> Path:
    """False-surface and hole pixels along the outline per view-angle bin, one curve per
    method at its largest step count (``pom_curved`` among them), one column per surface
    kind, summed over its views."""
    import matplotlib.pyplot as plt

    best = curved_best(angles)
    kinds = sorted(best["surface"].unique())
    methods = _curved_order(best["method"].unique())
    colors = method_colors(methods)
    fig, axes = plt.subplots(2, len(kinds), squeeze=False, figsize=(4.6 * len(kinds), 6.0),
                             sharex=True)
    for c, kind in enumerate(kinds):
        for r, (col, label) in enumerate((("false_px", "false-surface pixels"),
                                          ("hole_px", "hole pixels"))):
            ax = axes[r][c]
            for m in methods:
                g = best[(best["surface"] == kind) & (best["method"] == m)]
                if len(g):
                    x, y = _angle_curves(g, col)
                    ax.plot(x, np.maximum(y, 0.5), "o-" if m != "pom_curved" else "s-",
                            ms=3, lw=2.0 if m == "pom_curved" else 1.0, color=colors[m],
                            label=m)
            ax.set_yscale("log")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3, which="both")
            if r == 0:
                ax.set_title(kind)
            else:
                ax.set_xlabel("angle between view and surface normal (deg)")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=min(len(labels), 8),
               bbox_to_anchor=(0.5, 1.05))
    path = out / "curved_silhouette_vs_angle.png"
    savefig(fig, path)
    return path


def fig_curved_parallax_vs_angle(angles, out: Path) -> Path:
    """Mean UV error (texels) per view-angle bin on each curved surface, one curve per
    method at its largest step count, and dashed the same method on the flat patch at the
    bin's center angle (the same map and volume depth in texels)."""
    import matplotlib.pyplot as plt

    best = curved_best(angles)
    kinds = sorted(best["surface"].unique())
    methods = _curved_order(best["method"].unique())
    colors = method_colors(methods)
    fig, axes = plt.subplots(1, len(kinds), squeeze=False, figsize=(4.6 * len(kinds), 3.8))
    for c, kind in enumerate(kinds):
        ax = axes[0][c]
        for m in methods:
            g = best[(best["surface"] == kind) & (best["method"] == m)]
            if not len(g):
                continue
            x, y = _angle_curves(g, "uv_err_mean")
            ax.plot(x, np.maximum(y, EPS), "s-" if m == "pom_curved" else "o-", ms=3,
                    lw=2.0 if m == "pom_curved" else 1.0, color=colors[m], label=m)
            if m != "pom_curved":
                xf, yf = _angle_curves(g, "flat_uv_err_mean")
                ax.plot(xf, np.maximum(yf, EPS), "--", lw=0.8, color=colors[m])
        ax.set_yscale("log")
        ax.set_title(f"{kind} (dashed: the flat patch)")
        ax.set_xlabel("angle between view and surface normal (deg)")
        ax.set_ylabel("mean UV error (texels)")
        ax.grid(alpha=0.3, which="both")
    legend_if_any(axes[0][0])
    fig.tight_layout()
    path = out / "curved_parallax_vs_angle.png"
    savefig(fig, path)
    return path


def curved_findings(angles) -> list[str]:
    """One sentence per method: how much of its mean UV error on the curved surfaces (all
    their views, pixels both cover, at its largest step count) the flat patch does not
    have at the same angles, i.e. comes from the flat-tangent-plane assumption."""
    best = curved_best(angles)
    out = []
    pom_err = None
    for m in _curved_order(best["method"].unique()):
        g = best[(best["method"] == m) & best["uv_err_mean"].notna()
                 & best["flat_uv_err_mean"].notna()]
        w = g["pixels"] - g["hole_px"]
        if not len(g) or w.sum() == 0:
            continue
        curved_err = float((g["uv_err_mean"] * w).sum() / w.sum())
        flat_err = float((g["flat_uv_err_mean"] * w).sum() / w.sum())
        steps = g["steps"].dropna()
        label = f"{m} {int(steps.max())}" if len(steps) else m
        share = max(0.0, 1.0 - flat_err / curved_err) if curved_err > 0 else 0.0
        outline = (f"; along the outlines {int(best.loc[best['method'] == m, 'false_px'].sum())}"
                   f" false-surface and {int(best.loc[best['method'] == m, 'hole_px'].sum())} "
                   "hole pixels")
        if m == "pom":
            pom_err = curved_err
        if m == "pom_curved":
            vs_pom = ("" if not pom_err else f", {100 * (1 - curved_err / pom_err):.0f}% "
                      "less than `pom`'s")
            out.append(f"`{label}` (bends the ray with the curvature): mean UV error "
                       f"{fmt(curved_err)} texels on the curved surfaces{vs_pom}; the flat "
                       f"patch's {fmt(flat_err)} at the same angles is what is left to gain"
                       f"{outline}.")
        else:
            out.append(f"`{label}`: mean UV error {fmt(curved_err)} texels on the curved "
                       f"surfaces, {fmt(flat_err)} on the flat patch at the same angles: "
                       f"**{100 * share:.0f}%** of its error comes from the flat-tangent-plane "
                       f"assumption{outline}.")
    return out


def section_curved(doc: Doc, df_curved, results_dir: Path, report_dir: Path,
                   command: str) -> None:
    """The "Curved surfaces" section from the curved rows of the results table and the
    per-angle table ``angles.parquet`` (made by ``pom-study run``); a note otherwise."""
    doc.h(2, "Curved surfaces")
    angles = load_angles(results_dir)
    if df_curved is None or not len(df_curved) or angles is None or not len(angles):
        doc.p("No curved scenes in this preset (a scene's `[surface]` table, "
              "`docs/curved.md`).")
        return
    figs = Path(report_dir) / "figures"
    kinds = sorted(df_curved["surface"].unique())
    scenes = sorted(df_curved["scene"].unique())
    doc.p(f"{len(df_curved)} renders of {len(scenes)} curved scenes ({', '.join(scenes)}; "
          f"surfaces: {', '.join(kinds)}) on {df_curved.groupby(['scene', 'view']).ngroups} "
          "views, each against a Mitsuba trace of the surface displaced inward along its "
          "normal by pymeshlab. Pixels are binned by the angle between the direction to the "
          "eye and the base surface's normal at the truth's point (false-surface pixels, "
          "which have none, at POM's own point). The flat patch beside them: the same map, "
          "method and steps on the patch seen at each bin's center angle, with the volume as "
          "many texels deep. Each method at its largest step count here. Tables "
          f"`{Path(results_dir) / 'angles.csv'}` and `results.csv` (rows with `surface` "
          "other than `patch`).")
    doc.bullets(curved_findings(angles))
    doc.figure(str(fig_curved_silhouette_vs_angle(angles, figs).relative_to(report_dir)),
               "Silhouette error along the outline against the view angle: false-surface "
               "pixels (POM covers, the truth does not) and holes, summed over each "
               "surface's views; squares: the curvature-bending POM variant.", command)
    doc.figure(str(fig_curved_parallax_vs_angle(angles, figs).relative_to(report_dir)),
               "Parallax error (mean UV error in texels, pixels both cover) against the view "
               "angle; dashed: the same method on the flat patch at that angle, so the gap "
               "is the flat-tangent-plane assumption's.", command)
    cols = ["scene", "view", "method", "steps", "sil_false_px", "sil_hole_px", "uv_err_mean",
            "uv_err_p95", "uv_err_world_mean", "fetches_mean"]
    best = curved_best(df_curved)
    doc.p("Per view, each method at its largest step count (UV error in texels and in world "
          "units with the local texel size):")
    doc.table(cols, [[None if _is_na(r[c]) else r[c] for c in cols]
                     for _, r in best.sort_values(["scene", "view", "method"]).iterrows()])


def _is_na(v: Any) -> bool:
    import pandas as pd

    return not isinstance(v, str) and bool(pd.isna(v))


def stress_section(doc: Doc, results_dir: Path) -> None:
    """The numerical stress test's section, from ``<results root>/stress/stress.csv`` (made by
    ``pom-study stress``) when it exists; nothing otherwise."""
    from study.experiments import stress

    df = stress.load_table(Path(results_dir).parent / "stress")
    if df is None or not len(df):
        doc.h(2, "Numerical stress test")
        doc.p("Not run with these results: `pom-study stress` writes the table this section "
              "is made from.")
        return
    failing = int((~df["ok"].astype(bool)).sum())
    skipped = int(stress.skipped_rows(df).sum())
    doc.h(2, "Numerical stress test")
    doc.p(f"{len(df) - skipped} renders ({skipped} skipped) of {df['method'].nunique()} "
          f"methods over {df['case'].nunique()} "
          "cases that push one input at a time to its edge: views down to "
          f"{df['elevation'].min():g} deg, depth scales {df['depth_scale'].min():g} to "
          f"{df['depth_scale'].max():g}, up to {int(df['steps'].max())} steps, maps from "
          f"{int(df['map_h'].min())} x {int(df['map_w'].min())} to {int(df['map_h'].max())} x "
          f"{int(df['map_w'].max())}, UVs translated by up to {df['uv_offset'].abs().max():g}, "
          f"half-float heights and targets. {failing} renders fail a check"
          + (": " + ", ".join(f"{k} ({v})" for k, v in stress.failure_kinds(df).items())
             if failing else "") + ". Checks: no NaN or Inf anywhere, covered UVs inside the "
          "patch and on the ray's footprint, error against the exact hit not growing with "
          "steps, translated and half-float renders agreeing with their float32 twins "
          "(`docs/stability.md`). Made by `pom-study stress`; table "
          f"`{Path(results_dir).parent / 'stress' / 'stress.csv'}`.")
    header, rows = stress.summary_table(df)
    doc.table(header, rows)


def _perf_intro(doc: Doc, df, info: dict[str, Any], cmd: str, bench_dir: Path, figs: Path,
                report_dir: Path) -> None:
    """The performance section's heading, what was timed and how, and its two error
    against cost figures (frame time, view-ray fetches)."""
    from study.report import bench_figures

    doc.h(2, "Performance")
    doc.p(f"{len(df)} renders: {df['method'].nunique()} methods at their step counts on "
          f"{df.groupby(['scene', 'view', 'light'], dropna=False).ngroups} settings of "
          f"{df['scene'].nunique()} scenes at {int(df['size'].iloc[0])} px, each timed as the "
          f"median of {int(df['repeats'].iloc[0])} frames (wall clock around the draw and "
          f"`ctx.finish()`, GL renderer `{df['gl_renderer'].iloc[0]}`"
          + ("" if info.get("timer_queries_meaningful") else
             "; a software rasterizer, so times are CPU times, useful as ratios")
          + f"). Made by `{cmd}`; table `{bench_dir / 'bench.csv'}`.")
    for cost, caption in (("wall_ms", "p95 UV error against frame time"),
                          ("fetches_view_mean", "p95 UV error against view-ray fetches")):
        path = bench_figures.fig_bench_error_vs_cost(df, figs, cost)
        doc.figure(str(path.relative_to(report_dir)),
                   f"{caption}, one curve per method over its step counts (mean over "
                   "settings); stars: a method's own default.", cmd)


def _perf_fetch_ratios(doc: Doc, ratios: list[dict[str, Any]], th: float, info: dict[str, Any],
                       cmd: str, bench_dir: Path, figs: Path, report_dir: Path) -> None:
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
          f" (table `{bench_dir / 'ratio.csv'}`; relaxed_cone only on maps of at most "
          f"{bench.CONE_MAX_RESOLUTION}^2, where its cone map takes minutes to build).")
    doc.p(_fetch_ratio_finding(ratios))
    path = bench_figures.fig_fetch_ratio(ratios, figs)
    doc.figure(str(path.relative_to(report_dir)),
               "Fetch ratio to POM against elevation, one line per method and map "
               "resolution; hollow markers: POM reaches the accuracy at no step count, so "
               "the ratio is below the point; shaded: the goal.", cmd)
    doc.table(["map", "elevation", "method", "steps", "fetches", "POM steps",
               "POM fetches", "fetch ratio", "frame-time ratio",
               f"goal (<= {bench.GOAL_ELEVATION:g} deg)"],
              [[r.get("resolution") or "", r["elevation"], r["method"],
                _steps_cell(r["steps"], r["fetches_view_mean"]), r["fetches_view_mean"],
                _steps_cell(r["pom_steps"], r["pom_fetches_view_mean"])
                or ("none passes" if r.get("fetch_ratio_bound") is not None else ""),
                r["pom_fetches_view_mean"],
                r["fetch_ratio"] if r["fetch_ratio"] is not None else (
                    f"< {fmt(r['fetch_ratio_bound'])}"
                    if r.get("fetch_ratio_bound") is not None else None),
                r["wall_ratio"],
                "" if r["goal_met"] is None else ("met" if r["goal_met"] else "not met")]
               for r in ratios])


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


def _perf_rates_and_timings(doc: Doc, info: dict[str, Any]) -> None:
    """GL renders per second per method, then the truth's seconds per view and the study
    runs' timings by stage, where bench.json has them."""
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
        lines.append(f"study {r['run']} (`{r['command']}`): {fmt(r['seconds_total'])} s, "
                     f"{r['renders_done']} renders, {r['rows_from_cache']} rows from the "
                     f"cache; by stage (s): {stages}")
    if lines:
        doc.bullets(lines)


def section_performance(doc: Doc, results_dir: Path, report_dir: Path) -> None:
    """The performance section, from ``<results root>/bench/bench.csv`` and ``bench.json``
    (made by ``pom-study bench``) when they exist; nothing otherwise. Its two figures are
    drawn here from bench.csv (``study.report.bench_figures``)."""
    import pandas as pd

    from study.experiments import bench

    bench_dir = Path(results_dir).parent / "bench"
    df = bench.load_table(bench_dir)
    if df is None or not len(df):
        doc.h(2, "Performance")
        doc.p("Not run with these results: `pom-study bench` (or `make bench`) writes the "
              "table this section is made from.")
        return
    info = json.loads((bench_dir / "bench.json").read_text()) if (
        bench_dir / "bench.json").exists() else {}
    cmd = info.get("command") or "pom-study bench"
    figs = Path(report_dir) / "figures"
    _perf_intro(doc, df, info, cmd, bench_dir, figs, report_dir)
    ratios = info.get("fetch_ratios") or bench.fetch_ratios(df, info.get("threshold", 0.5))
    th = info.get("threshold", 0.5)
    if ratios:
        _perf_fetch_ratios(doc, ratios, th, info, cmd, bench_dir, figs, report_dir)
    ratio_df = bench.load_table(bench_dir, "ratio.csv")
    costs = info.get("scene_costs") or bench.scene_costs(
        df if ratio_df is None else pd.concat([df, ratio_df], ignore_index=True), th)
    costs = [c for c in costs if c["elevation"] <= bench.GOAL_ELEVATION]
    if costs:
        _perf_scene_costs(doc, costs)
    _perf_rates_and_timings(doc, info)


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


def main(args) -> int:
    from study.core.paths import check_name, output_dir
    from study.core.scene import load_preset

    cache = Cache(args.cache_dir, enabled=not args.no_cache)
    name = (load_preset(args.preset).name if Path(args.preset).suffix == ".toml"
            else check_name(args.preset, "--preset"))
    results = Path(output_dir(args.results, "--results")) / name
    if not (results / "results.parquet").is_file():
        raise FileNotFoundError(2, "no results table here (run `pom-study run --preset "
                                f"{args.preset}` first)", str(results / "results.parquet"))
    write_report(results, output_dir(args.report_dir, "--report-dir"), cache=cache,
                 preset_name=args.preset if Path(args.preset).suffix == ".toml" else None)
    return 0
