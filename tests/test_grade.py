"""Grading a parallax method: built-in ordering, defects engines shipped, broken files."""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

import numpy as np
import pytest

from study.cli import main as cli_main
from study.core.cache import Cache
from study.core.paths import check_name
from study.gates import grade as grade_mod
from study.gates.grade import defects as defects_mod

FIXTURES = Path(__file__).parent / "fixtures" / "shaders"
DEFECTS = Path(__file__).parent / "defects"
STARTER = Path(__file__).parent.parent / "assignment" / "method.glsl"
BUILTINS = ("normal_map", "parallax", "steep", "pom", "relief")


@pytest.fixture(scope="session")
def cache(tmp_path_factory) -> Cache:
    """One cache for the session: the suite's truths are traced once."""
    return Cache(tmp_path_factory.mktemp("grade-cache"))


@pytest.fixture(scope="session")
def graded(cache):
    """Grades by name or fixture file, computed once per session."""
    memo: dict[str, grade_mod.Grade] = {}

    def get(name: str) -> grade_mod.Grade:
        if name not in memo:
            target = name if name in BUILTINS else str(
                next(p for p in (DEFECTS / f"{name}.glsl", FIXTURES / f"{name}.glsl")
                     if p.is_file()))
            memo[name] = grade_mod.grade(target, cache)
        return memo[name]

    return get


def points(g: grade_mod.Grade, name: str) -> float:
    return g.criterion(name).points


def symptoms(g: grade_mod.Grade, name: str) -> str:
    return " ".join(g.criterion(name).symptoms)


def test_scores_between_thresholds():
    assert grade_mod.log_score(0.05, 0.05, 5.0) == 1.0
    assert grade_mod.log_score(5.0, 0.05, 5.0) == 0.0
    assert grade_mod.log_score(0.5, 0.05, 5.0) == pytest.approx(0.5)  # halfway in decades
    assert grade_mod.log_score(float("nan"), 0.05, 5.0) == 0.0
    assert grade_mod.linear_score(0.15, 0.15, 1.0) == 1.0
    assert grade_mod.linear_score(0.575, 0.15, 1.0) == pytest.approx(0.5)
    assert grade_mod.linear_score(2.0, 0.15, 1.0) == 0.0
    assert grade_mod.MAX_TOTAL == 100


def test_builtin_methods_order_on_the_parallax_criteria(graded):
    # normal mapping has no parallax at all; single-step parallax mapping is right only where
    # the depth does not change along the ray; steep is quantized to its layers; POM and
    # relief refine the hit, relief (linear + binary) at least as well as POM
    by = {m: graded(m) for m in BUILTINS}
    for crit in ("parallax_moderate", "parallax_grazing"):
        p = [points(by[m], crit) for m in BUILTINS]
        assert p[0] < p[1] < p[2] < p[3] <= p[4], (crit, p)
    assert points(by["normal_map"], "parallax_moderate") == 0
    assert points(by["relief"], "parallax_moderate") == 20
    for m in BUILTINS:
        g = by[m]
        assert g.status == "graded" and not g.messages, (m, g.messages)
        assert points(g, "flat") == 10, m  # every method is plain texturing on a flat map
    assert by["relief"].total >= by["pom"].total > by["steep"].total > by["parallax"].total \
        > by["normal_map"].total


def test_no_division_by_view_z_loses_parallax_points_most_at_grazing(graded):
    pom, bad = graded("pom"), graded("no_divide_z")
    assert points(bad, "parallax_grazing") < points(pom, "parallax_grazing") - 10
    assert points(bad, "parallax_moderate") < points(pom, "parallax_moderate") - 10
    ratios = bad.criterion("parallax_grazing").measured["shift_ratio"]
    assert all(r < 0.6 for r in ratios.values())  # ~ viewTS.z = sin 15 deg = 0.26 .. 0.5
    assert "not divided by viewTS.z" in symptoms(bad, "parallax_grazing")
    assert "not divided by viewTS.z" not in symptoms(pom, "parallax_grazing")


