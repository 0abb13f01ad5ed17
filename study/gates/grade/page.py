"""The output: the feedback page (HTML, with the image strips), the terminal text, the
Gradescope results, the error line of a file that was not graded, and the page's default
folder."""

from __future__ import annotations

import html
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from study.core import drive, metrics
from study.core.cache import Cache
from study.gates.grade.measure import entry, shadow_masks
from study.gates.grade.rubric import (
    DEEP_FULL,
    FETCH_BUDGET,
    FETCH_ZERO,
    RUBRIC,
    SHADOW_FULL,
    SHADOW_ZERO,
    SIL_FULL,
    UV_FULL_P95,
)
from study.gates.grade.score import CriterionResult, Grade


def view_images(setting: drive.Setting, cache: Cache, truth, bufs) -> dict[str, np.ndarray]:
    """``view``: truth | yours (UV colors, darkened in shadow) | UV error | silhouette (the
    truth's pixels outside the patch quad, which no quad method covers, in dim blue);
    ``shadow``: truth visibility | yours | disagreement on the evaluated pixels (red
    missed, blue false; others dark gray)."""
    from study.core import buffers as buffers_mod
    from study.experiments.sweep import error_strip

    shape = drive.depth_map(setting.scene, cache).shape
    no_rad = {k: v for k, v in bufs.items() if k != "radiance"}
    t_no_rad = {k: v for k, v in truth.buffers.items() if k != "radiance"}
    strip = error_strip(t_no_rad, no_rad, shape)
    _, _, inside = entry(setting)
    w = bufs["coverage"].shape[1]
    sil = strip[:, 3 * w:]
    sil[truth.buffers["coverage"] & ~inside & ~bufs["coverage"]] = buffers_mod.rgba8(
        np.array([[[0.1, 0.2, 0.4]]]))[0, 0]
    out = {"view": strip}
    shadow_views = next(c.views for c in RUBRIC if c.name == "shadow")
    if setting.shadows and setting.view.name in shadow_views:
        err = metrics.uv_error_texels(bufs["uv"], truth.buffers["uv"], shape)
        ev, t_dark, m_dark = shadow_masks(setting, truth.buffers, bufs, err)
        diff = np.zeros((*ev.shape, 3))
        diff[truth.buffers["coverage"] & bufs["coverage"]] = 0.2
        diff[ev] = 0.45
        diff[ev & t_dark & ~m_dark] = (1.0, 0.2, 0.1)
        diff[ev & ~t_dark & m_dark] = (0.1, 0.5, 1.0)
        out["shadow"] = np.concatenate([
            buffers_mod.picture(truth.buffers, "visibility"),
            buffers_mod.picture(bufs, "visibility"), diff], axis=1)
    return out


CSS = """
body { font-family: system-ui, sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 0.6em 0; }
th, td { border-bottom: 1px solid #ddd; padding: 0.25em 0.7em; text-align: left;
         vertical-align: top; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
.total { font-size: 1.4em; font-weight: bold; }
.lost { color: #a40; }
.symptom { background: #fff4e5; border-left: 4px solid #e80; padding: 0.3em 0.7em;
           margin: 0.4em 0; }
.message { background: #fde; border-left: 4px solid #c03; padding: 0.3em 0.7em;
           white-space: pre-wrap; font-family: monospace; }
img { image-rendering: pixelated; width: 100%; max-width: 60em; display: block; }
figure { margin: 0.6em 0 1.2em 0; }
figcaption { font-size: 0.9em; color: #555; }
"""


