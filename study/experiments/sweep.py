"""The sweep: scene x view x light x method x step counts -> the results table.

Each (scene, view, light) is a :class:`~study.core.drive.Setting`; its truth is computed once
(and cached) and reused by every method render of it. Each render's metrics row is cached
under a content key, so an interrupted run resumes where it stopped and a warm rerun
renders nothing (the log counts renders done and rows taken from the cache).

Writes ``results/<preset>/results.parquet`` and ``results.csv`` (the columns of docs/metrics.md),
the products the report reads (:mod:`study.experiments.products`: the error images it
shows under ``images/``, its extra tables and arrays under ``products/``; with ``--images``
an error image of every computed render), and ``run.json`` / ``log.txt`` with the options,
versions and counts of the run.
"""

from __future__ import annotations

import contextlib
import functools
import json
import subprocess
import sys
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from study import __version__
from study.core import buffers as buffers_mod
from study.core import drive, flip_worker, metrics
from study.core.cache import (
    BadEntry,
    Cache,
    CacheError,
    Canonical,
    atomic_path,
    canonical,
    code_hash,
    hash_inputs,
    key_with_code,
    require_keys,
    require_numbers,
    write_text_atomic,
)
from study.core.errors import UsageError, as_usage
from study.core.paths import made_here
from study.core.scene import Preset, is_scene_file, load_preset, load_scene
from study.experiments import products
from study.experiments.products import error_strip, strip_path, truth_picture_of

IDENTITY_COLUMNS = ("scene", "view", "elevation", "azimuth", "light", "method", "steps", "params",
                    "surface", "entry")
# entry: "quad" (the patch's top quad, or a curved surface's mesh) or "volume" (the patch's
# volume mode: the height volume's sides drawn too; docs/methods.md, Side entry)
ENTRIES = ("quad", "volume")
# curved surfaces only (docs/curved.md): the UV error in world units, local texel size
CURVED_COLUMNS = ("uv_err_world_mean", "uv_err_world_p95")
PROVENANCE_COLUMNS = ("git_commit", "package_version", "gl_renderer", "mitsuba_variant")
COLUMNS = IDENTITY_COLUMNS + metrics.METRIC_COLUMNS + CURVED_COLUMNS + PROVENANCE_COLUMNS
ROW_SOURCES = products.PRODUCT_SOURCES  # whole folders: none can be left out
# the per-angle table of curved renders (angles.parquet / angles.csv)
ANGLE_COLUMNS = ("scene", "surface", "view", "elevation", "azimuth", "method", "steps",
                 "angle_lo", "angle_hi", "pixels", "hole_px", "false_px", "uv_err_mean",
                 "uv_err_world_mean", "flat_angle", "flat_uv_err_mean", "flat_sil_false_px",
                 "flat_sil_hole_px", "uv_err_excess")
CURVED_METHOD = "pom_curved"  # the curvature-aware POM variant, swept on curved scenes only


@dataclass(frozen=True)
class Job:
    """One render: a method with its parameters. ``steps``: the main step count swept,
    :data:`pom_gl.DEFAULT_STEPS` for the method's own default (POM's adapts to the view
    angle), None for a method without a main step parameter; ``entry`` one of
    :data:`ENTRIES`."""

    method: str
    params: tuple[tuple[str, Any], ...]
    steps: int | str | None
    label: str
    entry: str = "quad"

    def params_dict(self) -> dict[str, Any]:
        return dict(self.params)

    @property
    def table_steps(self) -> int | None:
        """The results table's ``steps``: the swept count, empty (None) where the render
        sets none (a method without one, or at its own default; ``params`` says which)."""
        return self.steps if isinstance(self.steps, int) else None


@dataclass
class Plan:
    preset: Preset
    groups: list[tuple[drive.Setting, list[Job]]] = field(default_factory=list)

    @property
    def total(self) -> int:
        return sum(len(jobs) for _, jobs in self.groups)