def test_march_that_stops_at_half_depth_loses_the_depth_criterion(graded):
    pom, bad = graded("pom"), graded("half_depth")
    assert points(pom, "depth") == 15
    assert points(bad, "depth") == 0
    assert bad.criterion("depth").measured["deepest_returned"] == pytest.approx(0.5, abs=0.01)
    assert "stops before the deepest layers" in symptoms(bad, "depth")


def test_step_count_pinned_at_its_minimum_loses_at_grazing_views(graded):
    pom, bad = graded("pom"), graded("pinned_steps")
    assert points(bad, "parallax_grazing") < points(pom, "parallax_grazing") - 5
    # head-on it is POM with few steps, which is enough: nothing else is lost
    for crit in ("flat", "depth", "silhouette", "shadow", "cost"):
        assert points(bad, crit) == points(pom, crit), crit
    assert "pinned at its minimum" in symptoms(bad, "parallax_grazing")
    assert "pinned" not in symptoms(pom, "parallax_grazing")


def test_shadow_that_never_darkens_loses_the_shadow_criterion(graded):
    pom, bad = graded("pom"), graded("shadow_never_dark")
    assert points(pom, "shadow") == 15
    assert points(bad, "shadow") == 0
    for crit in ("flat", "parallax_moderate", "parallax_grazing", "depth", "silhouette"):
        assert points(bad, crit) == points(pom, crit), crit
    assert "marches the light ray but never darkens" in symptoms(bad, "shadow")
    # no shadows at all, no light fetch: said so, not that its test can never succeed
    none = symptoms(graded("normal_map"), "shadow")
    assert "No self-shadowing" in none and "never darkens" not in none


def test_a_file_that_does_not_compile_gets_its_compiler_message(graded):
    g = graded("broken_compile")
    assert g.status == "does not compile" and g.total == 0
    assert "broken_compile.glsl:9:" in g.messages[0] and "depthh" in g.messages[0]


def test_a_file_that_reads_the_sampler_is_refused(graded):
    g = graded("broken_sampler")
    assert g.status == "refused" and g.total == 0
    assert "broken_sampler.glsl:6" in g.messages[0] and "sampler" in g.messages[0]
    assert "fetchDepth" in g.messages[0]


def test_a_loop_without_end_is_stopped_and_scores_zero_where_it_ran(graded):
    g = graded("broken_endless_loop")
    assert g.status == "graded"
    assert any("did not end" in m and "4096" in m for m in g.messages)
    assert all(v.loop_budget_px > 0 for v in g.views if v.scene != grade_mod.FLAT_SCENE)
    # on the flat map the loop's condition is false at once: that criterion is earned
    assert points(g, "flat") == 10
    for c in g.criteria:
        if c.name != "flat":
            assert c.points == 0 and "did not end" in c.zeroed, c.name


def test_a_method_returning_nan_scores_zero_with_a_message(graded):
    g = graded("broken_nan")
    assert g.status == "graded" and g.total == 0
    assert any("NaN" in m for m in g.messages)
    assert all(v.nan_px > 0 for v in g.views)
    assert all("NaN" in (c.zeroed or "") for c in g.criteria)


def test_nan_only_in_shadow_zeroes_only_the_shadow_criterion(cache, tmp_path):
    src = (DEFECTS / "shadow_never_dark.glsl").read_text()
    src = src.replace("    return 1.0;\n}", "    return sqrt(-1.0 - depth);  // NaN\n}")
    path = tmp_path / "shadow_nan.glsl"
    path.write_text(src)
    g = grade_mod.grade(path, cache)
    assert points(g, "shadow") == 0 and "shadow() returned NaN" in g.criterion("shadow").zeroed
    assert points(g, "parallax_moderate") == 20 and points(g, "depth") == 15
    assert any("shadow() returned NaN" in m for m in g.messages)


def test_a_file_missing_a_function_is_refused(cache, tmp_path):
    path = tmp_path / "no_shadow.glsl"
    path.write_text("vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {\n"
                    "    return vec3(uv, 0.0);\n}\n")
    g = grade_mod.grade(path, cache)
    assert g.status == "refused" and g.total == 0 and "float shadow(" in g.messages[0]