def _e(x: Any) -> str:
    return html.escape(str(x))


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def render_html(g: Grade) -> str:
    """The feedback page: the total, the rubric table, then one section per criterion with
    its explanation, numbers, thresholds, symptoms and the images of its views."""
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>Grade: {_e(g.method)}"
             f"</title><style>{CSS}</style></head><body>",
             f"<h1>Grade of <code>{_e(g.file)}</code></h1>",
             f"<p class='total'>{g.total:g} / {g.max_total:g} points</p>",
             f"<p>Status: {_e(g.status)}. Graded by <code>pom-study grade</code> against the "
             "ray-traced truth (Mitsuba 3) of each view; the assignment and the rubric are in "
             "<code>docs/assignment.md</code>.</p>"]
    for m in g.messages:
        parts.append(f"<div class='message'>{_e(m)}</div>")
    parts.append(f"<p>{_e(includes_line(g))}</p>")
    if g.defects:
        parts.append("<p>Defect classes found (<code>docs/assignment.md</code>): "
                     + ", ".join(f"<code>{_e(d)}</code>" for d in g.defects) + "</p>")
    parts.append("<table><tr><th>criterion</th><th>points</th><th>thresholds</th></tr>")
    for c in g.criteria:
        lost = " class='num lost'" if c.points < c.max_points else " class='num'"
        parts.append(f"<tr><td><a href='#{c.name}'>{_e(c.title)}</a></td>"
                     f"<td{lost}>{c.points:g} / {c.max_points:g}</td><td>{_e(c.thresholds)}</td></tr>")
    parts.append(f"<tr><th>total</th><th class='num'>{g.total:g} / {g.max_total:g}</th><th></th>"
                 "</tr></table>")
    parts.append("<p>Images: truth | yours (UV as red/green, darkened in shadow) | UV error "
                 "(magma, 0 to 4 texels) | silhouette (gray both, red: you cover and the truth "
                 "does not, blue: the truth covers and you do not). Shadow images: truth "
                 "visibility | yours | disagreement (red: shadow missed, blue: false shadow)."
                 "</p>")
    views = {v.label: v for v in g.views}
    for c in g.criteria:
        parts.append(f"<h2 id='{c.name}'>{_e(c.title)}: {c.points:g} / {c.max_points:g}</h2>")
        parts.append(f"<p>{_e(c.explanation)}</p><p><b>Thresholds:</b> {_e(c.thresholds)}</p>")
        for s in c.symptoms:
            parts.append(f"<div class='symptom'>{_e(s)}</div>")
        if c.measured:
            parts.append(_measured_table(c.measured))
        for label in c.views:
            v = views.get(label)
            if v is None:
                continue
            kind = "shadow" if c.name == "shadow" and "shadow" in v.images else "view"
            if kind in v.images:
                parts.append(f"<figure><img src='{_e(v.images[kind])}' alt='{_e(label)}'>"
                             f"<figcaption>{_e(label)} (elevation {v.elevation:g} degrees)"
                             "</figcaption></figure>")
    prov = ", ".join(f"{k}: {v}" for k, v in g.provenance.items())
    parts.append(f"<hr><p><small>Rerun: <code>pom-study grade {_e(g.file)}</code>. {_e(prov)}. "
                 f"{g.seconds:.1f} s.</small></p></body></html>")
    return "\n".join(parts)


def _measured_table(measured: dict[str, Any]) -> str:
    scalars = {k: v for k, v in measured.items() if not isinstance(v, dict)}
    per_view = {k: v for k, v in measured.items() if isinstance(v, dict)}
    rows = []
    if per_view:
        labels = list(dict.fromkeys(lbl for d in per_view.values() for lbl in d))
        rows.append("<table><tr><th>measured</th>"
                    + "".join(f"<th>{_e(lbl)}</th>" for lbl in labels) + "</tr>")
        for k, d in per_view.items():
            rows.append(f"<tr><td>{_e(k)}</td>"
                        + "".join(f"<td class='num'>{_e(_fmt(d.get(lbl)))}</td>" for lbl in labels)
                        + "</tr>")
        rows.append("</table>")
    if scalars:
        rows.append("<table>" + "".join(f"<tr><td>{_e(k)}</td><td class='num'>{_e(_fmt(v))}"
                                        "</td></tr>" for k, v in scalars.items()) + "</table>")
    return "\n".join(rows)


def includes_line(g: Grade) -> str:
    """What the graded file included, in one sentence (the page and the text say it)."""
    from pom_gl.glsl import BUILTIN_METHOD_FOLDERS

    builtin = g.includes.get("builtin", [])
    own = g.includes.get("own", [])
    if not builtin and not own:
        return "Included files: none."
    parts = []
    if builtin:
        parts.append("built-in " + ", ".join(
            n + (" (a built-in method)" if n.startswith(BUILTIN_METHOD_FOLDERS) else "")
            for n in builtin))
    if own:
        parts.append("its own " + ", ".join(own))
    return "Included files: " + "; ".join(parts) + "."


def format_text(g: Grade) -> str:
    """The grade as a terminal table with the symptoms under it."""
    if g.status != "graded":  # no table of zeros: what went wrong is all there is to say
        lines = [f"pom-study grade {g.file}: {g.status}, 0 / {g.max_total:g} points"]
        lines.extend(f"  ! {line}" for m in g.messages for line in m.splitlines())
        return "\n".join(lines)
    lines = [f"pom-study grade {g.file}: {g.status}"]
    lines.extend(f"  ! {line}" for m in g.messages for line in m.splitlines())
    if g.includes:
        lines.append(f"  {includes_line(g)}")
    width = max(len(c.title) for c in g.criteria)
    for c in g.criteria:
        headline = "zero: see above" if c.zeroed else _headline(c)
        lines.append(f"  {c.title:<{width}}  {c.points:>5g} / {c.max_points:<3g}  {headline}")
    lines.append(f"  {'total':<{width}}  {g.total:>5g} / {g.max_total:<3g}")
    if g.defects:
        lines.append(f"defect classes found (docs/assignment.md): {', '.join(g.defects)}")
    symptoms = [(c.title, s) for c in g.criteria for s in c.symptoms]
    if symptoms and g.status == "graded":
        lines.append("what lost points:")
        lines.extend(f"  - {t}: {s}" for t, s in symptoms)
    return "\n".join(lines)