def resolve_methods(requested: tuple[str, ...] | list[str], option: str | None = None
                    ) -> list[str]:
    """Method names (``all`` expanded) and .glsl paths, in order, each once. An unknown name
    is a ValueError; given as ``option`` (``--methods``), a :class:`UsageError` naming it."""
    import pom_gl

    known = pom_gl.list_methods()
    out: list[str] = []
    for m in requested:
        if m == "all":
            out.extend(k for k in known if k not in out)
        elif m == CURVED_METHOD:
            path = str(pom_gl.curved_method_path())
            if path not in out:
                out.append(path)
        elif m in known or m.endswith(".glsl"):
            if m not in out:
                out.append(m)
        else:
            import difflib

            near = difflib.get_close_matches(m, known, n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            kind, where = (UsageError, f"{option} {m}: ") if option else (ValueError, "")
            raise kind(f"{where}unknown method '{m}'{hint}; methods: "
                       f"{', '.join([*known, CURVED_METHOD])}")
    return out


def jobs_for(method: str, steps: tuple[int, ...], adaptive: bool, sweep_shadow_steps: bool,
             default_counts: tuple[int, ...] = ()) -> list[Job]:
    """The renders of one method: each step count, plus its own default where that is
    not one of them (POM's view-angle-adaptive 8..50). ``default_counts``: counts this
    method renders only where one is its own default step count (that default is then a
    count's row, not a "default" one)."""
    import pom_gl

    info = pom_gl.method_info(method)
    name = Path(method).stem if method.endswith(".glsl") else method
    if info.main_param is None:
        return [Job(method, (), None, name)]
    default = info.params[info.main_param]
    steps = tuple(sorted({*steps, *(n for n in default_counts if n == default)}))
    jobs = []
    for n in steps:
        params = pom_gl.step_params(info, n, sweep_shadow_steps)
        jobs.append(Job(method, tuple(sorted(params.items())), int(n), f"{name} {n}"))
    if adaptive and default not in steps:
        jobs.append(Job(method, (), pom_gl.DEFAULT_STEPS, f"{name} default"))
    return jobs


def volume_methods(preset: Preset, method_names: list[str]) -> list[str]:
    """The methods swept in the volume mode: the preset's ``volume_methods`` (``"all"``:
    every method of the sweep that supports side entry), each of which must support it;
    none where the preset names none."""
    import pom_gl

    if not preset.volume_methods:
        return []
    names = [m for m in method_names if pom_gl.method_info(m).side_entry] \
        if "all" in preset.volume_methods else []
    try:
        named = resolve_methods([v for v in preset.volume_methods if v != "all"])
    except ValueError as exc:
        raise ValueError(f"{preset.path}: volume_methods: {exc}") from None
    for m in named:
        if not pom_gl.method_info(m).side_entry:
            able = [k for k in pom_gl.list_methods() if pom_gl.method_info(k).side_entry]
            raise ValueError(f"{preset.path}: volume_methods: {m!r} does not support side "
                             f"entry (docs/methods.md, Side entry); methods that do: "
                             f"{', '.join(able)}")
        if m not in names:
            names.append(m)
    return names


def select_scenes(preset: Preset, scenes: list[str] | None = None,
                  curved: bool = False) -> list:
    """The preset's scenes (overrides applied), restricted to ``scenes`` when given.

    ``curved``: also the curved-surface scenes (the sweep's, :func:`build_plan`); without
    it they are left out (the bench and the other verbs measure the patch), and naming one
    in ``scenes`` is an error."""
    chosen = preset.load_scenes()
    if scenes:
        files = [preset.apply(load_scene(s)) for s in scenes if is_scene_file(s)]
        names = [s for s in scenes if not is_scene_file(s)]
        unknown = sorted(set(names) - {s.name for s in chosen})
        if unknown:
            raise ValueError(f"--scenes {' '.join(unknown)}: not in preset '{preset.name}' "
                             f"({', '.join(s.name for s in chosen)}); give a scene file "
                             "(FILE.toml) to run any scene with the preset's settings")
        chosen = [s for s in chosen if s.name in names]
        for scene in files:
            if any(c.name == scene.name for c in chosen):
                raise ValueError(f"--scenes {scene.path}: its name '{scene.name}' is already "
                                 "among the chosen scenes (rows would mix): rename it")
            chosen.append(scene)
    if not curved:
        named = [s.name for s in chosen if s.surface.sweep_only and scenes]
        if named:
            raise ValueError(f"--scenes {' '.join(named)}: a curved surface; only "
                             "`pom-study run` sweeps curved scenes (docs/curved.md)")
        chosen = [s for s in chosen if not s.surface.sweep_only]
    return chosen


def build_plan(preset: Preset, scenes: list[str] | None = None,
               methods: list[str] | None = None, steps: list[int] | None = None) -> Plan:
    chosen = select_scenes(preset, scenes, curved=True)
    method_names = (resolve_methods(methods, "--methods") if methods
                    else resolve_methods(list(preset.methods)))
    step_list = tuple(sorted(set(steps))) if steps else preset.steps
    curved_names, curved_steps = _curved_methods(preset, methods, steps, method_names, step_list)
    patch_names = [m for m in method_names if Path(m).stem != CURVED_METHOD]
    vol_names = volume_methods(preset, patch_names)
    if steps:  # every method of the sweep runs them
        check_step_option(list(dict.fromkeys([*method_names, *curved_names, *vol_names])),
                          step_list, "--steps")
    vol_steps = tuple(sorted(set(steps))) if steps else (preset.volume_steps or step_list)
    plan = Plan(preset)
    checked: set[tuple] = set()
    for scene in chosen:
        names, n_steps = (curved_names, curved_steps) if scene.surface.curved_lists else (
            patch_names, step_list)
        for setting in drive.settings_of(scene, preset.truth_spp, preset.shadow_rays,
                                         preset.mesh_refine):
            jobs = [j for m in names
                    for j in jobs_for(m, n_steps, preset.adaptive, setting.shadows)]
            if scene.surface.has_volume:  # the volume mode is the patch's
                jobs += [replace(j, entry="volume", label=f"{j.label} volume")
                         for m in vol_names
                         for j in jobs_for(m, vol_steps, preset.adaptive, setting.shadows,
                                           () if steps else preset.volume_default_counts)]
            for job in jobs:
                if (job.method, job.params) not in checked:
                    checked.add((job.method, job.params))
                    _check_job(job, "--steps" if steps else f"{preset.path}: steps")
            plan.groups.append((setting, jobs))
    return plan


def check_step_option(methods: list[str], steps: tuple[int, ...] | list[int],
                      option: str) -> None:
    """Step counts given as ``option`` that a method of ``methods`` does not take (under 1,
    past POM_MAX_STEPS) are a :class:`UsageError`, before any work; a method without a
    step count takes any. The methods' files are read (a refused one: its own error)."""
    import pom_gl

    if any(n < 1 for n in steps):
        raise UsageError(f"{option} {list(steps)}: step counts must be >= 1")
    for m in methods:
        info = pom_gl.method_info(m)
        if info.main_param is None:
            continue
        for n in steps:
            with as_usage(pom_gl.ParamError):
                pom_gl.check_params(info, {info.main_param: n}, option)


def _check_job(job: Job, where: str) -> None:
    """Refuse a step count the method does not take (past POM_MAX_STEPS it would run
    clamped while its row says otherwise)."""
    import pom_gl

    info = pom_gl.method_info(job.method)
    params = job.params_dict()
    main = {info.main_param: params.pop(info.main_param)} if info.main_param in params else {}
    pom_gl.check_params(info, main | params, where)  # the swept step count is named first


def _curved_methods(preset: Preset, methods, steps, method_names: list[str],
                    step_list: tuple[int, ...]) -> tuple[list[str], tuple[int, ...]]:
    """Methods and step counts of the curved scenes: the preset's ``curved_methods`` /
    ``curved_steps`` (``--methods`` / ``--steps`` override both), else the patch's; the
    curvature-aware variant :data:`CURVED_METHOD` is always among them."""
    if methods:
        names = list(method_names)
    elif preset.curved_methods:
        names = resolve_methods(list(preset.curved_methods))
    else:
        names = list(method_names)
    names += [m for m in resolve_methods([CURVED_METHOD]) if m not in names]
    n_steps = step_list if steps or not preset.curved_steps else preset.curved_steps
    return names, n_steps


def check_row(row: Any) -> None:
    """Schema of a cached results row (raises BadEntry: the render is done again): every
    identity, metric and provenance column, metrics numbers or empty."""
    require_keys(row, IDENTITY_COLUMNS + metrics.METRIC_COLUMNS + PROVENANCE_COLUMNS, "row")
    require_numbers(row, metrics.METRIC_COLUMNS + CURVED_COLUMNS + ("elevation", "azimuth"),
                    "row")
    if row["entry"] not in ENTRIES:
        raise BadEntry(f"row: entry = {row['entry']!r} is not one of {ENTRIES}")
    for k in ("scene", "view", "method", "params"):
        if not isinstance(row[k], str):
            raise BadEntry(f"row: {k} = {row[k]!r} is not a string")
    if not isinstance(row.get("angle_bins", []), list):
        raise BadEntry("row: angle_bins is not a list")


def check_flat_reference(value: Any) -> None:
    """Schema of a cached flat-patch reference: a list of per-angle dicts."""
    if not isinstance(value, list) or not value:
        raise BadEntry("flat_ref: expected a non-empty list")
    keys = ("angle", "uv_err_mean", "sil_false_px", "sil_hole_px")
    for item in value:
        require_keys(item, keys, "flat_ref")
        require_numbers(item, keys, "flat_ref")


# threads that score a patch setting's renders beside the GL thread (run_group); 0: none
SCORE_THREADS = 2


def row_key(cache: Cache, setting: drive.Setting | Canonical, job: Job) -> str:
    """The row's content key; ``setting`` may be given as its :func:`canonical` form (the
    same key, for a group's many rows)."""
    return row_keys(setting, [job])[0]


def row_keys(setting: drive.Setting | Canonical, jobs: list[Job]) -> list[str]:
    """The content keys of ``jobs``' rows of one setting (:func:`row_key` each): the code
    (:data:`ROW_SOURCES`, then each method's files) checked once for all of them, not once
    a row or once a method."""
    import pom_gl

    setting_hash = hash_inputs(setting if isinstance(setting, Canonical) else canonical(setting))
    shared = code_hash(ROW_SOURCES)
    codes: dict[str, str] = {}
    keys = []
    for job in jobs:
        if job.method not in codes:
            codes[job.method] = shared + code_hash(pom_gl.method_info(job.method).sources)
        inputs = {"setting": setting_hash, "method": job.method, "params": job.params,
                  "entry": job.entry}
        keys.append(key_with_code("row", inputs, codes[job.method]))
    return keys


def git_commit() -> str | None:
    """The commit of the checkout this package runs from (``-dirty`` with uncommitted
    changes), or None where its source is not a checkout's: a wheel installed in a folder
    of another git repository (a virtual environment inside someone's project) would
    otherwise record that repository's commit. The package's own file must be tracked."""
    here = Path(__file__)
    try:
        tracked = subprocess.run(["git", "ls-files", "--error-unmatch", here.name],
                                 capture_output=True, text=True, timeout=10, cwd=here.parent)
        if tracked.returncode != 0:
            return None
        out = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True,
                             text=True, timeout=10, cwd=here.parent)
        if out.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10,
                               cwd=Path(__file__).parent).stdout.strip()
        return out.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def _identity(setting: drive.Setting, job: Job, resolved: dict[str, Any]) -> dict[str, Any]:
    return {
        "scene": setting.scene.name,
        "view": setting.view.name,
        "elevation": setting.view.elevation,
        "azimuth": setting.view.azimuth,
        "light": setting.light.name if setting.light else None,
        "method": Path(job.method).stem if job.method.endswith(".glsl") else job.method,
        "steps": job.table_steps,
        "params": json.dumps(resolved, sort_keys=True),
        "surface": setting.scene.surface.kind,
        "entry": job.entry,
    }


