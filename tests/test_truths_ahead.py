"""The next setting's truth and floor made ahead, in a process of their own, while the sweep
renders (study.experiments.sweep.TruthsAhead): the rows and floors are the ones made in
line, every truth is counted once, and a warm rerun starts no process."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from tiny_scenes import tiny_preset

from study.core.cache import Cache
from study.core.scene import load_preset
from study.experiments import sweep

VOLATILE = ["wall_ms", "gpu_ms", *sweep.PROVENANCE_COLUMNS]


def _preset(tmp_path: Path) -> Path:
    scene = tmp_path / "s.toml"
    views = "".join(f'[[views]]\nname = "v{e}"\nelevation = {e}\nazimuth = 30\nwidth = 32\n'
                    f"height = 32\n" for e in (70, 45, 30, 20))
    scene.write_text('depth_scale = 0.08\n[heightfield]\ngenerator = "bricks"\n'
                     "resolution = 16\nseed = 1\n[exercises]\nshadows = true\n" + views
                     + '[[lights]]\nname = "sun"\nelevation = 40\nazimuth = 200\n')
    return tiny_preset(tmp_path / "p.toml", [scene], ("pom", "relief"), (4, 8),
                       "adaptive = false\n")


def _run(preset: Path, root: Path, monkeypatch=None, started: list | None = None):
    plan = sweep.build_plan(load_preset(preset))
    if started is not None:
        start = sweep.TruthsAhead.start
        monkeypatch.setattr(sweep.TruthsAhead, "start",
                            lambda self, s: (started.append(s.view.name), start(self, s)))
    cache = Cache(root / "cache")
    rows, stats = sweep.run_plan(plan, cache, root / "out", progress=False,
                                 write_images=False)
    stats.truth_reads = cache.hits.get("truth", 0)  # truths the sweep read, not made
    return sweep.to_frame(rows).drop(columns=VOLATILE), stats


def test_truths_made_ahead_are_the_truths_made_in_line(tmp_path, monkeypatch):
    preset = _preset(tmp_path)
    started: list[str] = []
    ahead, stats = _run(preset, tmp_path / "ahead", monkeypatch, started)
    # from the third setting on, each one's truth was started while the one before rendered
    assert started == ["v30", "v20"]
    assert stats.truths == 4 and stats.seconds.get("truth", 0) > 0
    assert stats.truth_reads >= 2  # those two were made by the other process, then read
    monkeypatch.setattr(sweep.TruthsAhead, "start", lambda self, s: None)
    in_line, line_stats = _run(preset, tmp_path / "line")
    assert line_stats.truths == 4 and line_stats.truth_reads == 0
    pd.testing.assert_frame_equal(ahead, in_line)
    assert stats.floors == line_stats.floors


def test_a_warm_rerun_makes_nothing_ahead(tmp_path, monkeypatch):
    preset = _preset(tmp_path)
    _run(preset, tmp_path)
    started: list[str] = []
    _, stats = _run(preset, tmp_path, monkeypatch, started)
    assert started == [] and stats.renders == 0 and stats.truths == 0