def test_the_starter_compiles_and_grades_low(cache):
    g = grade_mod.grade(STARTER, cache)
    assert g.status == "graded" and not g.messages
    assert 0 < g.total <= 30
    assert points(g, "flat") == 10  # plain texturing is right on a flat map


def test_name_or_path_grade_the_same(graded, cache):
    from pom_gl import method_info

    by_path = grade_mod.grade(method_info("pom").path, cache)
    assert by_path.total == graded("pom").total
    assert [c.points for c in by_path.criteria] == [c.points for c in graded("pom").criteria]


def test_feedback_page_shows_images_numbers_thresholds_and_symptoms(cache, tmp_path, capsys):
    out = tmp_path / "page"
    shader = DEFECTS / "pinned_steps.glsl"
    assert cli_main(["grade", str(shader), "--out", str(out), "--cache-dir",
                     str(cache.root)]) == 0
    text = capsys.readouterr().out
    assert "total" in text and "pinned at its minimum" in text and str(out / "index.html") in text
    page = (out / "index.html").read_text()
    for c in grade_mod.RUBRIC:
        # the page escapes text with html.escape: an apostrophe is &#x27;, not just < and >
        assert html.escape(c.title) in page and html.escape(c.thresholds) in page
    assert "pinned at its minimum" in page and "uv_err_p95_texels" in page
    images = sorted(p.name for p in (out / "images").glob("*.png"))
    assert "grade_bricks__grazing_view.png" in images
    assert "grade_stairs__moderate_shadow.png" in images
    assert all(f"images/{name}" in page for name in images)
    # as a student's browser shows it: every image loads, no link to nothing, no error
    from study.report.browser import check_page

    seen = check_page(out / "index.html")
    assert seen.ok, "\n".join(seen.problems())
    data = json.loads((out / "grade.json").read_text())
    assert data["total"] == pytest.approx(sum(c["points"] for c in data["criteria"]))


