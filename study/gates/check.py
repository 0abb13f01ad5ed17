"""The shader-quality regression gate: ``pom-study check``.

A fixed small suite (the scenes ``scenes/suites/check_*.toml``, 64 px, a handful of
built-in methods at a few step counts, :func:`default_suite`) is rendered, every metric of docs/metrics.md is
computed against the truth with :func:`study.core.metrics.compute`, and each value is compared
with the committed baseline ``study/data/baseline/check.json`` under the per-metric tolerances
of :data:`TOLERANCES` (derived from the metric registry, :data:`study.core.metrics.METRICS`).
A value that moved in its bad direction by more than its tolerance is a **regression**
(exit 1); one that moved the good way is an improvement (reported, passes); a render or a
metric that appeared or disappeared fails too, because the suite or a metric's definition
changed and the baseline must be rewritten on purpose (``--update``, which prints the same
table as the diff it writes).

Truths and metric rows are cached (:mod:`study.core.cache`), so a rerun with nothing changed
renders nothing; a changed shader or source file re-renders only what it touches. The
runs are deterministic on one machine (llvmpipe, one Mitsuba variant); the tolerances are
there for the small numeric noise between Mesa or Mitsuba builds and variants, and are
far below what a real change of a method does. Timings are never gated.

``method_files`` (``--method-file pom=path.glsl``) renders a suite method from another
file under the same name: the way to ask "would this shader pass the gate?", and how the
tests prove the gate fails on a worse shader.
"""

from __future__ import annotations

import functools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from study import __version__
from study.core import drive, metrics
from study.core.cache import (
    CODE_SOURCES,
    REPO_ROOT,
    Cache,
    require_keys,
    require_numbers,
    write_text_atomic,
)
from study.core.errors import UsageError
from study.core.paths import SCENES_DIR, data_dir
from study.core.scene import load_scene

SUITE_DIR = SCENES_DIR / "suites"
DEFAULT_BASELINE = data_dir() / "baseline" / "check.json"
DEFAULT_OUT = Path("results") / "check"
MAX_TABLE_ROWS = 50  # longer tables go to <out>/changes.txt


@dataclass(frozen=True)
class SuiteMethod:
    """One method of the suite: its name, the step counts it is rendered at (empty for a
    method without a main parameter) and whether its own default is rendered too."""

    name: str
    steps: tuple[int, ...] = ()
    default: bool = False
    volume: bool = False  # also its last step count in the volume mode (a side-entry method)


@dataclass(frozen=True)
class Suite:
    """What the gate renders: scene files in ``scenes/suites/`` x methods, with the truth
    options of every setting."""

    scenes: tuple[str, ...]
    methods: tuple[SuiteMethod, ...]
    truth_spp: int = 256
    shadow_rays: int = 8
    mesh_refine: int = 1


SUITE_SCENES = ("check_bricks", "check_stairs", "check_spikes")
# Step counts where a method's differ from SUITE_DEFAULT_STEPS; every method of the registry
# is in the suite (a new .glsl file is gated as soon as it lands), with its own default too
# where that is adaptive (a main parameter whose default is 0: pom, quadtree).
SUITE_STEPS = {"secant": (8,), "contact": (8,)}
SUITE_DEFAULT_STEPS = (4, 16)


@functools.cache
def default_suite() -> Suite:
    """The gate's suite: :data:`SUITE_SCENES` x every built-in method (``pom_gl``'s folder)."""
    import pom_gl

    methods = []
    for name in pom_gl.list_methods():
        info = pom_gl.method_info(name)
        if info.main_param is None:
            methods.append(SuiteMethod(name))
        else:
            methods.append(SuiteMethod(name, SUITE_STEPS.get(name, SUITE_DEFAULT_STEPS),
                                       default=info.params[info.main_param] == 0,
                                       volume=info.side_entry))
    return Suite(scenes=SUITE_SCENES, methods=tuple(methods))


@dataclass(frozen=True)
class Tolerance:
    """A value may move in its bad direction by ``absolute + relative * |baseline|``."""

    absolute: float
    relative: float = 0.0

    def allowed(self, baseline: float) -> float:
        return self.absolute + self.relative * abs(baseline)


def tolerance_table(registry: tuple[metrics.Metric, ...] | None = None) -> dict[str, Tolerance]:
    """The gate's tolerances, derived from the metric registry (``registry``: default
    :data:`study.core.metrics.METRICS`, where the values and the reasons for their sizes
    live): {metric: Tolerance} for every gated metric, in registry order."""
    reg = metrics.METRICS if registry is None else registry
    return {m.name: Tolerance(*m.tolerance) for m in reg if m.tolerance is not None}