@dataclass
class RunStats:
    renders: int = 0
    rows_cached: int = 0
    truths: int = 0
    seconds: dict[str, float] = field(default_factory=dict)
    floors: list[dict[str, Any]] = field(default_factory=list)

    def add(self, stage: str, dt: float) -> None:
        self.seconds[stage] = self.seconds.get(stage, 0.0) + dt


@dataclass
class GroupResult:
    """What running one setting's jobs produced: rows in job order, counts, the floor."""

    rows: list[dict[str, Any]]
    stats: RunStats
    floor: dict[str, Any]
    hits: dict[str, int]
    misses: dict[str, int]


def _group_truth(setting: drive.Setting, cache: Cache, stats: RunStats):
    """The setting's truth (cached or traced), its seconds added to ``stats`` as "truth"
    and, when traced now, the tessellation's as "mesh"."""
    t0 = time.perf_counter()
    n_before = cache.misses["truth"]
    truth = drive.truth_of(setting, cache)
    dt = time.perf_counter() - t0
    if cache.misses["truth"] > n_before:
        stats.truths += 1
        mesh_s = float(truth.meta.get("timing_s", {}).get("mesh", 0.0))
        stats.add("mesh", mesh_s)
        dt -= mesh_s
    stats.add("truth", dt)
    return truth


def _group_floor(setting: drive.Setting, cache: Cache, truth, stats: RunStats):
    """The setting's reference floor (:func:`study.core.drive.reference_floor`), its seconds
    added to ``stats`` as "floor"."""
    t0 = time.perf_counter()
    floor = drive.reference_floor(setting, cache, truth)
    stats.add("floor", time.perf_counter() - t0)
    return floor