def test_json_output_is_machine_readable(cache, tmp_path, capsys):
    assert cli_main(["grade", "relief", "--json", "--out", str(tmp_path / "relief"),
                     "--cache-dir", str(cache.root)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["total"] == 100 and data["status"] == "graded"
    assert {c["name"] for c in data["criteria"]} == {c.name for c in grade_mod.RUBRIC}
    assert all("measured" in c and "thresholds" in c for c in data["criteria"])


def test_a_missing_file_is_a_usage_error(tmp_path, capsys):
    assert cli_main(["grade", str(tmp_path / "nope.glsl"), "--cache-dir", str(tmp_path)]) == 1
    assert "no such method file" in capsys.readouterr().err


def test_the_flat_map_is_scored_on_a_curve_not_a_cliff(graded):
    # a systematic shift of 0.02-0.03 texels keeps most points; a 4-texel one keeps none
    s = grade_mod.flat_pixel_score(np.array([0.0, 0.01, 0.025, 0.1, 4.0]), np.zeros(5))
    assert s[0] == s[1] == 1.0 and s[4] == 0.0
    assert s[2] == pytest.approx(np.log(1 / 0.025) / np.log(100))  # 0.80: log-linear
    assert s[3] == pytest.approx(0.5)
    assert grade_mod.flat_pixel_score(np.zeros(1), np.array([1.0]))[0] == 0.0
    half = graded("half_layer_start")  # moves 0.13-0.24 texels: some points, not all
    assert 0 < points(half, "flat") < 10
    assert points(graded("depth_as_height"), "flat") == 0


def test_a_refused_file_exits_nonzero_and_names_its_cause_once(tmp_path, capsys):
    bad = tmp_path / "scaled.glsl"
    bad.write_text("vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) {\n"
                   "    float textureScale = 1.0;\n    return vec3(uv * textureScale, 0.0);\n}\n"
                   "float shadow(vec2 uv, float depth, vec3 lightTS, float depthScale) {\n"
                   "    return 1.0;\n}\n")
    rc = cli_main(["grade", str(bad), "--json", "--out", str(tmp_path / "g"),
                   "--cache-dir", str(tmp_path / "cache")])
    out, err = capsys.readouterr()
    assert rc == 1 and json.loads(out)["status"] == "refused"
    line = err.strip()
    assert "\n" not in line and line.count(str(bad)) == 1
    assert line.replace(str(bad), "FILE").count("refused") == 1  # not "refused: ... refused"
    assert "`textureScale` starts with `texture`" in line and "prefix" in line
    assert "height texture" not in line  # it reads no texture: only its name is reserved


def test_the_default_out_is_a_plain_name_per_file(tmp_path):
    a, b = tmp_path / "a" / "method.glsl", tmp_path / "b" / "method.glsl"
    out_a, out_b = grade_mod.default_out(str(a)), grade_mod.default_out(str(b))
    assert out_a != out_b and out_a.parent == out_b.parent == Path("results") / "grade"
    assert out_a.name.startswith("method-")
    odd = grade_mod.default_out(str(tmp_path / "-my method (v2).glsl"))
    assert odd.parent == Path("results") / "grade"
    assert check_name(odd.name, "x") == odd.name and odd.name.startswith("my_method__v2_-")
    assert grade_mod.default_out("relief") == Path("results") / "grade" / "relief"


# -- what a submission includes (issue 31, item 1) ------------------------------------------


def test_a_two_line_include_of_a_builtin_is_listed(cache, tmp_path, capsys):
    # the two-line file of issue 31 scored 100/100 and nothing said what it was
    path = tmp_path / "mine.glsl"
    path.write_text('// my method\n#include "methods/relief.glsl"\n')
    code = cli_main(["grade", str(path), "--json", "--out", str(tmp_path / "g"),
                     "--cache-dir", str(cache.root)])
    assert code == 0
    g = json.loads(capsys.readouterr().out)
    assert g["includes"] == {"builtin": ["methods/relief.glsl", "march.glsl", "shadow.glsl"],
                             "own": []}
    page = (tmp_path / "g" / "index.html").read_text()
    assert "methods/relief.glsl (a built-in method)" in page


def test_a_course_refuses_a_builtin_method_but_not_the_library(cache, tmp_path, capsys):
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "helper.glsl").write_text("float twice(float x) { return 2.0 * x; }\n")
    copy = tmp_path / "copy.glsl"
    copy.write_text('#include "lib/helper.glsl"\n#include "methods/pom.glsl"\n')
    code = cli_main(["grade", str(copy), "--no-builtin-methods", "--out", str(tmp_path / "g"),
                     "--cache-dir", str(cache.root)])
    err = capsys.readouterr().err
    assert code == 1
    lines = [ln for ln in err.splitlines() if ln.startswith("pom-study: error:")]
    assert len(lines) == 1 and "methods/pom.glsl" in lines[0] and "--no-builtin-methods" in lines[0]
    g = json.loads((tmp_path / "g" / "grade.json").read_text())
    assert g["status"] == "refused" and g["total"] == 0
    assert g["includes"]["own"] == ["lib/helper.glsl"]
    # the library may be included: march.glsl's search is a building block, not an answer
    own = tmp_path / "own.glsl"
    own.write_text(STARTER.read_text().replace("// ", "// ", 1))
    assert grade_mod.builtin_methods_refusal(str(own), grade_mod.included_files(str(own))) is None
    lib = {"builtin": ["march.glsl", "shadow.glsl"], "own": []}
    assert grade_mod.builtin_methods_refusal("x.glsl", lib) is None


# -- the interface's signatures (issue 31, item 4) ------------------------------------------


@pytest.mark.parametrize("parallax, fragment", [
    ("vec3 parallax(vec2 uv, vec3 viewTS) { return vec3(uv, 0.0); }",
     "`vec3 parallax(vec2, vec3)`"),
    ("vec2 parallax(vec2 uv, vec3 viewTS, float depthScale) { return uv; }",
     "`vec2 parallax(vec2, vec3, float)`"),
    ("vec3 parallax(vec3 uv, vec3 viewTS, float depthScale) { return uv; }",
     "`vec3 parallax(vec3, vec3, float)`"),
])
def test_a_wrong_signature_is_refused_naming_the_students_file(tmp_path, capsys, parallax,
                                                               fragment):
    # before: "pom_gl/shaders/frame.frag.glsl:234:9: no matching function for call to
    # parallax(...); candidates are:" with an empty list, naming the frame's file
    path = tmp_path / "m.glsl"
    path.write_text(parallax + "\nfloat shadow(vec2 uv, float depth, vec3 lightTS, "
                               "float depthScale) { return 1.0; }\n")
    code = cli_main(["grade", str(path), "--out", str(tmp_path / "g")])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("pom-study: error:")]
    assert code == 1 and len(lines) == 1, err
    assert f"{path}:1: method file refused" in lines[0] and fragment in lines[0]
    assert "vec3 parallax(vec2 uv, vec3 viewTS, float depthScale)" in lines[0]
    assert "frame.frag.glsl" not in lines[0]