def _headline(c: CriterionResult) -> str:
    m = c.measured
    if not m:
        return ""
    if c.name == "flat":
        return "unchanged: " + ", ".join(_fmt(v) for v in m["unchanged"].values())
    if c.name.startswith("parallax"):
        return ("uv p95 " + "/".join(_fmt(v) for v in m["uv_err_p95_texels"].values())
                + f" texels (full <= {UV_FULL_P95}, zero at "
                + "/".join(_fmt(v) for v in m["zero_at_texels"].values()) + ")")
    if c.name == "depth":
        return f"deep pixels reached {_fmt(m['reached'])} (full >= {DEEP_FULL})"
    if c.name == "silhouette":
        return (f"in-patch 1-IoU {_fmt(m['error_in_patch'])} (full <= {SIL_FULL}, zero at "
                f"{_fmt(m['zero_at'])})")
    if c.name == "shadow":
        per_view = m["wrong_per_shadowed_px"] or {}
        return ("wrong per shadowed px " + "/".join(_fmt(v) for v in per_view.values())
                + f" per view (full <= {SHADOW_FULL}, zero >= {SHADOW_ZERO}; points: the "
                "views' mean)")
    return f"{_fmt(m['fetches_per_px'])} fetches/px (full <= {FETCH_BUDGET:g}, zero >= {FETCH_ZERO:g})"


def gradescope_results(g: Grade) -> dict[str, Any]:
    """The grade as the ``results.json`` a Gradescope autograder writes
    (gradescope-autograders.readthedocs.io, "Autograder Specifications"): the total
    ``score``, ``execution_time`` in seconds, an ``output`` for the whole submission (its
    status, messages, included files and the defect classes found), and one ``tests`` entry
    per rubric line, its ``name``, ``score``, ``max_score``, ``status`` (passed at full
    points) and ``output``, the feedback text the terminal table gives under it."""
    head = [f"{g.file}: {g.status}, {g.total:g} / {g.max_total:g} points"]
    head += [line for m in g.messages for line in m.splitlines()]
    if g.includes:
        head.append(includes_line(g))
    if g.defects:
        head.append("Defect classes found (docs/assignment.md): " + ", ".join(g.defects))
    tests = []
    for number, c in enumerate(g.criteria, 1):
        lines = [c.explanation, f"Thresholds: {c.thresholds}."]
        if c.zeroed:
            lines.append(f"Zero points: {c.zeroed}.")
        elif c.measured:
            lines.append(f"Measured: {_headline(c)}.")
        lines += [s for s in c.symptoms if not s.startswith("Zero points:")]
        tests.append({"name": c.title, "number": str(number), "score": float(c.points),
                      "max_score": float(c.max_points),
                      "status": "passed" if c.points >= c.max_points else "failed",
                      "output": "\n".join(lines), "output_format": "text"})
    return {"score": float(g.total), "execution_time": round(g.seconds, 1),
            "output": "\n".join(head), "output_format": "text", "tests": tests}


def error_line(g: Grade) -> str:
    """One line for a file that was not graded: the file, the status and the message, each
    once (a refusal's message already names the file and says "refused")."""
    why = " ".join(" ".join(g.messages).split()) or g.status
    if why.lower().startswith(g.status.lower() + ":"):  # "Does not compile: ..."
        why = why[len(g.status) + 1:].strip()
    names_file = any(str(f) in why for f in (g.file, Path(g.file).expanduser().resolve()))
    says_status = g.status.lower() in why.lower()
    head = "" if names_file else f"{g.file}: "
    head += "" if says_status else f"{g.status}: "
    return textwrap.shorten(head + why, 700)


def default_out(file: str) -> Path:
    """``results/grade/<name>`` for a built-in, ``results/grade/<stem>-<hash>`` for a file
    (the hash of its absolute path, so two ``method.glsl`` in different folders do not
    share a page)."""
    import hashlib
    import re

    import pom_gl
    from study.core.paths import MAX_NAME, check_name

    path = Path(str(file))
    if str(file) in pom_gl.list_methods():
        return Path("results") / "grade" / str(file)
    digest = hashlib.sha256(str(path.expanduser().resolve()).encode()).hexdigest()[:8]
    # the stem as a plain name (paths.check_name): other characters become _, no leading . or -
    stem = re.sub(r"[^A-Za-z0-9_.+-]", "_", path.stem).lstrip(".-")[:MAX_NAME - 9] or "method"
    return Path("results") / "grade" / check_name(f"{stem}-{digest}", "--out")