def _truth_ahead(setting: drive.Setting, cache_root: str
                 ) -> tuple[dict[str, float], int, dict[str, int], dict[str, int]]:
    """A :class:`TruthsAhead` task, in its process: the setting's truth and floor made into
    the cache; (seconds by stage, truths computed, the cache's hits and misses)."""
    cache = Cache(cache_root)
    stats = RunStats()
    _group_floor(setting, cache, _group_truth(setting, cache, stats), stats)
    return stats.seconds, stats.truths, dict(cache.hits), dict(cache.misses)


class TruthsAhead:
    """The next setting's mesh, truth and floor, made into the cache by a process of their
    own while this one renders (about a tenth of a cold full run's CPU, which otherwise ran
    with the other core mostly idle). A process, not a thread: Mitsuba (drjit's LLVM) and GL
    (llvmpipe's LLVM) working at once in one process corrupted its heap (docs/scaling.md).
    The sweep then reads them from the cache, the same bytes a warm rerun reads, so its rows
    are the ones made in line. Started by the first :meth:`start`; a setting whose task
    failed is made in line (its error, if it has one, is then raised there)."""

    def __init__(self, cache: Cache) -> None:
        self.cache = cache
        self.pool = None
        self.started: dict[int, Future] = {}  # id(setting) -> its task

    def start(self, setting: drive.Setting) -> None:
        if not self.cache.enabled or id(setting) in self.started:
            return
        if self.pool is None:
            import multiprocessing
            from concurrent.futures import ProcessPoolExecutor

            self.pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
        # A Ctrl-C reaches the whole process group; the command answers it with its one
        # line, and its helper must stay quiet: started (on a submit) while this process
        # ignores SIGINT, it ignores it from its first instruction on (Python leaves an
        # ignored SIGINT ignored), where a handler of its own would come too late
        import signal
        import threading

        main = threading.current_thread() is threading.main_thread()
        before = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            self.started[id(setting)] = self.pool.submit(_truth_ahead, setting,
                                                         str(self.cache.root))
        finally:
            if main:
                signal.signal(signal.SIGINT, before)

    def wait(self, setting: drive.Setting, stats: RunStats) -> None:
        """Wait for ``setting``'s task, if one was started; its seconds and counts into
        ``stats`` and the cache's counters (the sweep's own reads of what it made count
        as cached)."""
        task = self.started.pop(id(setting), None)
        if task is None:
            return
        try:
            seconds, truths, hits, misses = task.result()
        except Exception:  # noqa: BLE001 - made in line instead, where its error is raised
            return
        for stage, dt in seconds.items():
            stats.add(stage, dt)
        stats.truths += truths
        for counts, ahead in ((self.cache.hits, hits), (self.cache.misses, misses)):
            for kind, n in ahead.items():
                counts[kind] = counts.get(kind, 0) + n

    def close(self, wait: bool = True) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=wait, cancel_futures=True)
            self.pool = None
        self.started.clear()


def _render_row(setting: drive.Setting, job: Job, truth, cache: Cache, stats: RunStats,
                out_dir: Path, write_images: bool, commit: str | None,
                depth_shape: tuple[int, int],
                truth_picture: tuple[float, np.ndarray] | None = None) -> dict[str, Any]:
    """One job rendered and scored against the truth: its row (identity, metrics,
    provenance, angle bins on a curved scene), its error strip written under
    ``out_dir/images`` when ``write_images``; each stage's seconds added to ``stats``."""
    bufs, rstats = _render(setting, job, cache, stats)
    return _score_row(setting, job, truth, bufs, rstats, cache, stats, out_dir, write_images,
                      commit, depth_shape, truth_picture)


def _render(setting: drive.Setting, job: Job, cache: Cache, stats: RunStats):
    """The job's POM buffers and render stats (GL: on the thread that holds the context)."""
    t0 = time.perf_counter()
    out = drive.render_pom(setting, job.method, job.params_dict(), cache,
                           volume=job.entry == "volume")
    stats.add("gl", time.perf_counter() - t0)
    return out


def _score_row(setting: drive.Setting, job: Job, truth, bufs: dict[str, np.ndarray],
               rstats: dict[str, Any], cache: Cache, stats: RunStats, out_dir: Path,
               write_images: bool, commit: str | None, depth_shape: tuple[int, int],
               truth_picture: tuple[float, np.ndarray] | None = None) -> dict[str, Any]:
    """A rendered job's row and error strip (no GL on a patch setting: a scoring thread
    may run it; a curved one's angle bins render the flat patch)."""
    from study.core.variant import active_variant

    t0 = time.perf_counter()
    m = drive.score(setting, truth, bufs, cache, timing={
        "wall_ms": rstats.get("wall_ms"),
        "gpu_ms": rstats.get("gpu_ms") if rstats.get("gpu_ms_meaningful") else None})
    stats.add("metrics", time.perf_counter() - t0)
    row = _json_safe({
        **_identity(setting, job, rstats.get("params", job.params_dict())),
        **m,
        "git_commit": commit,
        "package_version": __version__,
        "gl_renderer": rstats.get("gl_renderer"),
        "mitsuba_variant": truth.meta.get("mitsuba_variant", active_variant().name),
    })
    if setting.scene.surface.scored_by_view_angle:
        t0 = time.perf_counter()
        row["angle_bins"] = angle_rows(setting, job, truth, bufs, cache)
        stats.add("angles", time.perf_counter() - t0)
    if write_images:
        t0 = time.perf_counter()
        img = strip_path(out_dir, setting.scene.name, setting.view.name, row["light"],
                         job.label)
        buffers_mod.save_png(img, error_strip(truth.buffers, bufs, depth_shape, truth_picture))
        stats.add("images", time.perf_counter() - t0)
    return row