TOLERANCES: dict[str, Tolerance] = tolerance_table()
NOT_GATED = tuple(m.name for m in metrics.METRICS if m.tolerance is None)
HIGHER_IS_BETTER = frozenset(m.name for m in metrics.METRICS if not m.lower_is_better)

# what a cached row depends on besides its inputs: whole folders, so no file can be left
# out (a gate must never pass on a stale row): pom_gl, the core and the gates
CHECK_SOURCES = (*CODE_SOURCES, "study/gates")


# -- the suite ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Render:
    """One render of the suite. ``key`` names it in the baseline:
    ``scene/view/light label``, e.g. ``check_bricks/oblique/sun pom 16`` (``... pom 16
    volume`` in the patch's volume mode: the height volume's sides drawn too)."""

    key: str
    setting: drive.Setting
    method: str
    params: tuple[tuple[str, Any], ...]
    label: str
    volume: bool = False


def parse_method_files(pairs: list[str] | None) -> dict[str, Path]:
    """``["pom=path.glsl"]`` -> ``{"pom": Path("path.glsl")}`` (checked to exist)."""
    out: dict[str, Path] = {}
    for pair in pairs or []:
        name, sep, path = pair.partition("=")
        if not sep or not name.strip() or not path.strip():
            raise UsageError(f"--method-file {pair!r}: expected NAME=PATH.glsl")
        p = Path(path.strip()).expanduser()
        if not p.is_file():
            raise FileNotFoundError(f"--method-file {pair!r}: {p} does not exist")
        out[name.strip()] = p.resolve()
    return out


def check_method_files(method_files: dict[str, Path], suite: Suite) -> None:
    """A :class:`UsageError` where a ``--method-file`` NAME is no method of ``suite``."""
    names = [m.name for m in suite.methods]
    unknown = sorted(set(method_files) - set(names))
    if unknown:
        raise UsageError(f"--method-file {', '.join(unknown)}: not a method of the check "
                         f"suite ({', '.join(names)})")


def _jobs(m: SuiteMethod, setting: drive.Setting) -> list[tuple[str, dict[str, Any], bool]]:
    """(label, params, volume) of one suite method on a setting: each step count (with the
    light march as fine where the setting has shadows, as in the sweep), then its default,
    then (on a patch) its last step count in the volume mode."""
    import pom_gl

    info = pom_gl.method_info(m.name)
    if info.main_param is None or not m.steps:
        return [(m.name, {}, False)]

    def params(n: int) -> dict[str, Any]:
        return pom_gl.step_params(info, n, shadow_steps=setting.shadows)

    jobs = [(f"{m.name} {n}", params(n), False) for n in m.steps]
    if m.default:
        jobs.append((f"{m.name} default", {}, False))
    if m.volume and setting.scene.surface.has_volume:
        jobs.append((f"{m.name} {m.steps[-1]} volume", params(m.steps[-1]), True))
    return jobs


def suite_renders(suite: Suite | None = None, method_files: dict[str, Path] | None = None,
                  notes: list[str] | None = None) -> list[Render]:
    """Every render of ``suite``, in order. ``method_files`` maps a suite method name to a
    file that is rendered in its place, under its name; parameters the file does not
    declare are left out (and said in ``notes``)."""
    import pom_gl

    suite = suite or default_suite()
    method_files = dict(method_files or {})
    check_method_files(method_files, suite)
    notes = notes if notes is not None else []
    renders: list[Render] = []
    for scene_name in suite.scenes:
        scene = load_scene(SUITE_DIR / f"{scene_name}.toml")
        for setting in drive.settings_of(scene, suite.truth_spp, suite.shadow_rays,
                                         suite.mesh_refine):
            for m in suite.methods:
                for label, params, volume in _jobs(m, setting):
                    method: str = m.name
                    if m.name in method_files:
                        method = str(method_files[m.name])
                        declared = pom_gl.method_params(method)
                        dropped = sorted(set(params) - set(declared))
                        if dropped and not any(n.startswith(f"{m.name}: ") for n in notes):
                            notes.append(f"{m.name}: {method} does not declare "
                                         f"{', '.join(dropped)}; rendered with its defaults")
                        params = {k: v for k, v in params.items() if k in declared}
                    renders.append(Render(
                        key=f"{setting.label()} {label}", setting=setting, method=method,
                        params=tuple(sorted(params.items())), label=label, volume=volume,
                    ))
    return renders


