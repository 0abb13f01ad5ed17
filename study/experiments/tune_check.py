"""``pom-study tune --check SCHEDULE.json --scenes my.toml``: a tuned schedule on a user's maps
(docs/tune.md, Checking a schedule on your maps).

A schedule is fit on some maps; nothing makes it right on another. The check renders the
schedule's method file (``tuned_<method>.glsl`` beside schedule.json) on every view of the
user's scenes, with no light, against the truth, scores each view with the metric and the
target the schedule was fit for (schedule.json's ``target``), and prints the pass rate, each
failing view by name with its value against the target, and the worst view. Before any render
it compares each user map's statistics (:func:`study.experiments.tune.map_statistics`) with
the fit maps' (schedule.json's ``fit_maps``) and warns, one line per statistic, where a map
is harder than every fit map.

Exit status: 0 when every view meets the target, 3 when any misses (as ``pom-study stress``
exits for a failed check), 1 for an error in a file (the schedule, a scene), 2 for a
command-line value wrong in itself.
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from study.core import drive
from study.core.cache import Cache
from study.experiments import tune

FAILED = 3  # the exit status when a view misses the target
MARGIN = 0.10  # a statistic warns when it exceeds the fit maps' largest by more than this
RECORD_KEYS = ("method", "main_parameter", "form", "constants", "target")
TRUTH_KEYS = ("truth_spp", "shadow_rays", "mesh_refine")  # schedule.json's truth_options


@dataclass(frozen=True)
class CheckRequest:
    """What ``pom-study tune --check`` checks (study/cli/tune.py fills every field):
    ``schedule`` the schedule.json a tune wrote, ``scenes`` scene names or files (every
    view of each), ``size`` the views' longest side in pixels (None: the scenes' own),
    ``preset`` whose truth options score a schedule that records none (format 1),
    ``cache_dir`` (None: the default) and ``no_cache``."""

    schedule: str
    scenes: tuple[str, ...]
    size: int | None
    preset: str
    cache_dir: str | None
    no_cache: bool


@dataclass(frozen=True)
class Loaded:
    """A schedule.json, checked: the ``record`` as read, its ``target``, the ``method_file``
    to render (beside it, or None: rebuilt from the record) and its ``schedule``."""

    path: Path
    record: dict[str, Any]
    target: tune.Target
    schedule: tune.Schedule
    method_file: Path | None


def _refuse(path: Path, what: str) -> ValueError:
    return ValueError(f"{path}: {what}")


def load_schedule(path: str | Path) -> Loaded:
    """Read and check a schedule.json (:func:`study.experiments.tune.write_outputs`'s):
    anything that is not one (no such file, not JSON, keys missing, another format or
    format version, a target or constants it cannot hold) is one ValueError naming the
    file and what was expected."""
    path = Path(path)
    if not path.is_file():
        raise _refuse(path, "no such schedule file (expected the schedule.json that "
                            "`pom-study tune` writes)")
    try:
        record = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise _refuse(path, f"not JSON ({exc}); expected the schedule.json that "
                            "`pom-study tune` writes") from None
    missing = [k for k in RECORD_KEYS if not isinstance(record, dict) or k not in record]
    if missing:
        raise _refuse(path, "not a pom-study tune schedule: no "
                            + ", ".join(repr(k) for k in missing)
                            + " (expected the schedule.json that `pom-study tune` writes)")
    _check_format(path, record)
    target = _target_of(path, record["target"])
    form = record["form"]
    if form not in tune.FORMS:
        raise _refuse(path, f"form {form!r}: expected one of {', '.join(tune.FORMS)}")
    try:
        if not _numbers(record["constants"]):
            raise ValueError("expected numbers")
        schedule = tune.Schedule.from_record(form, dict(record["constants"]))
        schedule.glsl()  # every constant of the form present
    except (KeyError, TypeError, ValueError) as exc:
        raise _refuse(path, f"constants {record['constants']!r} of form {form!r}: "
                            f"{type(exc).__name__} {exc}") from None
    files = record.get("files") if isinstance(record.get("files"), list) else []
    tuned = [f for f in files if isinstance(f, str) and f.startswith("tuned_")
             and f.endswith(".glsl") and Path(f).name == f]
    beside = path.parent / tuned[0] if tuned else None
    return Loaded(path, record, target, schedule,
                  beside if beside is not None and beside.is_file() else None)


def _numbers(value: Any) -> bool:
    """Whether ``value`` (a form's constants) holds only numbers, in lists and dicts."""
    if isinstance(value, dict):
        return all(_numbers(v) for v in value.values())
    if isinstance(value, list):
        return all(_numbers(v) for v in value)
    return isinstance(value, (int, float)) and not isinstance(value, bool) and \
        math.isfinite(value)


def _check_format(path: Path, record: dict[str, Any]) -> None:
    """A format 2 schedule (its ``format`` and ``format_version``, and ``fit_maps`` with
    every statistic), or one from before the format had a version (no such keys)."""
    if "format" not in record and "format_version" not in record:
        return  # format 1: the schedules written before the fit maps were recorded
    if record.get("format") != tune.SCHEDULE_FORMAT:
        raise _refuse(path, f"format {record.get('format')!r}: expected "
                            f"{tune.SCHEDULE_FORMAT!r}")
    version = record.get("format_version")
    if version != tune.SCHEDULE_VERSION or isinstance(version, bool):
        raise _refuse(path, f"format_version {version!r}: this pom-study reads version "
                            f"{tune.SCHEDULE_VERSION} (or a schedule from before versions); "
                            "rerun `pom-study tune` with this version")
    maps = record.get("fit_maps")
    keys = ("scene", *tune.MAP_STATISTICS)
    if not isinstance(maps, list) or not maps or not all(
            isinstance(m, dict) and all(k in m for k in keys) and all(
                isinstance(m[k], (int, float)) and not isinstance(m[k], bool)
                for k in tune.MAP_STATISTICS) for m in maps):
        raise _refuse(path, "fit_maps: expected a list of the fit maps, each with "
                            + ", ".join(keys))
    options = record.get("truth_options")
    if not isinstance(options, dict) or not all(
            isinstance(options.get(k), int) and not isinstance(options.get(k), bool)
            and options[k] >= 1 for k in TRUTH_KEYS):
        raise _refuse(path, f"truth_options {options!r}: expected "
                            + ", ".join(f"{k!r}" for k in TRUTH_KEYS) + ", integers >= 1")


def _target_of(path: Path, target: Any) -> tune.Target:
    terms = target.get("terms") if isinstance(target, dict) else None
    columns = set(tune.TARGET_KEYS.values())
    if not isinstance(terms, dict) or not terms or not all(
            c in columns and isinstance(v, (int, float)) and not isinstance(v, bool)
            and math.isfinite(v) and v > 0 for c, v in terms.items()):
        raise _refuse(path, f"target {target!r}: expected {{'terms': {{COLUMN: LIMIT}}}}, "
                            f"COLUMN one of {', '.join(sorted(columns))}, LIMIT a number > 0")
    return tune.Target(tuple((c, float(v)) for c, v in terms.items()))


# -- the maps ----------------------------------------------------------------------------

def map_warnings(scene_name: str, stats: dict[str, float], fit_maps: list[dict[str, Any]]
                 ) -> list[str]:
    """One line per statistic of :data:`study.experiments.tune.MAP_STATISTICS` in which the
    map ``stats`` exceeds every fit map by more than :data:`MARGIN` (a map smoother or
    shallower than the fit maps is not warned about: it is easier to march)."""
    lines = []
    for key, meaning in tune.MAP_STATISTICS.items():
        values = [float(m[key]) for m in fit_maps]
        lo, hi = min(values), max(values)
        if stats[key] > hi * (1 + MARGIN) + 1e-9:
            span = f"{_g(lo)} to {_g(hi)}" if lo != hi else _g(hi)
            on = ", ".join(str(m["scene"]) for m in fit_maps)
            lines.append(f"warning: {scene_name}: {key} {_g(stats[key])} is outside the fit "
                         f"maps' range {span} ({on}): {meaning}")
    return lines


def view_warnings(scene, depth_shape: tuple[int, int], views, fewest: list[dict[str, Any]]
                  ) -> list[str]:
    """One line per view whose ray crosses more texels on its way to depth 1 (the
    schedule's ``texels``, ``depth_scale * N / tan(elevation)`` at the view's center) than
    every fit setting's by more than :data:`MARGIN`: past them a schedule's step count is
    an extrapolation (the texel form's is clamped at its ``hi``)."""
    known = [(float(f["texels"]), str(f.get("setting", "?"))) for f in fewest
             if isinstance(f, dict) and isinstance(f.get("texels"), (int, float))]
    if not known:
        return []
    most, where = max(known)
    lines = []
    for v in views:
        t = scene.depth_scale * max(depth_shape) / max(math.tan(math.radians(v.elevation)),
                                                        1e-6)
        if t > most * (1 + MARGIN) + 1e-9:
            lines.append(f"warning: {scene.name}/{v.name}: its ray crosses {_g(t)} texels down "
                         f"to depth 1 (depth_scale * N / tan(elevation {v.elevation:g})), "
                         f"more than any fit setting's, at most {_g(most)} ({where})")
    return lines


def _g(v: float) -> str:
    return f"{v:.3g}"


def _views(scene, size: int | None):
    """The scene's views, their longest side ``size`` pixels where given (aspect kept)."""
    if not size:
        return scene.views
    out = []
    for v in scene.views:
        k = size / max(v.width, v.height)
        out.append(replace(v, width=max(1, round(v.width * k)),
                           height=max(1, round(v.height * k))))
    return tuple(out)


def _load_scenes(refs: tuple[str, ...]) -> list:
    from study.core.scene import load_scene

    scenes, names = [], set()
    for ref in refs:
        scene = load_scene(ref)
        if scene.surface.sweep_only:
            raise ValueError(f"--scenes {ref}: a curved surface; a schedule is tuned and "
                             "checked on the patch")
        if scene.name in names:
            raise ValueError(f"--scenes {ref}: its name '{scene.name}' is given twice "
                             "(views are named by scene): rename it")
        names.add(scene.name)
        scenes.append(scene)
    return scenes


# -- the check ---------------------------------------------------------------------------

def verdict(rows: list[dict[str, Any]], target: tune.Target) -> list[str]:
    """The lines after the renders: the pass rate, each failing view with its value(s)
    against the target, and the worst view (by its largest value / limit)."""
    failing = [r for r in rows if not r["met"]]
    lines = [f"tune --check: {len(rows) - len(failing)} of {len(rows)} views meet "
             f"{target.text()} ({100 * (len(rows) - len(failing)) / len(rows):.0f}%)"]
    for r in failing:
        lines.append(f"FAIL {r['view']} (elevation {r['elevation']:g}, azimuth "
                     f"{r['azimuth']:g}): {_against(r, target)}")
    worst = max(rows, key=lambda r: _ratio(r, target))
    lines.append(f"worst view: {worst['view']}: {_against(worst, target)}")
    return lines


def _ratio(row: dict[str, Any], target: tune.Target) -> float:
    v = [row[c] for c, _ in target.terms]
    if any(x is None for x in v):
        return math.inf  # no pixel both renderers cover: a miss no number measures
    return max(x / limit for x, (_, limit) in zip(v, target.terms, strict=True))


def _against(row: dict[str, Any], target: tune.Target) -> str:
    parts = []
    for column, limit in target.terms:
        v = row[column]
        if v is None:
            parts.append(f"{column} empty (no pixel both renderers cover), target <= {limit:g}")
        else:
            parts.append(f"{column} {v:.3g} {'<=' if v <= limit else '>'} {limit:g}")
    return "; ".join(parts)


def check(loaded: Loaded, scenes: list, size: int | None, truth: tuple[int, int, int],
          cache: Cache, log=print) -> list[dict[str, Any]]:
    """Every view of ``scenes`` rendered with the schedule's method file and scored against
    its truth (``truth``: spp, shadow rays, mesh refinement): one row per view (``view``
    ``scene/view``, elevation, azimuth, ``met``, the metrics of
    :data:`study.experiments.tune.ROW_KEYS`)."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="pom-study-tune-check-") as tmp:
        renders = tune.Renders(cache, Path(tmp))
        path = loaded.method_file
        if path is None:  # not beside schedule.json: rebuilt from the record
            path = renders.method(loaded.record["method"], loaded.schedule)
        for scene in scenes:
            res = tune.map_resolution(scene, cache)
            for view in _views(scene, size):
                ts = tune.TuneSetting(drive.Setting(scene, view, None, *truth), "check", res)
                r = renders.row(ts, path)
                rows.append({"view": f"{scene.name}/{view.name}",
                             "elevation": float(view.elevation),
                             "azimuth": float(view.azimuth), "met": loaded.target.met(r), **r})
        log(f"tune --check: {renders.rendered} renders, {renders.cached} cached")
    return rows


def _method_file_or_rebuild(loaded: Loaded) -> str:
    """What is rendered, for the header line; refuses a schedule whose method file is not
    beside it and whose method is no built-in to rebuild it from."""
    if loaded.method_file is not None:
        return str(loaded.method_file)
    import pom_gl

    method = loaded.record["method"]
    if method not in pom_gl.list_methods():
        raise _refuse(loaded.path, f"its method file (tuned_{method}.glsl, listed in "
                                   f"'files') is not beside it, and {method!r} is no "
                                   "built-in method to rebuild it from")
    return f"{method} with the recorded schedule (no tuned_{method}.glsl beside it)"


def main(request: CheckRequest) -> int:
    """``pom-study tune --check``: the warnings, the renders and the verdict printed;
    the exit status (module docstring)."""
    from study.core.scene import load_preset

    loaded = load_schedule(request.schedule)
    what = _method_file_or_rebuild(loaded)
    scenes = _load_scenes(request.scenes)
    cache = Cache(request.cache_dir, enabled=not request.no_cache)
    rec = loaded.record
    options = rec.get("truth_options")
    if isinstance(options, dict):  # checked by load_schedule
        truth = tuple(int(options[k]) for k in TRUTH_KEYS)
    else:
        p = load_preset(request.preset)
        truth = (p.truth_spp, p.shadow_rays, p.mesh_refine)
    fit = rec.get("fit_maps")
    print(f"tune --check: {loaded.path}: {rec['method']}, {rec['form']} "
          f"({loaded.schedule.describe()}), fit for {loaded.target.text()}; rendering {what}")
    for scene in scenes:
        depth = drive.depth_map(scene, cache)
        lines = map_warnings(scene.name, tune.map_statistics(depth, scene.depth_scale),
                             fit) if fit else []
        lines += view_warnings(scene, depth.shape, _views(scene, None),
                               rec.get("fewest_steps") or [])
        for line in lines:
            print(line)
    if not fit:
        print(f"note: {loaded.path} records no fit maps (written before format_version "
              f"{tune.SCHEDULE_VERSION}): the maps are not compared; a rerun of "
              "`pom-study tune` records them")
    rows = check(loaded, scenes, request.size, truth, cache)
    for line in verdict(rows, loaded.target):
        print(line)
    return 0 if all(r["met"] for r in rows) else FAILED