def test_a_shadow_with_the_wrong_signature_is_refused(tmp_path):
    import pom_gl

    path = tmp_path / "m.glsl"
    path.write_text("vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) { return vec3(uv, 0.0); }\n"
                    "float shadow(vec2 uv, vec3 lightTS) { return 1.0; }\n")
    with pytest.raises(pom_gl.MethodRefused, match=r"m\.glsl:2: .*`float shadow\(vec2, vec3\)`"):
        pom_gl.method_params(path)


# -- the assignment's docs say what the code does (issue 31, item 6) -------------------------

ASSIGNMENT = Path(__file__).parent.parent / "docs" / "assignment.md"


def test_the_assignment_names_the_folder_the_grader_writes(tmp_path):
    doc = ASSIGNMENT.read_text()
    out = grade_mod.default_out(str(tmp_path / "my_method.glsl"))
    assert out.parent == Path("results") / "grade"
    assert out.name.startswith("my_method-") and len(out.name) == len("my_method-") + 8
    assert "results/grade/my_method-<hash>/index.html" in doc
    assert "results/grade/<stem>-<hash>/index.html" in doc
    assert "results/grade/my_method/" not in doc
    assert grade_mod.default_out("relief") == Path("results/grade/relief")


def test_the_assignment_describes_the_flat_score_as_the_page_does():
    doc = " ".join(ASSIGNMENT.read_text().split())
    flat = next(c for c in grade_mod.RUBRIC if c.name == "flat")
    for words in (f"full at {grade_mod.FLAT_UV_TOL} texel", f"zero at {grade_mod.FLAT_UV_ZERO:g}",
                  f"full at {grade_mod.FLAT_DEPTH_TOL}", f"zero at {grade_mod.FLAT_DEPTH_ZERO}"):
        assert words in flat.thresholds, words
    assert "the lower of two log scales" in flat.thresholds and "the lower of two log scales" in doc


def test_the_no_march_sentence_counts_the_fetches():
    # the starter fetches nothing: it must not be told "one height fetch per pixel"
    views = [grade_mod.ViewMeasure(label="grade_sine/grazing", scene="grade_sine",
                                   view="grazing", elevation=15, metrics={},
                                   fetches_view_max=0.0)]
    e = grade_mod.Evidence(views, {}, {})
    assert defects_mod._t_no_march(e).startswith("No height fetch per pixel")
    views[0].fetches_view_max = 1.0
    assert defects_mod._t_no_march(e).startswith("At most 1 height fetch per pixel")


