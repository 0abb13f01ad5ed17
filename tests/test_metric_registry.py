"""The metric registry: one `Metric` record per metric, from which the results columns,
the gate's tolerances, the report's labels and docs/metrics.md's table are derived."""

from __future__ import annotations

import dataclasses
import importlib
import json
from pathlib import Path

import pytest

from study.core import metrics
from study.experiments import sweep
from study.gates import check
from study.report import document

DOCS = Path(__file__).resolve().parents[1] / "docs" / "metrics.md"

# The tables as they were written by hand before the registry (copied verbatim): the
# derived ones must equal them, in order, so neither results.csv nor the gate moves.
OLD_COLUMNS = (
    "sil_1miou", "sil_false_px", "sil_hole_px",
    "uv_err_mean", "uv_err_p95", "uv_err_p99", "uv_err_max", "uv_frac_gt1",
    "shadow_mad", "shadow_disagree", "shadow_occl_disagree", "shadow_term_disagree",
    "shadow_occl_mad", "depth_err_mean", "flip_mean", "psnr",
    "fetches_mean", "fetches_p95", "fetches_max", "gpu_ms", "wall_ms",
)
OLD_TOLERANCES = {
    "sil_1miou": (0.002, 0.02), "sil_false_px": (3, 0.02), "sil_hole_px": (3, 0.02),
    "uv_err_mean": (0.005, 0.02), "uv_err_p95": (0.01, 0.03), "uv_err_p99": (0.03, 0.05),
    "uv_err_max": (0.25, 0.10), "uv_frac_gt1": (0.002, 0.02),
    "shadow_mad": (0.003, 0.03), "shadow_disagree": (0.003, 0.03),
    "shadow_occl_disagree": (0.003, 0.03), "shadow_term_disagree": (0.003, 0.03),
    "shadow_occl_mad": (0.003, 0.03), "depth_err_mean": (0.002, 0.02),
    "flip_mean": (0.002, 0.02), "psnr": (0.1, 0.005), "fetches_mean": (0.02, 0.001),
    "fetches_p95": (0.5, 0.0), "fetches_max": (0.0, 0.0), "loop_budget_px": (0.0, 0.0),
}
OLD_LABELS = {
    "sil_1miou": "silhouette 1 - IoU",
    "uv_err_p95": "UV error p95 (texels)",
    "shadow_mad": "shadow mean |dV|",
    "shadow_disagree": "shadow: disagree (total)",
    "shadow_occl_disagree": "shadow: occlusion disagree",
    "shadow_term_disagree": "shadow: terminator disagree",
}

NEW = metrics.Metric(
    "edge_err_mean", "texels", True, (0.01, 0.02), "edge error mean (texels)",
    "a metric added at test time", group="occlusion", plotted=True)


def test_derived_tables_equal_the_hand_written_ones():
    assert metrics.METRIC_COLUMNS == OLD_COLUMNS
    # results.csv's column order: identity, metrics, curved, provenance
    assert sweep.COLUMNS[len(sweep.IDENTITY_COLUMNS):][:len(OLD_COLUMNS)] == OLD_COLUMNS
    assert metrics.LOWER_IS_BETTER == {c: c != "psnr" for c in OLD_COLUMNS}
    table = {k: (t.absolute, t.relative) for k, t in check.TOLERANCES.items()}
    assert list(table.items()) == list(OLD_TOLERANCES.items())  # values and order
    # the committed baseline was written with the same table (--update would not move it)
    stored = json.loads(check.DEFAULT_BASELINE.read_text(encoding="utf-8"))["tolerances"]
    assert list(stored.items()) == [(k, list(v)) for k, v in OLD_TOLERANCES.items()]
    assert check.NOT_GATED == ("gpu_ms", "wall_ms")
    assert check.HIGHER_IS_BETTER == {"psnr"}
    assert list(document.ERROR_METRICS.items()) == list(OLD_LABELS.items())


def test_registry_is_well_formed():
    names = [m.name for m in metrics.METRICS]
    assert len(names) == len(set(names))
    gate_only = [m.name for m in metrics.METRICS if not m.column]
    assert gate_only == ["loop_budget_px"] == list(metrics.RENDERER_STATS)
    for m in metrics.METRICS:  # "how it is computed" names a function that exists
        parts = m.computed_by.split(".")
        n = max(i for i in range(1, len(parts)) if _importable(".".join(parts[:i])))
        obj = importlib.import_module(".".join(parts[:n]))
        for part in parts[n:]:
            obj = getattr(obj, part)
        assert callable(obj), m.computed_by


def _importable(name: str) -> bool:
    try:
        importlib.import_module(name)
    except ImportError:
        return False
    return True


def test_committed_docs_table_is_the_generated_one():
    # after editing the registry: python -m study.core.metrics --docs docs/metrics.md
    text = DOCS.read_text(encoding="utf-8")
    assert metrics.docs_block(text, str(DOCS)) == metrics.docs_table()
    for m in metrics.METRICS:
        assert f"| `{m.name}` |" in text


def test_a_new_metric_is_one_record(monkeypatch):
    monkeypatch.setattr(metrics, "METRICS", (*metrics.METRICS, NEW))
    assert metrics.metric_columns()[-1] == "edge_err_mean"
    assert check.tolerance_table()["edge_err_mean"] == check.Tolerance(0.01, 0.02)
    assert document.error_metrics()["edge_err_mean"] == "edge error mean (texels)"
    table = metrics.docs_table()
    assert "| `edge_err_mean` | texels | lower | none | 0.01 + 2% |" in table
    # the committed doc now lacks it: the docs test above would fail
    assert metrics.docs_block(DOCS.read_text(encoding="utf-8")) != table
    # a record the gate does not gate, the figure does not plot
    quiet = dataclasses.replace(NEW, name="quiet", tolerance=None, plotted=False)
    assert "quiet" not in check.tolerance_table((quiet,))
    assert document.error_metrics((quiet,)) == {}


@pytest.mark.parametrize("field, value, fragment", [
    ("needs", "sunlight", "needs 'sunlight' is not one of none, shadows, hard light"),
    ("group", "misc", "group 'misc' is not one of silhouette"),
    ("tolerance", (-1.0, 0.0), "tolerance (-1.0, 0.0) is not (absolute, relative)"),
])
def test_a_bad_record_is_one_clear_line(field, value, fragment):
    with pytest.raises(ValueError) as e:
        dataclasses.replace(NEW, **{field: value})
    assert str(e.value).startswith("metric 'edge_err_mean': ") and fragment in str(e.value)
    assert "\n" not in str(e.value)


def test_docs_cli_prints_and_rewrites_only_between_markers(tmp_path, capsys):
    assert metrics.main(["--docs"]) == 0
    assert capsys.readouterr().out == metrics.docs_table()
    doc = tmp_path / "m.md"
    doc.write_text(f"# Head\n\n{metrics.DOCS_BEGIN}\nstale\n{metrics.DOCS_END}\n\nTail.\n")
    assert metrics.main(["--docs", str(doc)]) == 0
    assert doc.read_text() == f"# Head\n\n{metrics.docs_table()}\nTail.\n"
    bare = tmp_path / "bare.md"
    bare.write_text("no markers\n")
    assert metrics.main(["--docs", str(bare)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(bare) in err and "no metrics table" in err
    assert bare.read_text() == "no markers\n"  # nothing half-written
