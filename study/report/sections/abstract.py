"""The abstract: five to eight sentences, each a claim computed from the results tables with
a link to the section whose figure or table shows it, then the table of contents. A claim
whose data the run did not make is left out, never guessed."""

from __future__ import annotations

from study.report.document import Doc, Report, fmt, step_methods
from study.report.sections.findings import steps_needed

THRESHOLD = 1.0  # texels: the p95 UV error the "steps needed" claim asks for
EXACT_METHODS = ("quadtree", "relaxed_cone")  # searches that stop at the hit, not at a step


def write(doc: Doc, report: Report) -> None:
    """The abstract's paragraph and the table of contents."""
    sentences = claims(report)
    if sentences:
        doc.p("**Abstract.** " + " ".join(sentences))
    doc.toc()


def claims(report: Report) -> list[str]:
    """The abstract's sentences, in order, each ending in its link; a claim whose table
    this run did not make is left out."""
    out = [steps_claim(report.df), exact_cost_claim(report.df),
           volume_claim(report.df, report.df_volume), shadow_claim(report.df, report.floor),
           floor_claim(report.floor)]
    return [s for s in out if s]


def steps_claim(df) -> str | None:
    """The steps each linear-search method needs per elevation for p95 UV error <= 1 texel
    in every setting (the findings' rule), largest elevation first."""
    methods = step_methods(df)
    if df is None or not len(df) or not methods:
        return None
    elevations = sorted(df["elevation"].unique(), reverse=True)
    top = int(df["steps"].max())
    per = []
    for m in methods:
        needed = [steps_needed(df, m, el, THRESHOLD) for el in elevations]
        per.append(f"{m} " + "/".join(str(n) if n else f">{top}" for n in needed))
    return (f"For a p95 UV error of at most {THRESHOLD:g} texel in every setting at "
            f"{'/'.join(f'{e:g}' for e in elevations)} deg, the step counts needed are "
            + ", ".join(per) + _see("findings", "Findings"))


def exact_cost_claim(df) -> str | None:
    """The exact searches at their defaults against POM at its default: mean p95 UV error
    and mean height fetches per pixel over every setting."""
    if df is None or not len(df):
        return None
    ad = df[df["steps"].isna()]  # every method at its own defaults
    exact = [m for m in EXACT_METHODS if m in set(ad["method"])]
    if not exact:
        return None
    parts = [f"{m} {fmt(ad[ad['method'] == m]['uv_err_p95'].mean())} texels for "
             f"{fmt(ad[ad['method'] == m]['fetches_mean'].mean())} fetches" for m in exact]
    pom = ad[ad["method"] == "pom"]
    against = (f", against POM's adaptive default at {fmt(pom['uv_err_p95'].mean())} texels "
               f"for {fmt(pom['fetches_mean'].mean())}" if len(pom) else "")
    return ("At their defaults the searches that stop at the hit reach a mean p95 UV error of "
            + " and ".join(parts) + " per pixel" + against
            + _see("error against cost", "Error against cost"))


def volume_claim(df, df_volume) -> str | None:
    """What drawing the height volume's sides removes: mean 1 - IoU of the same converged
    renders (largest step count, defaults) in both modes at the most grazing elevation the
    volume rows have."""
    if df_volume is None or not len(df_volume) or df is None or not len(df):
        return None
    from study.report.sections.volume import pairs

    both = pairs(df, df_volume)
    if not len(both):
        return None
    el = float(both["elevation"].min())
    # the converged renders: each method at its largest swept step count and its default
    top = both.groupby("method")["steps"].transform("max")
    g = both[(both["elevation"] == el) & ((both["steps"] == top) | both["steps"].isna())]
    return (f"Drawing the height volume's sides removes most silhouette holes: at {el:g} deg "
            f"1 - IoU falls from {fmt(g['sil_1miou_quad'].mean())} with the flat quad to "
            f"{fmt(g['sil_1miou_volume'].mean())}, holes from "
            f"{fmt(g['sil_hole_px_quad'].mean())} to {fmt(g['sil_hole_px_volume'].mean())} "
            "pixels per view"
            + _see("silhouettes with volume entry", "Silhouettes with volume entry"))


def shadow_claim(df, floor) -> str | None:
    """Where the hard shadows converge: the searching methods' mean disagreement at their
    largest step count beside the measured floor (the truth against the exact shadow ray)."""
    if df is None or "shadow_disagree" not in df:
        return None
    sub = df[df["shadow_disagree"].notna() & df["steps"].notna()]
    if not len(sub):
        return None
    top = int(sub["steps"].max())
    at = sub[sub["steps"] == top].groupby("method")["shadow_disagree"].mean()
    lo, hi = at.idxmin(), at.idxmax()
    text = (f"Hard self-shadows converge with the light march: at {top} steps "
            f"{100 * at.min():.2f}% ({lo}) to {100 * at.max():.2f}% ({hi}) of the compared "
            "pixels disagree with the truth on being lit")
    exact = floor is not None and "shadow_floor_disagree" in floor and \
        floor["shadow_floor_disagree"].notna().any()
    if exact and floor["shadow_floor_disagree"].max() == 0 and "mesh_hit_shadow_disagree" in floor:
        text += (", against a truth whose hard shadows are the exact shadow ray (Mitsuba's "
                 "shadow rays on the mesh disagree with it on "
                 f"{100 * floor['mesh_hit_shadow_disagree'].mean():.2f}% on average)")
    elif exact:
        text += (f", where the truth itself disagrees with an exact shadow ray on at most "
                 f"{100 * floor['shadow_floor_disagree'].max():.2f}% of a view's pixels")
    return text + _see("self-shadows", "Self-shadows")


def floor_claim(floor) -> str | None:
    """The truth's floor: against the exact reference of the bilinear surface (every pixel's
    ray walked exactly), where the run measured it (floor.csv's ``truth_hit_*``, and
    ``mesh_hit_*`` before the visible points were made exact); else how far its mesh is from
    the surface function."""
    if floor is None or not len(floor):
        return None
    if "truth_hit_uv_max" in floor and floor["truth_hit_uv_max"].notna().any():
        text = (f"The truth is exact on the heightfield, not on its mesh: against an exact "
                f"ray/bilinear reference its UV is within {fmt(floor['truth_hit_uv_max'].max())} "
                + ("texels and its coverage the same on every view"
                   if floor["truth_hit_coverage_mismatch"].max() == 0 else
                   f"texels and its coverage within "
                   f"{int(floor['truth_hit_coverage_mismatch'].max())} pixels of every view"))
        if "mesh_hit_uv_max" in floor and floor["mesh_hit_uv_max"].notna().any():
            text += (f", where Mitsuba's mesh hits alone were off by up to "
                     f"{fmt(floor['mesh_hit_uv_max'].max())} texels (p99 up to "
                     f"{fmt(floor['mesh_hit_uv_p99'].max())})")
        return text + _see("the truth against the exact surface",
                           "The truth against the exact surface")
    return (f"Below the truth's floor nothing is resolved: its mesh deviates from the bilinear "
            f"surface by at most {fmt(floor['mesh_floor_max'].max())} depth units (mean "
            f"{fmt(floor['mesh_floor_mean'].mean())}), and GL drawing the same mesh differs "
            f"from Mitsuba's UV by at most {fmt(floor['gl_mesh_uv_p95'].max())} texels (p95)"
            + _see("the reference floor", "The reference floor"))


def _see(text: str, heading: str) -> str:
    """The end of a claim: a link to the section that shows it, then the full stop."""
    return f" ({Doc.link(text, heading)})."