def test_a_view_with_a_third_of_its_shadows_missed_cannot_score_full(graded):
    # The 16 fixed light samples the built-ins had by default step over the stairs' shadows:
    # 256 of the 768 truth-shadowed pixels at top, 208 of 604 at 45 degrees (0.33 and 0.34
    # wrong per shadowed pixel, above the per-view full-marks line of 0.30). Pooled with the
    # other views (0.149) it once scored 15/15; per view it cannot, and the page names the
    # view that lost the most.
    g = graded("shadow_fixed16")
    c = g.criterion("shadow")
    errs = c.measured["wrong_per_shadowed_px"]
    assert errs["grade_stairs/top/low_sun"] > grade_mod.SHADOW_FULL, errs
    assert c.points < c.max_points, c.points
    assert "Most points lost at grade_stairs/" in symptoms(g, "shadow"), c.symptoms
    # ... and the defect is named on that view: shadow_missed judges each view, like the
    # score (pooled over the six views a third of one view's shadows is 0.15 and was not
    # named)
    assert g.defects == ["shadow_missed"], g.defects
    assert re.search(r"of the cast shadows at grade_stairs/(top|moderate)/low_sun are missed",
                     symptoms(g, "shadow")), c.symptoms
    # the correct built-ins keep full marks, by a margin (docs/assignment.md)
    relief = graded("relief").criterion("shadow")
    assert relief.points == relief.max_points, relief.measured
    assert max(relief.measured["wrong_per_shadowed_px"].values()) < grade_mod.SHADOW_FULL - 0.05


def test_missed_shadows_and_acne_are_judged_per_view_and_name_the_view():
    # Six views, one with a third of its 300 shadowed pixels missed (or dark where the truth
    # is lit), the rest right: pooled it is 100 / 1800 = 0.06, under the 0.3 line; per view
    # 0.33, over it, and the sentence names that view.
    def views(missed=0, false=0):
        return [grade_mod.ViewMeasure(
            label=f"{scene}/{view}/low_sun", scene=scene, view=view, elevation=el,
            metrics={}, shadowed_px=300,
            shadow_missed_px=missed if (scene, view) == ("grade_stairs", "top") else 0,
            shadow_false_px=false if (scene, view) == ("grade_stairs", "top") else 0)
            for scene in ("grade_bricks", "grade_sine", "grade_stairs")
            for view, el in (("top", 90), ("moderate", 45))]

    for test, words, kwargs in ((defects_mod._t_shadow_missed, "are missed", "missed"),
                                (defects_mod._t_shadow_acne, "shadow acne", "false")):
        assert test(grade_mod.Evidence(views(), {}, {})) is None
        assert test(grade_mod.Evidence(views(**{kwargs: 89}), {}, {})) is None  # 0.297
        sentence = test(grade_mod.Evidence(views(**{kwargs: 100}), {}, {}))
        assert sentence and words in sentence and "grade_stairs/top/low_sun" in sentence, \
            sentence


def test_the_shadow_advice_names_the_view_and_where_its_errors_come_from():
    # The advice (a shadow line no class explains) once pooled the views. Now: the view
    # with the most wrong pixels per shadowed pixel, and of its missed shadows how many the
    # exact shadow ray from the method's own point finds blocked too (the light march's own
    # misses) and how many it finds lit (the visible point's: a view-march error).
    def views(missed=0, own=0, false=0, false_own=0):
        at = ("grade_stairs", "top")
        return [grade_mod.ViewMeasure(
            label=f"{scene}/{view}/low_sun", scene=scene, view=view, elevation=el,
            metrics={}, shadowed_px=300,
            shadow_missed_px=missed if (scene, view) == at else 20,
            shadow_missed_own_px=own if (scene, view) == at else 0,
            shadow_false_px=false if (scene, view) == at else 0,
            shadow_false_own_px=false_own if (scene, view) == at else 0)
            for scene in ("grade_bricks", "grade_sine", "grade_stairs")
            for view, el in (("top", 90), ("moderate", 45))]

    tip = defects_mod._advice_shadow(views(missed=100, own=90))
    assert tip.startswith("at grade_stairs/top/low_sun 100 of the 300 pixels"), tip
    assert "90 of them your light march misses" in tip, tip
    assert "10 are lit by the exact shadow ray from your own visible point too" in tip, tip
    tip = defects_mod._advice_shadow(views(missed=10, false=120))
    assert tip.startswith("at grade_stairs/top/low_sun 120 px are dark"), tip
    assert "your visible point is not the truth's" in tip and "darkens" not in tip, tip
    assert "shadow acne" not in tip  # the class's words: only where the class is named