def run_group(setting: drive.Setting, jobs: list[Job], cache: Cache, out_dir: Path,
              write_images: bool = True, commit: str | None = None,
              on_render: Callable[[Job, bool], None] | None = None,
              ahead: TruthsAhead | None = None) -> GroupResult:
    """Run one setting: its truth at most once, then every job not yet cached.

    ``on_render(job, computed)`` is called after each job (progress, interruption tests).
    ``ahead``: where the setting's truth and floor may be being made already.
    """
    stats = RunStats()
    hits0, misses0 = dict(cache.hits), dict(cache.misses)
    t0 = time.perf_counter()
    depth_shape = drive.depth_map(setting.scene, cache).shape
    stats.add("heightfield", time.perf_counter() - t0)
    rows: list[dict[str, Any] | None] = [None] * len(jobs)
    truth = None
    truth_picture = None
    setting_c = canonical(setting)  # walked once for the group's row keys
    # A patch setting's rows are scored on SCORE_THREADS threads while this thread (the GL
    # context's) renders the next jobs: numpy lets go of the GIL, and FLIP, which does not,
    # runs in as many worker processes (study.core.flip_worker), so both cores work. Rows
    # are stored and reported here, in job order, so an interrupted sweep keeps exactly the
    # rows it reported. A curved setting scores here (its angle bins render).
    pool = (None if setting.scene.surface.scored_by_view_angle or SCORE_THREADS < 1
            else ThreadPoolExecutor(SCORE_THREADS))
    pending: deque[tuple[int, str, Job, Future, RunStats]] = deque()

    def finish(limit: int) -> None:
        while len(pending) > limit:
            i, key, job, future, job_stats = pending.popleft()
            rows[i] = future.result()
            for stage, dt in job_stats.seconds.items():
                stats.add(stage, dt)
            cache.save_json("row", key, rows[i])
            stats.renders += 1
            if on_render is not None:
                on_render(job, True)

    keys = row_keys(setting_c, jobs)
    whole = load_group_rows(cache, keys)
    try:
        for i, (job, key) in enumerate(zip(jobs, keys, strict=True)):
            row = whole[i] if whole is not None else cache.load_json("row", key,
                                                                     validate=check_row)
            if row is not None:
                cache.hits["row"] += 1
                stats.rows_cached += 1
                rows[i] = row
                if on_render is not None:
                    on_render(job, False)
                continue
            cache.misses["row"] += 1
            if truth is None:
                cache.require_writable()  # a row to store: refuse a read-only cache first
                if ahead is not None:
                    ahead.wait(setting, stats)
                truth = _group_truth(setting, cache, stats)
                # the truth's panel of the strips, once per group
                truth_picture = truth_picture_of(truth.buffers) if write_images else None
                if pool is not None:  # FLIP's processes, once a process; they end with it
                    flip_worker.start(SCORE_THREADS)
            if pool is None:
                row = _render_row(setting, job, truth, cache, stats, out_dir, write_images,
                                  commit, depth_shape, truth_picture)
                cache.save_json("row", key, row)
                rows[i] = row
                stats.renders += 1
                if on_render is not None:
                    on_render(job, True)
                continue
            job_stats = RunStats()
            bufs, rstats = _render(setting, job, cache, job_stats)
            finish(SCORE_THREADS)  # at most SCORE_THREADS rows in flight, beside this one
            pending.append((i, key, job, pool.submit(
                _score_row, setting, job, truth, bufs, rstats, cache, job_stats, out_dir,
                write_images, commit, depth_shape, truth_picture), job_stats))
        floor = _group_floor(setting, cache, truth, stats)  # while the last rows are scored
        finish(0)
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
    if whole is None:  # the group's rows as one entry, for the next warm rerun
        group_key = key_with_code("group_rows", keys, "")
        if truth is not None:  # rows were stored: the cache is writable
            cache.save_json("group_rows", group_key, rows)
        else:  # every row from the cache, which may be read-only: an opportunistic store
            with contextlib.suppress(CacheError, OSError):
                cache.save_json("group_rows", group_key, rows)
    hits = {k: v - hits0.get(k, 0) for k, v in cache.hits.items()}
    misses = {k: v - misses0.get(k, 0) for k, v in cache.misses.items()}
    return GroupResult(rows, stats, floor, hits, misses)


def load_group_rows(cache: Cache, keys: list[str]) -> list[dict[str, Any]] | None:
    """A whole group's rows stored as one entry, by its rows' content keys (a warm rerun
    reads a file a setting, not one a row), or None; each row checked as a row is."""
    def check(value: Any) -> None:
        if not isinstance(value, list) or len(value) != len(keys):
            raise BadEntry(f"group_rows: expected a list of {len(keys)} rows")
        for row in value:
            check_row(row)

    return cache.load_json("group_rows", key_with_code("group_rows", keys, ""), validate=check)


FLAT_REF_SOURCES = ROW_SOURCES


def flat_reference(setting: drive.Setting, job: Job, cache: Cache) -> list[dict[str, Any]]:
    """The flat patch's error for the curved scene's map, method and parameters at the
    center angle of every view-angle bin (:func:`study.core.curved.flat_patch_by_view_angle`,
    patch size = the surface's depth unit, so the volume is as many texels deep), cached:
    it depends on the map, the method and its parameters, not on the view."""
    from study.core import curved

    scene = setting.scene
    depth = drive.depth_map(scene, cache)
    patch_size = drive.surface_of(scene, cache).depth_unit
    bins = curved.ANGLE_BINS
    angles = tuple(0.5 * (lo + hi) for lo, hi in zip(bins[:-1], bins[1:], strict=True))
    import pom_gl

    inputs = {"depth": depth, "depth_scale": scene.depth_scale, "patch_size": patch_size,
              "method": job.method, "params": job.params, "angles": angles}
    sources = [*FLAT_REF_SOURCES, *pom_gl.method_info(job.method).sources]
    return cache.json("flat_ref", inputs, sources, lambda: curved.flat_patch_by_view_angle(
        drive.renderer(), depth, scene.depth_scale, angles, method=job.method,
        params=job.params_dict() or None, patch_size=patch_size, cache=cache),
        validate=check_flat_reference)


