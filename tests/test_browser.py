"""The report and the grader's page as a reader's browser shows them: headless Chromium
(installed by tools/setup_system.sh) loads each page; a missing image, a link to nothing or
a console error fails. The grader's page is checked in tests/test_grade.py, where one is
made."""

from __future__ import annotations

from pathlib import Path

import pytest

from study.report.browser import check_page, executable, print_pdf

ROOT = Path(__file__).resolve().parents[1]


def test_chromium_is_installed():
    # make test's setup installs it (Debian's chromium); a machine without it fails here,
    # not silently in the tests below
    assert executable() is not None


def test_a_broken_page_is_caught(tmp_path):
    # the negative control: each of the three problems is seen, and named
    (tmp_path / "here.png").write_bytes((ROOT / "report" / "figures" / "error_vs_cost.png")
                                        .read_bytes())
    (tmp_path / "page.html").write_text(
        "<!doctype html><html><body><h2 id='a'>A</h2><img src='here.png'>"
        "<img src='figures/missing.png'><a href='#a'>ok</a><a href='#nowhere'>bad</a>"
        "<a href='other.html'>gone</a><script>console.error('boom')</script></body></html>")
    found = check_page(tmp_path / "page.html")
    assert found.broken_images == ["figures/missing.png"]
    assert found.broken_links == ["#nowhere", "other.html"]
    assert any("boom" in e for e in found.console_errors)
    assert any("missing.png" in e for e in found.console_errors)
    assert not found.ok


@pytest.mark.parametrize("page", ["report/index.html", "report/full/index.html"])
def test_the_committed_reports_load_whole(page):
    found = check_page(ROOT / page)
    assert found.ok, "\n".join(found.problems())


def test_a_page_prints_as_pdf(tmp_path):
    (tmp_path / "p.html").write_text("<!doctype html><html><body><h1>Title</h1></body></html>")
    pdf = print_pdf(tmp_path / "p.html", tmp_path / "p.pdf")
    assert pdf.read_bytes()[:5] == b"%PDF-" and pdf.stat().st_size > 500
