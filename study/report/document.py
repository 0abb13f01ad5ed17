"""The report's document model and what its sections share.

:class:`Doc` (blocks rendered to Markdown and HTML), :func:`fmt`, the results tables
(:func:`load_results`, :func:`split_surfaces`, :func:`read_table`), the method orders and
the :class:`Report` context every section's ``write(doc, report)`` reads. The sections
themselves are ``study/report/sections/`` (one module each, with its figures) and their
order is ``study.report.build.SECTIONS``; nothing here imports a section.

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

from study.core import metrics as metric_registry
from study.core.cache import Cache
from study.core.metrics import Metric
from study.report.style import EPS

STEP_METHOD_ORDER = ("steep", "pom", "relief", "secant", "contact")
BASELINES = ("flat", "bump", "normal_map", "parallax", "offset_limiting")


def error_metrics(registry: tuple[Metric, ...] | None = None) -> dict[str, str]:
    """{metric: axis label} of the error-vs-steps figure's rows: every metric of the
    registry (default :data:`study.core.metrics.METRICS`) marked ``plotted``, in order."""
    reg = metric_registry.METRICS if registry is None else registry
    return {m.name: m.label for m in reg if m.plotted}


ERROR_METRICS = error_metrics()


# -- the document model: blocks rendered to both Markdown and HTML ------------------------


@dataclass
class Doc:
    """The page as blocks, rendered to Markdown and to HTML. Headings of level 2 and 3 are
    numbered ("2", "2.1") in both, each with the anchor GitHub gives its text (:func:`slug`),
    so a link ``[text](#anchor)`` in a paragraph works in both; :meth:`toc` puts a table of
    contents of them where it is called; figures link to their full-size image."""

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

    def toc(self) -> None:
        """The table of contents (every numbered heading of the page) at this point."""
        self.blocks.append(("toc", None))

    def reproduce(self, commands: list[str]) -> None:
        """The commands that remake what the section shows, as a labelled code block."""
        self.blocks.append(("reproduce", list(dict.fromkeys(commands))))

    def headings(self) -> list[tuple[int, str, str]]:
        """(level, numbered text, anchor) of every heading; level 1 (the title) unnumbered."""
        out, counts = [], [0, 0]
        for kind, val in self.blocks:
            if kind != "h":
                continue
            level, text = val
            if level == 2:
                counts = [counts[0] + 1, 0]
                text = f"{counts[0]} {text}"
            elif level == 3:
                counts[1] += 1
                text = f"{counts[0]}.{counts[1]} {text}"
            out.append((level, text, slug(text)))
        return out

    @staticmethod
    def link(text: str, heading: str) -> str:
        """A Markdown link to the heading whose own text (without its number) is
        ``heading``; resolved to its anchor when the page is rendered, so a paragraph may
        link to a section written after it (the abstract). A heading the page does not have
        fails the rendering (KeyError)."""
        return f"[{text}](#@{heading})"

    def _resolve(self, text: str) -> str:
        """``text`` with every :meth:`link` target replaced by its heading's anchor."""
        import re

        if "(#@" not in text:
            return text
        anchors = {t.split(" ", 1)[-1] if level > 1 else t: a
                   for level, t, a in self.headings()}

        def target(m: re.Match) -> str:
            if m.group(1) not in anchors:
                raise KeyError(f"the report links to a heading it does not have: "
                               f"{m.group(1)!r}")
            return f"(#{anchors[m.group(1)]})"

        return re.sub(r"\(#@([^)]+)\)", target, text)

    def markdown(self) -> str:
        heads = iter(self.headings())
        out: list[str] = []
        for kind, val in self.blocks:
            if kind == "h":
                level, text, _ = next(heads)
                out.append("#" * level + " " + text)
            elif kind == "p":
                out.append(self._resolve(val))
            elif kind == "ul":
                out.append("\n".join(f"- {self._resolve(x)}" for x in val))
            elif kind == "fig":
                path, caption, command = val
                out.append(f"![{caption}]({path})\n\n*{caption}* Made by `{command}`.")
            elif kind == "table":
                header, rows = val
                out.append("| " + " | ".join(header) + " |\n|" + "---|" * len(header) + "\n"
                           + "\n".join("| " + " | ".join(_cell(c) for c in r) + " |" for r in rows))
            elif kind == "code":
                out.append("```\n" + val + "\n```")
            elif kind == "toc":
                out.append("**Contents**\n\n" + "\n".join(
                    "  " * (level - 2) + f"- [{text}](#{a})"
                    for level, text, a in self.headings() if level > 1))
            elif kind == "reproduce":
                out.append("Reproduce:\n\n```\n" + "\n".join(val) + "\n```")
        return "\n\n".join(out) + "\n"

    def html(self, title: str) -> str:
        out = [f"<!doctype html><html lang='en'><head><meta charset='utf-8'><title>"
               f"{html.escape(title)}</title><style>body{{font-family:sans-serif;"
               "max-width:1100px;margin:2em auto;line-height:1.45;padding:0 1em}img{max-width:"
               "100%}table{border-collapse:collapse;font-size:90%}td,th{border:1px solid #bbb;"
               "padding:2px 6px;text-align:right}figcaption{font-size:90%;color:#333}code,pre{"
               "background:#f4f4f4}nav ul{list-style:none;padding-left:1.2em}nav>ul{padding-"
               "left:0}.reproduce{font-size:90%}</style></head><body>"]
        heads = iter(self.headings())
        for kind, val in self.blocks:
            if kind == "h":
                level, text, a = next(heads)
                out.append(f"<h{level} id='{a}'>{_inline(text)}</h{level}>")
            elif kind == "p":
                out.append(f"<p>{_inline(self._resolve(val))}</p>")
            elif kind == "ul":
                out.append("<ul>" + "".join(f"<li>{_inline(self._resolve(x))}</li>"
                                            for x in val) + "</ul>")
            elif kind == "fig":
                path, caption, command = val
                src = html.escape(path)
                out.append(f"<figure id='fig-{html.escape(Path(path).stem)}'><a href='{src}'>"
                           f"<img src='{src}' alt='{html.escape(caption)}'></a>"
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
            elif kind == "toc":
                out.append("<nav><b>Contents</b>" + _toc_html(self.headings()) + "</nav>")
            elif kind == "reproduce":
                out.append("<div class='reproduce'>Reproduce:<pre>"
                           + html.escape("\n".join(val)) + "</pre></div>")
        out.append("</body></html>")
        return "\n".join(out)


def slug(text: str) -> str:
    """The anchor GitHub gives a heading: lower case, spaces to hyphens, punctuation but
    hyphens and underscores dropped ("2.1 Steps needed" -> "21-steps-needed")."""
    import re

    return re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")


def _toc_html(heads: list[tuple[int, str, str]]) -> str:
    """Nested lists of the level-2 headings and, under each, its level-3 ones."""
    out, open_sub = ["<ul>"], False
    for level, text, a in heads:
        if level == 2:
            if open_sub:
                out.append("</ul></li>")
                open_sub = False
            elif len(out) > 1:
                out.append("</li>")
            out.append(f"<li><a href='#{a}'>{_inline(text)}</a>")
        elif level == 3:
            if not open_sub:
                out.append("<ul>")
                open_sub = True
            out.append(f"<li><a href='#{a}'>{_inline(text)}</a></li>")
    out.append("</ul></li></ul>" if open_sub else ("</li></ul>" if len(out) > 1 else "</ul>"))
    return "".join(out)


def _inline(text: str) -> str:
    """Escape, then render `code` spans, **bold** and [links](target) like Markdown does."""
    import re

    t = html.escape(text, quote=False)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    t = re.sub(r"\[([^\]]+)\]\(([^)\s]+)\)", r"<a href='\2'>\1</a>", t)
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
    """``digits`` significant digits; a value of ``digits`` or more integer digits rounded to
    an integer (2360, not 2.36e+03); "n/a" for None or NaN."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    if v == 0:
        return "0"
    if abs(v) >= 10 ** digits and math.isfinite(v):
        return f"{v:.0f}"
    return f"{v:.{digits}g}"


# -- data --------------------------------------------------------------------------------


def load_results(results_dir: Path):
    import pandas as pd

    pq = results_dir / "results.parquet"
    if not pq.exists():
        raise FileNotFoundError(f"{pq}: no results table; run `pom-study run` first")
    df = read_table(pq, pd.read_parquet)
    floor_csv, run_json = results_dir / "floor.csv", results_dir / "run.json"
    floor = read_table(floor_csv, pd.read_csv) if floor_csv.exists() else None
    run = read_table(run_json, lambda p: json.loads(p.read_text())) if run_json.exists() else {}
    if not isinstance(run, dict):
        raise ValueError(f"{run_json}: expected a JSON object (the run's record); rerun "
                         "`pom-study run`")
    missing = [c for c in ("scene", "view", "method", "steps") if c not in df.columns]
    if missing:
        raise ValueError(f"{pq}: not a pom-study results table (no column {missing[0]!r}); "
                         "rerun `pom-study run`")
    return df, floor, run


def read_table(path: Path, read):
    """``read(path)``, or one clear error naming the file (a corrupt or foreign file)."""
    try:
        return read(path)
    except Exception as exc:  # noqa: BLE001 - pyarrow, pandas and json raise many kinds
        raise ValueError(f"{path}: cannot read it ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0] if str(exc) else 'unreadable'}); "
                         "rerun `pom-study run` to rewrite it") from None


def ordered(methods, order=STEP_METHOD_ORDER) -> list[str]:
    """``methods`` (each once) in the report's ``order``, then every other one sorted: an
    order list ranks methods, it never drops one."""
    present = list(dict.fromkeys(methods))
    return [m for m in order if m in present] + sorted(m for m in present if m not in order)


def step_methods(df) -> list[str]:
    return ordered(df.loc[df["steps"].notna(), "method"].unique())


def baseline_methods(df) -> list[str]:
    present = set(df.loc[df["steps"].isna() & ~df["method"].isin(step_methods(df)), "method"])
    return [m for m in BASELINES if m in present] + sorted(present - set(BASELINES))


def adaptive_rows(df):
    """Rows of a step method rendered with its own default (POM's adaptive count)."""
    return df[df["steps"].isna() & df["method"].isin(step_methods(df))]


# -- figures -----------------------------------------------------------------------------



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


def fetch_front(df) -> list[tuple[float, float, str]]:
    """The Pareto front of mean p95 UV error against mean fetches per pixel (points with
    fetches only): the findings' sentence and the error-against-cost figure's left panel."""
    return pareto_front([p for p in cost_points(df, "fetches_mean") if p[0] > 0])


def split_surfaces(df):
    """(patch rows, curved-surface rows) of the results table; every section but "Curved
    surfaces" reads the patch rows (a table without a ``surface`` column is all patch)."""
    if "surface" not in df.columns:
        return df, df.iloc[0:0]
    patch = df["surface"].fillna("patch") == "patch"
    return df[patch].reset_index(drop=True), df[~patch].reset_index(drop=True)


def split_entries(df):
    """(flat-quad rows, volume-mode rows) of the patch rows: every section but
    "Silhouettes with volume entry" reads the flat quad's (a table without an ``entry``
    column is all quad)."""
    if "entry" not in df.columns:
        return df, df.iloc[0:0]
    volume = df["entry"].fillna("quad") == "volume"
    return df[~volume].reset_index(drop=True), df[volume].reset_index(drop=True)


# -- the context every section reads -----------------------------------------------------


@dataclass(frozen=True, eq=False)
class Report:
    """What a section's ``write(doc, report)`` reads: where the results are and the report
    goes, the tables (``df``: the patch rows of results.parquet drawn with the flat quad,
    ``df_volume``: its patch rows in the volume mode, ``df_curved``: its curved-surface rows, ``floor``: floor.csv or None, ``run``: run.json or the run's own
    record), the preset, the cache and the command that makes the page. A section that
    reads only the folders (stress, performance) can be given only those."""

    results_dir: Path
    report_dir: Path
    df: Any = None
    df_curved: Any = None
    df_volume: Any = None
    floor: Any = None
    run: dict[str, Any] = field(default_factory=dict)
    preset: Any = None
    cache: Cache | None = None
    command: str = "pom-study report"

    @property
    def figures(self) -> Path:
        """``report_dir/figures``, where every section saves its figures."""
        return Path(self.report_dir) / "figures"

    def rel(self, path: Path) -> str:
        """A figure's path as the page links it (relative to ``report_dir``)."""
        return str(path.relative_to(self.report_dir))