# -- measuring -----------------------------------------------------------------------------


def _stored(value: Any) -> Any:
    """A metric value as the baseline stores it: 6 significant digits, inf as a string."""
    if value is None:
        return None
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, int):
        return value
    v = float(value)
    if math.isnan(v):
        return None
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return float(f"{v:.6g}")


def _value(stored: Any) -> float | None:
    """A stored value as a number (``"inf"`` -> inf); None stays None."""
    return None if stored is None else float(stored)


def row_key(cache: Cache, render: Render) -> str:
    import pom_gl

    inputs = {"setting": render.setting, "method": render.method, "params": render.params}
    if render.volume:  # the flat mode's keys stay as they were
        inputs["volume"] = True
    return cache.key("check_row", inputs, [*CHECK_SOURCES,
                                           *pom_gl.method_info(render.method).sources])


def check_row(row: Any) -> None:
    """Schema of a cached gate row (raises BadEntry: the render is done again)."""
    require_keys(row, TOLERANCES, "check_row")
    require_numbers(row, TOLERANCES, "check_row")


def render_row(render: Render, cache: Cache, truth=None) -> dict[str, Any]:
    """The gated metrics of one render (not cached here): {metric: stored value}."""
    setting = render.setting
    truth = truth if truth is not None else drive.truth_of(setting, cache)
    bufs, stats = drive.render_pom(setting, render.method, dict(render.params), cache,
                                   volume=render.volume)
    m = drive.score(setting, truth, bufs, cache)
    for k in metrics.RENDERER_STATS:  # gate-only values from the renderer's stats
        m[k] = stats[k]
    return {k: _stored(m[k]) for k in TOLERANCES}


@dataclass
class Measured:
    rows: dict[str, dict[str, Any]]
    rendered: int = 0
    cached: int = 0
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)


def measure(cache: Cache, suite: Suite | None = None, method_files: dict[str, Path] | None = None,
            progress: bool = False) -> Measured:
    """Render (or load from the cache) every row of the suite."""
    t0 = time.perf_counter()
    notes: list[str] = []
    renders = suite_renders(suite, method_files, notes)
    out = Measured(rows={}, notes=notes)
    truths: dict[str, Any] = {}
    for k, r in enumerate(renders):
        if progress:
            print(f"\r  [{k + 1}/{len(renders)}] {r.key:<50}", end="", file=sys.stderr,
                  flush=True)
        key = row_key(cache, r)
        row = cache.load_json("check_row", key, validate=check_row)
        if row is None:
            label = r.setting.label()
            if label not in truths:
                truths[label] = drive.truth_of(r.setting, cache)
            row = render_row(r, cache, truths[label])
            cache.save_json("check_row", key, row)
            out.rendered += 1
        else:
            out.cached += 1
        out.rows[r.key] = row
    if progress:
        print("\r" + " " * 64 + "\r", end="", file=sys.stderr, flush=True)
    out.seconds = time.perf_counter() - t0
    return out


# -- comparing -----------------------------------------------------------------------------


@dataclass(frozen=True)
class Change:
    """One compared value. ``verdict``: ``worse`` / ``better`` (beyond tolerance),
    ``within`` (differs, inside tolerance), ``missing`` / ``new`` (a render),
    ``emptied`` / ``filled`` (a metric stopped or started applying)."""

    key: str
    metric: str
    baseline: Any
    now: Any
    allowed: float | None
    verdict: str

    @property
    def fails(self) -> bool:
        return self.verdict not in ("better", "within")


def compare_value(metric: str, baseline: Any, now: Any) -> tuple[str, float | None] | None:
    """(verdict, allowed) for one metric, or None when it did not change at all."""
    b, n = _value(baseline), _value(now)
    if b is None and n is None:
        return None
    if b is None:
        return "filled", None
    if n is None:
        return "emptied", None
    if b == n:
        return None
    tol = TOLERANCES[metric].allowed(b) if math.isfinite(b) else 0.0
    worse = n - b if metric not in HIGHER_IS_BETTER else b - n  # > 0: moved the bad way
    if not math.isfinite(worse):  # inf vs finite: a PSNR of identical images lost or won
        return ("worse" if worse > 0 else "better"), tol
    if worse > tol:
        return "worse", tol
    if -worse > tol:
        return "better", tol
    return "within", tol