def angle_rows(setting: drive.Setting, job: Job, truth, bufs: dict[str, np.ndarray],
               cache: Cache) -> list[dict[str, Any]]:
    """The per-angle rows of one curved render (:data:`ANGLE_COLUMNS`): its errors per
    view-angle bin (:func:`study.core.curved.by_view_angle`) beside the flat patch's at the bin's
    center angle; ``uv_err_excess`` = curved - flat mean UV error (texels), the part of the
    error the flat patch does not have: the flat-tangent-plane assumption's."""
    from study.core import curved

    scene = setting.scene
    rows = curved.by_view_angle(truth.buffers, bufs, drive.surface_of(scene, cache),
                                setting.camera, drive.depth_map(scene, cache).shape)
    flat = flat_reference(setting, job, cache)
    out = []
    for r, f in zip(rows, flat, strict=True):
        excess = (None if r["uv_err_mean"] is None or f["uv_err_mean"] is None
                  else r["uv_err_mean"] - f["uv_err_mean"])
        out.append({**{k: r[k] for k in ("angle_lo", "angle_hi", "pixels", "hole_px",
                                         "false_px", "uv_err_mean", "uv_err_world_mean")},
                    "flat_angle": f["angle"], "flat_uv_err_mean": f["uv_err_mean"],
                    "flat_sil_false_px": f["sil_false_px"],
                    "flat_sil_hole_px": f["sil_hole_px"], "uv_err_excess": excess})
    return out


def to_angle_frame(rows: list[dict[str, Any]]):
    """The per-angle table of the curved rows (:data:`ANGLE_COLUMNS`), or None if none."""
    import pandas as pd

    out = [{**{k: row[k] for k in ("scene", "surface", "view", "elevation", "azimuth",
                                     "method", "steps")}, **b}
           for row in rows for b in row.get("angle_bins") or []]
    if not out:
        return None
    df = pd.DataFrame(out, columns=list(ANGLE_COLUMNS))
    df["steps"] = df["steps"].astype("Int64")
    return df.sort_values(["scene", "view", "method", "steps", "angle_lo"],
                          na_position="last", kind="stable").reset_index(drop=True)


def _remote_group(setting: drive.Setting, jobs: list[Job], cache_root: str, enabled: bool,
                  out_dir: str, write_images: bool, commit: str | None) -> GroupResult:
    """A Dask task: one setting in a worker process, with that worker's own GL context and
    Mitsuba scenes (module-level in :mod:`study.core.drive` and :mod:`study.core.truth`)."""
    return run_group(setting, jobs, Cache(cache_root, enabled=enabled), Path(out_dir),
                     write_images, commit)


def run_plan(plan: Plan, cache: Cache, out_dir: Path, progress: bool = True,
             on_row: Callable[[int], None] | None = None, write_images: bool = True,
             workers: int = 0, scheduler: str | None = None
             ) -> tuple[list[dict[str, Any]], RunStats]:
    """Run every job of ``plan``; returns (rows in plan order, stats).

    In this process by default; on a Dask LocalCluster of ``workers`` processes, or on the
    existing cluster at ``scheduler``, one task per setting. ``on_row(n)`` is called after
    each computed render in-process (tests use it to interrupt a sweep).
    """
    from tqdm import tqdm

    commit = git_commit()
    total = RunStats()
    bar = tqdm(total=plan.total, disable=not progress, unit="render", dynamic_ncols=True,
               file=sys.stderr)
    results: list[GroupResult | None] = [None] * len(plan.groups)

    def merge(res: GroupResult) -> None:
        total.renders += res.stats.renders
        total.rows_cached += res.stats.rows_cached
        total.truths += res.stats.truths
        for k, v in res.stats.seconds.items():
            total.add(k, v)

    try:  # the bar ends its line before any error is printed
        if workers <= 0 and scheduler is None:
            rendered = 0
            ahead = TruthsAhead(cache)

            for i, (setting, jobs) in enumerate(plan.groups):
                def tick(job: Job, computed: bool, label: str = setting.label()) -> None:
                    nonlocal rendered
                    bar.set_description(f"{label} {job.label}", refresh=False)
                    bar.update()
                    if computed:
                        rendered += 1
                        if on_row is not None:
                            on_row(rendered)

                if i + 1 < len(plan.groups) and i and results[i - 1].stats.renders:
                    ahead.start(plan.groups[i + 1][0])  # once the sweep is seen to render
                try:
                    results[i] = run_group(setting, jobs, cache, out_dir, write_images, commit,
                                           tick, ahead)
                except BaseException:
                    ahead.close(wait=False)
                    raise
                merge(results[i])
            ahead.close()
        else:
            results = _run_dask(plan, cache, out_dir, write_images, commit, workers, scheduler,
                                bar, merge)
    finally:
        bar.close()
    rows = [row for res in results for row in res.rows]
    total.floors = [res.floor for res in results]
    return rows, total


SCHEDULER_TIMEOUT_S = 10  # seconds `--scheduler ADDRESS` waits for the scheduler to answer


def _reachable(address: str) -> None:
    """Fail at once where nothing listens at a ``tcp://host:port`` address (Dask itself
    retries until its timeout)."""
    import socket

    with socket.create_connection(scheduler_address(address), timeout=SCHEDULER_TIMEOUT_S):
        pass


def scheduler_address(address: str) -> tuple[str, int]:
    """(host, port) of a ``tcp://host:port`` address (``host:port`` too); anything else is
    a :class:`UsageError` naming ``--scheduler``, before any work."""
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(address if "://" in address else f"tcp://{address}")
        host, port, scheme = parts.hostname, parts.port, parts.scheme
    except ValueError:  # a port that is not a number or out of range, a stray bracket
        host = port = scheme = None
    if scheme != "tcp" or not host or port is None:
        raise UsageError(f"--scheduler {address}: expected the address of a running Dask "
                         f"scheduler, tcp://host:port, got {address!r}")
    return host, port


