"""The report's ordered method lists rank methods; they never drop one (issue 28, item 4).

The committed report's "Hard shadows, split" line once left out quadtree and relaxed_cone,
because it walked a hard-coded list of the marching methods. Tables here are small frames
in the results table's columns, built by hand: what is checked is which methods a line
names, so the numbers in them are arbitrary."""

from __future__ import annotations

import pandas as pd

from study.report.document import STEP_METHOD_ORDER, ordered, step_methods
from study.report.sections.curved import _curved_order
from study.report.sections.findings import shadow_breakdown


def table(methods: list[str]) -> pd.DataFrame:
    rows = [{"method": m, "steps": s, "shadow_disagree": 0.01, "shadow_occl_disagree": 0.004,
             "shadow_term_disagree": 0.006} for m in methods for s in (8, 64)]
    return pd.DataFrame(rows)


def test_the_shadow_split_names_every_searching_method():
    line = shadow_breakdown(table(["pom", "relief", "quadtree", "relaxed_cone", "my_method"]))
    for m in ("pom", "relief", "quadtree", "relaxed_cone", "my_method"):
        assert f"{m} at 64 steps" in line, (m, line)
    assert line.index("pom at") < line.index("relief at") < line.index("my_method at")


def test_an_order_list_ranks_and_keeps_the_rest_sorted():
    assert ordered(["zeta", "relief", "alpha", "steep", "relief"]) == [
        "steep", "relief", "alpha", "zeta"]
    assert step_methods(table(["quadtree", "pom"])) == ["pom", "quadtree"]
    assert set(STEP_METHOD_ORDER) <= set(ordered([*STEP_METHOD_ORDER, "x"]))
    assert _curved_order(["pom_curved", "new_one", "pom"]) == ["pom", "pom_curved", "new_one"]