def compare(baseline: dict[str, dict[str, Any]], rows: dict[str, dict[str, Any]]
            ) -> list[Change]:
    """Every value that differs between the baseline rows and this run's rows."""
    changes: list[Change] = []
    for key in sorted(set(baseline) | set(rows)):
        if key not in rows:
            changes.append(Change(key, "*", "present", "absent", None, "missing"))
            continue
        if key not in baseline:
            changes.append(Change(key, "*", "absent", "present", None, "new"))
            continue
        for metric in TOLERANCES:
            b, n = baseline[key].get(metric), rows[key].get(metric)
            c = compare_value(metric, b, n)
            if c is not None:
                changes.append(Change(key, metric, b, n, c[1], c[0]))
    return changes


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    if isinstance(v, int):
        return str(v)
    return f"{v:.4g}"


VERDICT_WORDS = {
    "worse": "WORSE", "better": "better", "within": "within", "missing": "MISSING",
    "new": "NEW", "emptied": "EMPTIED", "filled": "FILLED",
}


def format_changes(changes: list[Change], include_within: bool = False) -> str:
    """The table of what changed: regressions first, then improvements."""
    shown = [c for c in changes if include_within or c.verdict != "within"]
    if not shown:
        return ""
    order = {"worse": 0, "missing": 1, "new": 2, "emptied": 3, "filled": 4, "better": 5,
             "within": 6}
    shown.sort(key=lambda c: (order[c.verdict], c.key, c.metric))
    header = ("render", "metric", "baseline", "now", "change", "allowed", "verdict")
    lines = []
    for c in shown:
        delta = "-"
        if c.metric != "*":
            b, n = _value(c.baseline), _value(c.now)
            if b is not None and n is not None and math.isfinite(n - b):
                delta = f"{n - b:+.4g}"
        lines.append((c.key, c.metric, _fmt(c.baseline), _fmt(c.now), delta,
                      "-" if c.allowed is None else f"{c.allowed:.3g}", VERDICT_WORDS[c.verdict]))
    widths = [max(len(r[i]) for r in [header, *lines]) for i in range(len(header))]

    def fmt_row(r: tuple[str, ...]) -> str:
        left = [r[0].ljust(widths[0]), r[1].ljust(widths[1])]
        right = [r[i].rjust(widths[i]) for i in range(2, 6)]
        return "  " + "  ".join([*left, *right, r[6]])

    return "\n".join([fmt_row(header), *(fmt_row(r) for r in lines)])


def summarize(changes: list[Change]) -> dict[str, int]:
    out = {v: 0 for v in VERDICT_WORDS}
    for c in changes:
        out[c.verdict] += 1
    return out


# -- the baseline file ---------------------------------------------------------------------


def provenance() -> dict[str, Any]:
    import pom_gl
    from study.core.variant import active_variant
    from study.experiments.sweep import git_commit

    return {
        "gl_renderer": pom_gl.gl_renderer(),
        "mitsuba_variant": active_variant().name,
        "package_version": __version__,
        "git_commit": git_commit(),
    }


