"""The "Steps needed" section (one table per UV threshold) and "What the errors look like"
(the error strips of the settings where POM at 8 steps shows each kind of error most)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from study.report.document import Doc, Report, step_methods
from study.report.sections.findings import worst_by_steps
from study.report.style import cached_figure, savefig

THRESHOLDS = (1.0, 0.5)
STRIP_STEPS = (2, 8, 32)


def write(doc: Doc, report: Report) -> None:
    """The steps-needed tables (under the occlusion results)."""
    df = report.df
    doc.h(3, "Steps needed")
    for th in THRESHOLDS:
        header, rows = table_steps_needed(df, th)
        doc.p(f"Fewest steps with p95 UV error <= {th:g} texel in every setting at that "
              "elevation (worst case over scenes, azimuths, lights):")
        doc.table(header, rows)


def needs(report: Report) -> list:
    """The strips' pictures (:func:`strip_request` of each :func:`pick_strip_cases` case)."""
    return [strip_request(case) for case in pick_strip_cases(report.df)]


def strip_request(case: StripCase, steps: tuple[int, ...] = STRIP_STEPS):
    """What :func:`fig_strip` draws for ``case``, as a product the run makes: the setting's
    pictures and error maps at ``steps`` of the case's method
    (:class:`study.experiments.products.StepStrip`)."""
    from study.experiments.products import StepStrip

    return StepStrip(f"strip_{case.kind}", case.scene, case.view, case.light, case.method,
                     tuple(steps), "visibility" if case.kind == "shadow" else "shaded")


def write_strips(doc: Doc, report: Report) -> None:
    """One strip figure per kind of error: what the errors look like (from the pictures the
    run made, :func:`needs`; a case whose pictures are missing is left out)."""
    from study.experiments.products import product_path

    df = report.df
    doc.h(3, "What the errors look like")
    for case in pick_strip_cases(df):
        arrays = product_path(report.results_dir, strip_request(case))
        if not arrays.is_file():
            continue
        p = cached_figure(report.cache, fig_strip, case, arrays, report.figures,
                          extra=hashlib.sha256(arrays.read_bytes()).hexdigest())
        doc.figure(report.rel(p),
                   f"{case.kind}: the setting where POM at 8 steps shows it most "
                   f"({case.scene}, {case.view}); rows: {', '.join(map(str, STRIP_STEPS))} steps.",
                   report.command)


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


def fig_strip(case: StripCase, arrays: Path, out: Path,
              steps: tuple[int, ...] = STRIP_STEPS) -> Path:
    """Truth | method | error heat map at a few step counts for one setting, from its
    pictures (``arrays``: :class:`study.experiments.products.StepStrip`'s file)."""
    import matplotlib.pyplot as plt

    from study.core import metrics
    from study.experiments.products import read_step_strip

    found = read_step_strip(arrays)
    fig, axes = plt.subplots(len(steps), 3, figsize=(8.4, 2.9 * len(steps)), squeeze=False)
    for r, n in enumerate(steps):
        errs = {k: found[f"{k}_{n}"] for k in ("silhouette", "uv_err", "shadow_err")
                if f"{k}_{n}" in found}
        for c, (img, title) in enumerate((
            (found["truth"], "truth (Mitsuba)"),
            (found[f"pom_{n}"], f"{case.method}, {n} steps"),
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


def table_steps_needed(df, threshold: float) -> tuple[list[str], list[list[Any]]]:
    """Fewest swept steps at which a method's p95 UV error is <= threshold in *every*
    setting at that elevation (worst case over scenes, azimuths and lights)."""
    elevations = sorted(df["elevation"].unique(), reverse=True)
    header = ["method"] + [f"{e:g} deg" for e in elevations]
    rows = []
    for m in step_methods(df):
        row: list[Any] = [m]
        for el in elevations:
            worst = worst_by_steps(df, m, el)
            ok = worst[worst <= threshold]
            row.append(int(ok.index.min()) if len(ok) else f"> {int(worst.index.max())}")
        rows.append(row)
    return header, rows
