"""The grader names the cause: every defect mutant in tests/defects/ gets its class and no other.

Each file of the corpus is a built-in method (pom.glsl) with one defect engines have
shipped, and declares its class on a ``// Defect class: NAME`` line of its header. Graded
on the real suite (moderngl renders, Mitsuba truth), the feedback must name that class, in
the words of its DEFECTS row, and name no other; the correct built-ins get no defect at all.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from study.core.cache import Cache
from study.gates import grade as grade_mod

CORPUS = Path(__file__).parent / "defects"
ASSIGNMENT = Path(__file__).parent.parent / "docs" / "assignment.md"
FILES = sorted(CORPUS.glob("*.glsl"))
CORRECT = ("pom", "relief", "secant", "contact", "quadtree", "relaxed_cone")
CLASSES = {d.name: d for d in grade_mod.DEFECTS}


def declared(path: Path) -> str:
    m = re.search(r"^// Defect class: (\w+)$", path.read_text(), re.M)
    assert m, f"{path.name}: no '// Defect class: NAME' line"
    return m.group(1)


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Cache:
    """One cache for the module: the suite's truths are traced once."""
    return Cache(tmp_path_factory.mktemp("defects-cache"))


def feedback(g: grade_mod.Grade) -> str:
    return grade_mod.format_text(g).lower()


def test_the_corpus_covers_at_least_twelve_classes():
    classes = {declared(p) for p in FILES}
    assert len(classes) >= 12, sorted(classes)
    assert classes <= set(CLASSES), classes - set(CLASSES)


def test_the_registry_is_one_table_of_unique_names_and_words():
    names = [d.name for d in grade_mod.DEFECTS]
    assert len(names) == len(set(names))
    words = [d.words.lower() for d in grade_mod.DEFECTS]
    for i, w in enumerate(words):  # no class's words hide inside another's
        assert not any(w in o for j, o in enumerate(words) if j != i), w
    rubric = {c.name for c in grade_mod.RUBRIC}
    for k, d in enumerate(grade_mod.DEFECTS):
        assert d.criteria and set(d.criteria) <= rubric, d.name
        assert set(d.unless) <= set(names[:k]), d.name  # explained by rows tested first


def test_the_assignment_lists_every_class_with_what_it_measures():
    text = ASSIGNMENT.read_text()
    for d in grade_mod.DEFECTS:
        assert f"`{d.name}`" in text, d.name


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_a_defect_mutant_is_named_by_its_class_only(cache, path):
    g = grade_mod.grade(path, cache)
    expected = declared(path)
    assert g.status == "graded", g.messages
    assert g.defects == [expected], (expected, g.defects)
    text = feedback(g)
    assert CLASSES[expected].words.lower() in text
    others = [d.name for d in grade_mod.DEFECTS
              if d.name != expected and d.words.lower() in text]
    assert not others, others


@pytest.mark.parametrize("name", CORRECT)
def test_a_correct_builtin_gets_no_defect_message(cache, name):
    g = grade_mod.grade(name, cache)
    assert g.status == "graded" and g.defects == [], g.defects
    text = feedback(g)
    assert not [d.name for d in grade_mod.DEFECTS if d.words.lower() in text]


@pytest.mark.parametrize("name, says, not_says", [
    # issue 26: a loop capped at 15 trips; the cap's words, not the layers'
    ("trip_cap_15", "a loop trip cap", "do not span"),
    ("trip_cap", "a loop trip cap", "do not span"),
    ("half_depth", "do not span", "trip cap"),
    # issue 26: min 5 of 5..15, at most 7 at 15 degrees, 2 fetches before the loop and 3 in
    # a secant refinement: the measured layers, not the most fetches, show the pin
    ("pinned_secant", "pinned at its minimum", "too coarse"),
    # issue 26: the occlusion test succeeds; what it multiplies cannot darken
    ("shadow_attenuation", "cannot darken", "can never succeed"),
])
def test_the_words_match_the_mechanism(cache, name, says, not_says):
    text = " ".join(feedback(grade_mod.grade(CORPUS / f"{name}.glsl", cache)).split())
    assert says in text and not_says not in text, text