def test_the_shadow_sources_match_the_mutants(graded):
    # Against real renders: the 16-sample light march misses its stairs shadows itself (the
    # exact ray from its own point is blocked at every one: 256 of 256 at top, 208 of 208 at
    # 45 degrees), the acne mutant darkens points whose exact ray escapes (all its false
    # pixels), and Kaneko's parallax, whose light march is the built-in one, misses shadows
    # only through its visible point (70 at bricks/top, none its light march's own).
    def worst(g, count):
        return max(g.views, key=lambda v: count(v) / max(v.shadowed_px, 1))

    fixed = worst(graded("shadow_fixed16"), lambda v: v.shadow_missed_px)
    assert fixed.shadow_missed_px > 100
    assert fixed.shadow_missed_own_px >= 0.9 * fixed.shadow_missed_px, fixed
    assert f"is blocked at {fixed.shadow_missed_own_px} of them" in symptoms(
        graded("shadow_fixed16"), "shadow")
    acne = worst(graded("shadow_acne"), lambda v: v.shadow_false_px)
    assert acne.shadow_false_own_px >= 0.9 * acne.shadow_false_px > 100, acne
    parallax = graded("parallax")
    view = worst(parallax, lambda v: v.shadow_missed_px)
    assert view.shadow_missed_px > 20
    assert view.shadow_missed_own_px <= 0.1 * view.shadow_missed_px, view
    shadow_views = [v for v in parallax.views if v.label in parallax.criterion("shadow").views]
    assert "your visible point is not the truth's" in defects_mod._advice_shadow(shadow_views)


# Gradescope's results.json, as its autograder documentation gives it
# (gradescope-autograders.readthedocs.io/en/latest/specs/, "Output format"): every key it
# lists, with its type; "score" is required at the top unless every test has one, and this
# grader always gives both. Unknown keys are refused, so a misspelt one cannot pass.
_FORMATS = ["text", "html", "simple_format", "md", "ansi"]
_VISIBILITY = ["hidden", "after_due_date", "after_published", "visible"]
GRADESCOPE_TEST = {
    "type": "object", "additionalProperties": False,
    "required": ["name", "score", "max_score", "output"],
    "properties": {
        "score": {"type": "number"}, "max_score": {"type": "number"},
        "status": {"enum": ["passed", "failed"]}, "name": {"type": "string"},
        "name_format": {"enum": _FORMATS}, "number": {"type": "string"},
        "output": {"type": "string"}, "output_format": {"enum": _FORMATS},
        "tags": {"type": "array", "items": {"type": "string"}},
        "visibility": {"enum": _VISIBILITY}, "extra_data": {"type": "object"},
    },
}
GRADESCOPE_RESULTS = {
    "type": "object", "additionalProperties": False, "required": ["score", "tests"],
    "properties": {
        "score": {"type": "number"}, "execution_time": {"type": "number"},
        "output": {"type": "string"}, "output_format": {"enum": _FORMATS},
        "test_output_format": {"enum": _FORMATS}, "test_name_format": {"enum": _FORMATS},
        "visibility": {"enum": _VISIBILITY}, "stdout_visibility": {"enum": _VISIBILITY},
        "extra_data": {"type": "object"},
        "tests": {"type": "array", "items": GRADESCOPE_TEST},
        "leaderboard": {"type": "array", "items": {"type": "object"}},
    },
}
_TYPES = {"object": dict, "array": list, "string": str, "number": (int, float)}


def schema_errors(value, schema: dict, where: str = "results") -> list[str]:
    """Where ``value`` breaks ``schema`` (the subset of JSON Schema used above)."""
    errors = []
    if "enum" in schema and value not in schema["enum"]:
        return [f"{where}: {value!r} not in {schema['enum']}"]
    kind = schema.get("type")
    if kind and (not isinstance(value, _TYPES[kind]) or isinstance(value, bool)):
        return [f"{where}: {type(value).__name__}, expected {kind}"]
    if kind == "object":
        props = schema.get("properties", {})
        errors += [f"{where}: no {k!r}" for k in schema.get("required", []) if k not in value]
        if schema.get("additionalProperties") is False:
            errors += [f"{where}: unknown key {k!r}" for k in value if k not in props]
        for k, sub in props.items():
            if k in value:
                errors += schema_errors(value[k], sub, f"{where}.{k}")
    if kind == "array" and "items" in schema:
        for i, item in enumerate(value):
            errors += schema_errors(item, schema["items"], f"{where}[{i}]")
    return errors