def _run_dask(plan: Plan, cache: Cache, out_dir: Path, write_images: bool, commit: str | None,
              workers: int, scheduler: str | None, bar, merge) -> list[GroupResult]:
    """One Dask task per setting; results in plan order, cache counters merged back."""
    from distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
        client = Client(cluster)
    else:
        try:
            _reachable(scheduler)
            client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as exc:
            why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ValueError(f"--scheduler {scheduler}: cannot connect within "
                             f"{SCHEDULER_TIMEOUT_S} s ({why}); expected the address of a "
                             "running Dask scheduler, like tcp://host:8786") from None
    # absolute: a worker started in another folder (or on another machine) would resolve a
    # relative --cache-dir or --results against its own working folder
    cache_root, out_root = str(Path(cache.root).absolute()), str(Path(out_dir).absolute())
    try:
        futures = {
            client.submit(_remote_group, setting, jobs, cache_root, cache.enabled,
                          out_root, write_images, commit, pure=False): i
            for i, (setting, jobs) in enumerate(plan.groups)
        }
        results: list[GroupResult | None] = [None] * len(plan.groups)
        for fut in as_completed(futures):
            i = futures[fut]
            res = fut.result()
            results[i] = res
            merge(res)
            for k, v in res.hits.items():
                cache.hits[k] += v
            for k, v in res.misses.items():
                cache.misses[k] += v
            bar.set_description(plan.groups[i][0].label())
            bar.update(len(plan.groups[i][1]))
        return results
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def make_products(plan: Plan, requests: list[products.Request], cache: Cache,
                  out_dir: Path) -> products.Made:
    """The products of ``requests`` (:func:`study.experiments.products.make`) for the
    settings and renders of ``plan``, written under ``out_dir``."""
    index: products.Index = {
        (s.scene.name, s.view.name, s.light.name if s.light else None): (s, jobs)
        for s, jobs in plan.groups}
    return products.make(requests, index, cache, out_dir)


def _json_safe(row: dict[str, Any]) -> dict[str, Any]:
    """inf (a PSNR of identical images) and NaN stored as strings JSON can carry."""
    out = {}
    for k, v in row.items():
        if isinstance(v, float) and not np.isfinite(v):
            v = "inf" if v > 0 else ("-inf" if v < 0 else None)
        out[k] = v
    return out


def to_frame(rows: list[dict[str, Any]]):
    """Rows -> pandas DataFrame with the results-table columns in order (empty cells as NA)."""
    import pandas as pd

    df = pd.DataFrame(rows, columns=list(COLUMNS))
    df["surface"] = df["surface"].fillna("patch")
    df["entry"] = df["entry"].fillna("quad")
    for c in metrics.METRIC_COLUMNS + CURVED_COLUMNS + ("elevation", "azimuth"):
        df[c] = pd.to_numeric(df[c].replace({"inf": np.inf, "-inf": -np.inf}), errors="coerce")
    df["steps"] = df["steps"].astype("Int64")
    for c in ("sil_false_px", "sil_hole_px"):
        df[c] = df[c].astype("Int64")
    return df.sort_values(["scene", "view", "light", "method", "entry", "steps", "params"],
                          na_position="last", kind="stable").reset_index(drop=True)


def write_table(df, out_dir: Path, name: str = "results") -> tuple[Path, Path]:
    """``<out_dir>/<name>.parquet`` and ``.csv``, each written atomically (the first makes
    the folder, and a failed one removes the folders it made)."""
    pq, csv = out_dir / f"{name}.parquet", out_dir / f"{name}.csv"
    with atomic_path(pq) as tmp:
        df.to_parquet(tmp, index=False)
    with atomic_path(csv) as tmp:
        df.to_csv(tmp, index=False)
    return pq, csv


def describe_plan(plan: Plan, cache: Cache) -> str:
    lines = [f"plan for preset '{plan.preset.name}': {len(plan.groups)} settings, "
             f"{plan.total} renders"]
    total_cached = 0
    for setting, jobs in plan.groups:
        setting_c = canonical(setting)
        n_cached = sum(cache.has("row", key, "json") for key in row_keys(setting_c, jobs))
        total_cached += n_cached
        cam = setting.view
        lines.append(
            f"  {setting.label():<34} {cam.width}x{cam.height} el {cam.elevation:g} "
            f"az {cam.azimuth:g}: {len(jobs)} renders, {n_cached} cached"
            f"{'' if n_cached == len(jobs) else ', truth needed'}"
        )
    lines.append(f"total: {total_cached} of {plan.total} rows cached, "
                 f"{plan.total - total_cached} to render")
    return "\n".join(lines)


@dataclass(frozen=True)
class RunRequest:
    """What ``pom-study run`` sweeps (study/cli/run.py fills every field): ``cache_dir``
    (None: the default) and ``no_cache``; the ``preset`` (a name or a file) and its
    ``scenes``, ``methods`` and ``steps`` (None: the preset's); ``results`` the root of
    ``<results>/<preset>/``, ``report_dir``, ``no_report``, ``dry_run`` (the plan only),
    ``workers`` (0: in this process), ``scheduler`` (a Dask address, or None), ``images``
    (every computed render's error strip written beside its row, not only the report's)
    and ``pdf`` (the report printed as index.pdf too). run.json records its fields as the run's
    options."""

    cache_dir: str | None
    no_cache: bool
    preset: str
    scenes: tuple[str, ...] | None
    methods: tuple[str, ...] | None
    steps: tuple[int, ...] | None
    results: str
    report_dir: str
    no_report: bool
    dry_run: bool
    workers: int
    scheduler: str | None
    images: bool
    pdf: bool = False