def load_baseline(path: Path) -> dict[str, Any]:
    """The baseline file as a dict with ``rows`` (key -> {metric: value})."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no check baseline at {path}; write one with "
                                "`pom-study check --update` and commit it")
    try:
        data = json.loads(path.read_text())
    except ValueError as exc:
        raise ValueError(f"{path}: not a check baseline ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("rows"), dict):
        raise ValueError(f"{path}: not a check baseline (no 'rows' table)")
    return data


def write_baseline(path: Path, rows: dict[str, dict[str, Any]], suite: Suite | None = None
                   ) -> None:
    """Rewrite the baseline atomically (sorted, one value per line: readable diffs)."""
    suite = suite or default_suite()
    data = {
        "about": "Baseline of `pom-study check` (study/gates/check.py). Written by "
                 "`pom-study check --update`; do not edit by hand.",
        "written_by": provenance(),
        "suite": {
            "scenes": list(suite.scenes),
            "methods": [[m.name, list(m.steps), m.default] for m in suite.methods],
            "truth_spp": suite.truth_spp, "shadow_rays": suite.shadow_rays,
            "mesh_refine": suite.mesh_refine,
        },
        "tolerances": {k: [t.absolute, t.relative] for k, t in TOLERANCES.items()},
    }
    # one line per top-level entry and per render: a changed render is a one-line diff
    lines = ["{"]
    lines += [f" {json.dumps(k)}: {json.dumps(v)}," for k, v in data.items()]
    lines.append(' "rows": {')
    keys = sorted(rows)
    for i, k in enumerate(keys):
        sep = "," if i + 1 < len(keys) else ""
        lines.append(f"  {json.dumps(k)}: {json.dumps(dict(sorted(rows[k].items())))}{sep}")
    lines += [" }", "}"]
    # the one file a command exists to rewrite, the file it read: not a product (the
    # installed package's copy is refused up front, in main)
    write_text_atomic(Path(path), "\n".join(lines) + "\n", product=False)


# -- images for a person to look at ----------------------------------------------------------


def write_failure_images(changes: list[Change], cache: Cache, out_dir: Path,
                         method_files: dict[str, Path] | None = None) -> list[Path]:
    """For every render with a failing value: truth | method | UV error | silhouette."""
    from study.core import buffers as buffers_mod
    from study.experiments.sweep import error_strip

    failing = {c.key for c in changes if c.fails and c.verdict != "missing"}
    paths = []
    for r in suite_renders(default_suite(), method_files):
        if r.key not in failing:
            continue
        truth = drive.truth_of(r.setting, cache)
        bufs, _ = drive.render_pom(r.setting, r.method, dict(r.params), cache,
                                   volume=r.volume)
        shape = drive.depth_map(r.setting.scene, cache).shape
        name = r.key.replace("/", "__").replace(" ", "_") + ".png"
        paths.append(buffers_mod.save_png(Path(out_dir) / name,
                                          error_strip(truth.buffers, bufs, shape)))
    return paths


# -- the verb --------------------------------------------------------------------------------


def describe(cache: Cache, method_files: dict[str, Path] | None = None) -> str:
    notes: list[str] = []
    renders = suite_renders(default_suite(), method_files, notes)
    lines = [f"check suite: {len(default_suite().scenes)} scenes, "
             f"{len({r.setting.label() for r in renders})} settings, {len(renders)} renders"]
    n_cached = 0
    for r in renders:
        cached = cache.has("check_row", row_key(cache, r), "json")
        n_cached += cached
        src = "" if r.method == r.label.split()[0] else f"  <- {r.method}"
        lines.append(f"  {r.key:<46} {'cached' if cached else 'to render'}{src}")
    lines.append(f"total: {n_cached} of {len(renders)} rows cached")
    lines.extend(f"note: {n}" for n in notes)
    return "\n".join(lines)


def _print_table(table: str, out_dir: Path) -> bool:
    """Print the table of changes (the first MAX_TABLE_ROWS rows; all of them go to
    ``out_dir/changes.txt`` when there are more). False when there is nothing to show."""
    if not table:
        return False
    lines = table.splitlines()
    print("\n".join(lines[: MAX_TABLE_ROWS + 1]))
    if len(lines) > MAX_TABLE_ROWS + 1:
        path = out_dir / "changes.txt"
        write_text_atomic(path, table + "\n")
        print(f"  ... and {len(lines) - MAX_TABLE_ROWS - 1} more rows: the full table is in {path}")
    return True


def _update_baseline(baseline_path: Path, measured: Measured, run_line: str, out_dir: Path) -> int:
    """``check --update``: rewrite the baseline from this run and print what moved against
    the old one (or that there was none). Returns the exit status, 0."""
    old = {}
    if baseline_path.exists():
        old = load_baseline(baseline_path)["rows"]
    changes = compare(old, measured.rows) if old else []
    write_baseline(baseline_path, measured.rows)
    print(f"pom-study check --update: {run_line}")
    if not old:
        print(f"no earlier baseline; wrote {baseline_path} with {len(measured.rows)} renders")
        return 0
    counts = summarize(changes)
    if not _print_table(format_changes(changes), out_dir):
        print("no value moved beyond its tolerance")
    print(f"diff against the old baseline: {counts['worse']} worse, {counts['better']} "
          f"better, {counts['within']} within tolerance, {counts['new']} new renders, "
          f"{counts['missing']} removed")
    print(f"wrote {baseline_path} ({len(measured.rows)} renders); commit it with the change")
    return 0


def _print_failure(changes: list[Change], failing: list[Change], cache: Cache, out_dir: Path,
                   method_files: dict[str, Path], baseline_path: Path) -> None:
    """The failing gate's tail: the error strips written for the failing renders and the
    FAIL line saying how to update the baseline if the change is intended."""
    images = write_failure_images(changes, cache, out_dir, method_files)
    if images:
        print(f"wrote {len(images)} error strips (truth | method | UV error | silhouette) "
              f"to {out_dir}/")
    keys = sorted({c.key for c in failing})
    print(f"FAIL: {len(failing)} values in {len(keys)} renders regressed. If the change "
          "is intended, run `pom-study check --update` and commit "
          f"{baseline_path.relative_to(REPO_ROOT) if baseline_path.is_relative_to(REPO_ROOT) else baseline_path}.")


def _compare_baseline(baseline_path: Path, measured: Measured, run_line: str, cache: Cache,
                      out_dir: Path, method_files: dict[str, Path], t0: float) -> int:
    """The gate itself: compare this run with the baseline, print the table of changes
    and the counts, and on a regression the error strips. Returns the exit status."""
    data = load_baseline(baseline_path)
    changes = compare(data["rows"], measured.rows)
    counts = summarize(changes)
    failing = [c for c in changes if c.fails]
    print(f"pom-study check: {run_line}, against {baseline_path}")
    then = data.get("written_by", {})
    now = provenance()
    for k in ("gl_renderer", "mitsuba_variant"):
        if then.get(k) and then.get(k) != now[k]:
            print(f"note: the baseline was written with {k} {then[k]!r}, this run uses "
                  f"{now[k]!r}; differences within tolerance are expected")
    _print_table(format_changes(changes), out_dir)
    n_values = sum(len(r) for r in measured.rows.values())
    print(f"{n_values} values compared: {counts['worse']} worse, {counts['better']} better, "
          f"{counts['within']} within tolerance, {counts['missing']} renders missing, "
          f"{counts['new']} new, {counts['emptied'] + counts['filled']} metrics that "
          "stopped or started applying")
    if failing:
        _print_failure(changes, failing, cache, out_dir, method_files, baseline_path)
        print(f"check took {time.perf_counter() - t0:.1f} s")
        return 1
    print(f"PASS ({time.perf_counter() - t0:.1f} s)")
    return 0


def refuse_installed_baseline(path: Path) -> None:
    """``--update`` writes the baseline: refused (ValueError) where that file lies inside
    the installed package (site-packages), which is no folder the user chose; a checkout
    updates its own ``study/data/baseline/``."""
    from study.core.cache import in_checkout

    package = Path(__file__).resolve().parents[1]  # study/gates/check.py -> study/
    if not in_checkout() and Path(os.path.realpath(path)).is_relative_to(package):
        raise ValueError(
            f"--update would rewrite {path}, inside the installed package {package}; "
            "pom-study writes only under the folders you chose: give --baseline FILE "
            "outside the package (from a checkout, --update rewrites its "
            "study/data/baseline/check.json)")


@dataclass(frozen=True)
class CheckRequest:
    """What ``pom-study check`` does (study/cli/check.py fills every field): ``baseline`` the
    baseline file (None: :data:`DEFAULT_BASELINE`), ``update`` rewrite it, ``method_files``
    the NAME=PATH substitutes as typed, ``out`` where failing renders' strips go,
    ``dry_run`` list the suite only; ``cache_dir`` (None: the default) and ``no_cache``."""

    baseline: str | None
    update: bool
    method_files: tuple[str, ...]
    out: str
    dry_run: bool
    cache_dir: str | None
    no_cache: bool


def main(request: CheckRequest) -> int:
    """``pom-study check``: the gate's verdict (0 pass, 1 a regression), or the baseline
    rewritten (``update``), or the plan (``dry_run``)."""
    cache = Cache(request.cache_dir, enabled=not request.no_cache)
    method_files = parse_method_files(list(request.method_files))
    check_method_files(method_files, default_suite())  # before any render
    baseline_path = Path(request.baseline) if request.baseline else DEFAULT_BASELINE
    if request.update and method_files:
        raise UsageError("--update with --method-file would write a substitute shader's "
                         "numbers into the baseline; update from the built-in methods only")
    if request.update:
        refuse_installed_baseline(baseline_path)
    if request.dry_run:
        print(describe(cache, method_files))
        return 0
    from study.core.paths import output_dir
    from study.core.variant import active_variant

    output_dir(request.out, "--out")
    active_variant(cache)  # the first call decides; its probe is kept in this cache
    t0 = time.perf_counter()
    measured = measure(cache, default_suite(), method_files, progress=sys.stderr.isatty())
    for note in measured.notes:
        print(f"note: {note}")
    run_line = (f"{len(measured.rows)} renders ({measured.rendered} rendered, "
                f"{measured.cached} from cache) in {measured.seconds:.1f} s")
    if request.update:
        return _update_baseline(baseline_path, measured, run_line, Path(request.out))
    return _compare_baseline(baseline_path, measured, run_line, cache, Path(request.out),
                             method_files, t0)