def test_the_schema_check_refuses_what_gradescope_would():
    assert schema_errors({"score": 1.0, "tests": []}, GRADESCOPE_RESULTS) == []
    assert schema_errors({"tests": []}, GRADESCOPE_RESULTS)                  # no score
    assert schema_errors({"score": "1", "tests": []}, GRADESCOPE_RESULTS)    # a string
    assert schema_errors({"score": 1, "tests": [{"name": "a", "score": 1, "max_score": 1}]},
                         GRADESCOPE_RESULTS)                                 # no output
    assert schema_errors({"score": 1, "tests": [], "visibilty": "hidden"},
                         GRADESCOPE_RESULTS)                                 # misspelt


def test_gradescope_results_validate_and_carry_the_feedback(graded, cache, tmp_path, capsys):
    for g in (graded("relief"), graded("shadow_fixed16")):
        r = grade_mod.gradescope_results(g)
        assert schema_errors(r, GRADESCOPE_RESULTS) == [], schema_errors(r, GRADESCOPE_RESULTS)
        assert r["score"] == g.total and len(r["tests"]) == len(grade_mod.RUBRIC)
        assert sum(t["score"] for t in r["tests"]) == pytest.approx(g.total, abs=0.051)
        assert sum(t["max_score"] for t in r["tests"]) == grade_mod.MAX_TOTAL
    shadow = next(t for t in r["tests"] if t["name"] == "Self-shadowing")
    assert shadow["status"] == "failed" and "Most points lost at grade_stairs/" in shadow["output"]
    # the verb writes it; a refused file gets a valid results.json with its reason
    bad = tmp_path / "bad.glsl"
    bad.write_text("vec3 parallax(vec2 uv, vec3 viewTS, float depthScale) { return vec3(uv, 0.0); }\n")
    out = tmp_path / "results"
    rc = cli_main(["grade", str(bad), "--format", "gradescope", "--out", str(out),
                   "--cache-dir", str(cache.root)])
    r = json.loads((out / "results.json").read_text())
    assert rc == 1 and schema_errors(r, GRADESCOPE_RESULTS) == []
    assert r["score"] == 0 and "shadow" in r["output"], r["output"]
    assert "Gradescope results" in capsys.readouterr().out


def test_the_autograder_script_grades_the_template(cache, tmp_path):
    # assignment/run_autograder as Gradescope runs it, in a folder laid out like /autograder:
    # the template as the submission; pom-study importable (the checkout), so no install
    import os
    import subprocess
    import sys

    root = tmp_path / "autograder"
    (root / "submission").mkdir(parents=True)
    (root / "submission" / "method.glsl").write_text(STARTER.read_text())
    repo = STARTER.parent.parent
    env = {**os.environ, "AUTOGRADER_ROOT": str(root), "PYTHON": sys.executable,
           "POM_STUDY_CACHE": str(cache.root),
           "PYTHONPATH": os.pathsep.join([str(repo), os.environ.get("PYTHONPATH", "")])}
    subprocess.run([str(repo / "assignment" / "run_autograder")], env=env, check=True,
                   timeout=600, cwd=root)
    r = json.loads((root / "results" / "results.json").read_text())
    assert schema_errors(r, GRADESCOPE_RESULTS) == []
    assert r["score"] < 50, r["score"]
    for name in ("no_parallax", "no_march", "shadow_none"):
        assert name in r["output"], r["output"]
    # no submission at all: still a results.json, zero points and why
    (root / "submission" / "method.glsl").unlink()
    subprocess.run([str(repo / "assignment" / "run_autograder")], env=env, check=True,
                   timeout=60, cwd=root)
    r = json.loads((root / "results" / "results.json").read_text())
    assert r["score"] == 0 and "exactly one .glsl" in r["output"]