def _listed(items: tuple | None) -> list | None:
    return None if items is None else list(items)


def main(request: RunRequest, write_report: Callable[..., Any] | None = None,
         needed: Callable[..., list[products.Request]] | None = None) -> int:
    """The run verb: plan, sweep, tables, the products the report reads, run record.
    ``write_report(results_dir, report_dir, cache=, preset_name=, run_info=, pdf=)`` writes
    the report at the end and ``needed(results_dir, preset_name=)`` names the products it
    reads, made after the table (the CLI passes :func:`study.report.build.write_report` and
    :func:`study.report.build.needed`: an experiment writes tables and never imports the
    report); None or ``no_report``: no report, no products."""
    from study.core.variant import active_variant

    t_start = time.perf_counter()
    if request.scheduler is not None:
        scheduler_address(request.scheduler)
    preset = load_preset(request.preset)
    cache = Cache(request.cache_dir, enabled=not request.no_cache)
    plan = build_plan(preset, _listed(request.scenes), _listed(request.methods),
                      _listed(request.steps))
    choice = active_variant(cache)
    print(choice.line())
    if request.dry_run:
        print(describe_plan(plan, cache))
        return 0
    import pom_gl
    from study.core.paths import check_outputs, output_dir

    out_dir = output_dir(Path(output_dir(request.results, "--results")) / preset.name,
                         "--results")
    check_outputs(out_dir, [f"{t}.{ext}" for t in ("results", "angles")
                            for ext in ("parquet", "csv")] + ["floor.csv", "run.json",
                                                              "log.txt"], "--results")
    if not request.no_report and write_report is not None:
        check_outputs(output_dir(request.report_dir, "--report-dir"),
                      ["index.md", "index.html"] + (["index.pdf"] if request.pdf else []),
                      "--report-dir")
    print(f"GL renderer: {pom_gl.gl_renderer()}")
    rows, stats = run_plan(plan, cache, out_dir, write_images=request.images,
                           workers=request.workers, scheduler=request.scheduler)
    df = to_frame(rows)
    pq, csv = write_table(df, out_dir)
    angles = to_angle_frame(rows)
    if angles is not None:
        apq, _ = write_table(angles, out_dir, "angles")
        print(f"wrote {apq} and {apq.with_suffix('.csv')} ({len(angles)} rows: curved renders "
              "by view angle, beside the flat patch)")
    else:
        for stale in (out_dir / "angles.parquet", out_dir / "angles.csv"):
            if stale.is_file() and made_here(stale):  # only a table of its own
                stale.unlink()
    import pandas as pd

    floor = pd.DataFrame([f for f in stats.floors if f is not None])
    # one column order whether the floors were measured now or read from the cache (whose
    # JSON sorts keys): the identity, then drive.FLOOR_KEYS, then anything else sorted
    first = [c for c in ("scene", "view", "elevation", "azimuth", "light", *drive.FLOOR_KEYS)
             if c in floor]
    floor = floor[list(dict.fromkeys(first)) + sorted(set(floor.columns) - set(first))]
    with atomic_path(out_dir / "floor.csv") as tmp:
        floor.to_csv(tmp, index=False)
    summary = (f"renders done: {stats.renders}, rows from cache: {stats.rows_cached}, "
               f"truths computed: {stats.truths}; {cache.summary()}")
    print(summary)
    print(f"wrote {pq} and {csv} ({len(df)} rows)")
    if not request.no_report and needed is not None:
        made = make_products(plan, needed(out_dir, preset_name=str(preset.path)), cache,
                             out_dir)
        stats.add("products", made.seconds)
        print(f"products the report reads: {made.served} from cache, {made.made} made"
              + (f", {made.missing} not in this run" if made.missing else ""))
    if not request.no_report and write_report is not None:
        t0 = time.perf_counter()
        write_report(out_dir, Path(request.report_dir), cache=cache,
                     preset_name=str(preset.path), run_info=_run_info(
                         request, preset, choice, stats, t_start, plan), pdf=request.pdf)
        stats.add("report", time.perf_counter() - t0)
    info = _run_info(request, preset, choice, stats, t_start, plan)
    write_text_atomic(out_dir / "run.json", json.dumps(info, indent=1, default=str))
    write_text_atomic(out_dir / "log.txt", "\n".join([
        choice.line(), summary, f"total {info['seconds_total']:.1f} s", ""]))
    print(f"done in {info['seconds_total']:.1f} s")
    return 0


def _run_info(request: RunRequest, preset: Preset, choice, stats: RunStats, t_start: float, plan: Plan
              ) -> dict[str, Any]:
    import pom_gl

    return {
        "command": " ".join(["pom-study", *sys.argv[1:]]) if sys.argv else "pom-study run",
        "preset": preset.name,
        "preset_path": str(preset.path),
        "options": {"verb": "run", **asdict(request)},
        "mitsuba_variant": choice.name,
        "variant_reason": choice.reason,
        "gl_renderer": pom_gl.gl_renderer(),
        "git_commit": git_commit(),
        "package_version": __version__,
        "versions": dict(_versions()),
        "renders_done": stats.renders,
        "rows_from_cache": stats.rows_cached,
        "truths_computed": stats.truths,
        "seconds_by_stage": {k: round(v, 3) for k, v in stats.seconds.items()},
        "seconds_total": round(time.perf_counter() - t_start, 3),
        "plan_hash": hash_inputs([(s.label(), [j.label for j in js]) for s, js in plan.groups]),
    }


@functools.cache
def _versions() -> dict[str, str]:
    """The versions of python and the packages a run depends on, read once per process
    (the caller gets a copy)."""
    import importlib.metadata

    out = {"python": sys.version.split()[0]}
    for dist in ("mitsuba", "drjit", "pymeshlab", "moderngl", "numpy", "pandas", "OpenEXR",
                 "flip-evaluator", "matplotlib"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = "missing"
    return out
