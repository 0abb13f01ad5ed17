"""The report's words are computed from its tables: each claim of the abstract and of the
findings is checked against a small results table, including one where the claim is false
(the finding must then not be made)."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from study.report.document import Doc
from study.report.sections import abstract, findings


def _rows(sil_at: dict[int, float], volume_sil: float | None = None) -> tuple:
    """A results table of one scene and view at 20 deg: pom at 2, 16 and 128 steps and at
    its default, quadtree at its default; 1 - IoU per step count from ``sil_at``, holes in
    proportion. With ``volume_sil``, the same renders in the volume mode."""
    rows = []
    for steps, uv, fetches in ((2, 8.0, 3.0), (16, 0.8, 17.0), (128, 0.01, 129.0),
                               (None, 0.05, 20.0)):
        sil = sil_at.get(steps, sil_at[128])
        rows.append({"scene": "s", "view": "v", "light": "sun", "elevation": 20.0,
                     "method": "pom", "steps": steps, "params": json.dumps({"steps": steps}),
                     "uv_err_p95": uv, "fetches_mean": fetches, "sil_1miou": sil,
                     "sil_hole_px": 1000 * sil, "sil_false_px": 0.0,
                     "shadow_disagree": 0.004 if steps == 128 else 0.05, "shadow_mad": 0.01,
                     "wall_ms": 1.0})
    rows.append({"scene": "s", "view": "v", "light": "sun", "elevation": 20.0,
                 "method": "quadtree", "steps": None, "params": "{}", "uv_err_p95": 2.5e-5,
                 "fetches_mean": 18.0, "sil_1miou": sil_at[128], "sil_hole_px": 1000 * sil_at[128],
                 "sil_false_px": 0.0, "shadow_disagree": 0.003, "shadow_mad": 0.01,
                 "wall_ms": 1.0})
    df = pd.DataFrame(rows)
    df["steps"] = df["steps"].astype("Float64").astype(float)
    dv = None
    if volume_sil is not None:
        dv = df.copy()
        dv["sil_1miou"] = volume_sil
        dv["sil_hole_px"] = 1000 * volume_sil
    return df, dv


def _silhouette_sentence(df, dv=None) -> str:
    words = findings.findings(df, [], dv)
    return next(w for w in words if w.startswith("**Silhouettes at 20 deg**"))


def test_more_steps_do_not_remove_them_only_where_the_table_says_so():
    # holes that stay from 16 to 128 steps: the claim is true and made
    flat, _ = _rows({2: 0.3, 16: 0.183, 128: 0.183})
    assert "more steps do not remove them" in _silhouette_sentence(flat)
    # holes that more steps do remove: the claim is false and not made
    falling, _ = _rows({2: 0.3, 16: 0.183, 128: 0.02})
    sentence = _silhouette_sentence(falling)
    assert "do not remove" not in sentence and "0.02" in sentence


def test_the_silhouette_finding_says_what_the_volume_mode_leaves():
    # the wave-2 headline: the volume's sides remove the holes (0.183 -> 0.0004)
    df, dv = _rows({2: 0.3, 16: 0.183, 128: 0.183}, volume_sil=0.0004)
    sentence = _silhouette_sentence(df, dv)
    assert "with the height volume's sides drawn, 1 - IoU 0.0004" in sentence


def test_each_abstract_claim_carries_the_tables_number_and_a_link():
    df, dv = _rows({2: 0.3, 16: 0.183, 128: 0.183}, volume_sil=0.0004)
    floor = pd.DataFrame([{"elevation": 20.0, "mesh_floor_max": 0.05, "mesh_floor_mean": 1e-4,
                           "gl_mesh_uv_p95": 3e-5, "shadow_floor_disagree": 0.0026}])
    steps = abstract.steps_claim(df)
    # p95 <= 1 texel: pom first at 16 steps; quadtree has no swept steps (not a step method)
    assert "pom 16" in steps and "quadtree" not in steps
    cost = abstract.exact_cost_claim(df)
    assert "quadtree 2.5e-05 texels for 18 fetches" in cost and "0.05 texels for 20" in cost
    vol = abstract.volume_claim(df, dv)
    assert "from 0.183 with the flat quad to 0.0004" in vol
    shadow = abstract.shadow_claim(df, floor)
    assert "0.40% (pom)" in shadow and "at most 0.26% of a view" in shadow
    assert "at most 0.05 depth units" in abstract.floor_claim(floor)
    for claim in (steps, cost, vol, shadow):
        assert "](#@" in claim  # a link, resolved to the heading's anchor when rendered


def test_a_claim_without_its_table_is_left_out():
    df, _ = _rows({2: 0.3, 16: 0.183, 128: 0.183})
    assert abstract.volume_claim(df, None) is None
    assert abstract.floor_claim(None) is None


def test_links_resolve_to_numbered_anchors_and_a_missing_heading_fails():
    doc = Doc()
    doc.h(1, "Title")
    doc.p("See " + Doc.link("the floor", "The reference floor") + ".")
    doc.toc()
    doc.h(2, "Method")
    doc.h(3, "The reference floor")
    md, page = doc.markdown(), doc.html("Title")
    assert "[the floor](#11-the-reference-floor)" in md
    assert "## 1 Method" in md and "### 1.1 The reference floor" in md
    assert "href='#11-the-reference-floor'" in page and "id='11-the-reference-floor'" in page
    bad = Doc()
    bad.p(Doc.link("nowhere", "No such section"))
    with pytest.raises(KeyError, match="No such section"):
        bad.markdown()


def test_the_floor_claim_states_the_truths_residual_where_it_was_measured():
    floor = pd.DataFrame([{"mesh_floor_max": 0.05, "mesh_floor_mean": 1e-4,
                           "gl_mesh_uv_p95": 3e-5, "truth_hit_uv_max": 2.2e-5,
                           "truth_hit_coverage_mismatch": 1, "mesh_hit_uv_max": 22.0,
                           "mesh_hit_uv_p99": 0.15}])
    claim = abstract.floor_claim(floor)
    assert "within 2.2e-05 texels" in claim and "up to 22 texels (p99 up to 0.15)" in claim
    assert "The truth against the exact surface" in claim


def test_the_exact_searchs_residual_is_said_to_be_the_meshs_only_when_the_table_shows_it():
    df, _ = _rows({2: 0.3, 16: 0.183, 128: 0.183})
    df["uv_err_max"] = 1e-5
    df["uv_err_p99"] = 1e-5
    df["uv_frac_gt1"] = 0.0
    floor = pd.DataFrame([{"mesh_hit_uv_max": 22.0, "mesh_hit_uv_p99": 0.15,
                           "truth_hit_uv_max": 1e-5}])
    said = findings.exact_search_residual(df, floor)
    assert "within 0.01 texel on every view of 1 of 1 scenes (s)" in said
    assert "up to 22 texels" in said and "own misses" not in said
    # a quadtree that misses by a texel: that miss is named as its own
    df.loc[df["method"] == "quadtree", "uv_err_max"] = 5.02
    said = findings.exact_search_residual(df, floor)
    assert "0 of 1 scenes" in said and "Its own misses" in said and "max 5.02 texels" in said
    # a mesh as exact as the search: nothing to say about whose error it was
    floor["mesh_hit_uv_max"] = 0.005
    assert findings.exact_search_residual(df, floor) is None


def test_the_shadow_claim_names_the_exact_shadow_truth_and_the_meshs_disagreement():
    df, _ = _rows({2: 0.3, 16: 0.183, 128: 0.183})
    floor = pd.DataFrame([{"shadow_floor_disagree": 0.0, "mesh_hit_shadow_disagree": 0.0098}])
    claim = abstract.shadow_claim(df, floor)
    assert "whose hard shadows are the exact shadow ray" in claim and "0.98%" in claim
