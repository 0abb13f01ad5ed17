"""Products on demand: what an output reads besides the results table, made only for it.

A sweep's rows are its table; the images and the extra tables a report shows are made
after the table, for the rows the report's sections name (``study.report.build.needed``,
passed down by the CLI): each request below is one product, written under the results
folder where the section reads it, and cached by content key, so a warm rerun serves its
bytes and writes nothing. ``pom-study run --images`` writes every computed render's error
strip as before, beside its row.

=================  ==============================================  ========================
request            what                                            file (under results/<preset>/)
=================  ==============================================  ========================
:class:`Strip`     one swept render's error strip                  ``images/<scene>/<view>__<light>/<label>.png``
:class:`StepStrip` one setting's pictures and error maps at a few  ``products/<name>.npz``
                   step counts of a method
:class:`Rows`      renders the sweep does not make (a method        ``products/<name>.csv``
                   file of the report), scored like its rows
=================  ==============================================  ========================
"""

from __future__ import annotations

import io
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from study.core import buffers as buffers_mod
from study.core import drive, metrics
from study.core.cache import CODE_SOURCES, Cache, canonical, write_bytes_atomic

# whole folders (the core's and the experiments'), plus a request's method files
PRODUCT_SOURCES = (*CODE_SOURCES, "study/experiments")
PRODUCTS = Path("products")  # the extra tables and arrays, relative to results/<preset>/


@dataclass(frozen=True)
class Strip:
    """The error strip (truth | method | UV error | silhouette) of the swept render
    ``label`` (the plan's job label: ``pom 16``, ``quadtree default volume``) of the
    setting ``scene`` / ``view`` / ``light`` (None: no light)."""

    scene: str
    view: str
    light: str | None
    label: str


@dataclass(frozen=True)
class StepStrip:
    """The pictures of one setting at each of ``steps`` of ``method``, for a figure:
    ``truth`` (H, W, 3) float, and per step count ``n`` ``pom_<n>`` (H, W, 3),
    ``silhouette_<n>``, ``uv_err_<n>`` and, where both have visibility, ``shadow_err_<n>``
    ((H, W) float32, :func:`study.core.metrics.error_images`); pictures of kind ``look``
    (:func:`study.core.buffers.picture`) at the truth's exposure."""

    name: str
    scene: str
    view: str
    light: str | None
    method: str
    steps: tuple[int, ...]
    look: str


@dataclass(frozen=True)
class Rows:
    """Renders of ``renders`` (``(label, method, params)``: a name or a .glsl file, its
    parameters as sorted pairs) on each setting of ``settings`` (``(scene, view, light)``),
    each scored against the setting's truth as the sweep scores a row
    (:func:`study.core.drive.score`, no timing): one table, a row per (setting, render) in
    that order, columns ``scene, view, light, label`` then the metric columns."""

    name: str
    settings: tuple[tuple[str, str, str | None], ...]
    renders: tuple[tuple[str, str, tuple[tuple[str, Any], ...]], ...]


Request = Strip | StepStrip | Rows


def strip_path(results_dir: Path, scene: str, view: str, light: str | None,
               label: str) -> Path:
    """Where a render's error strip is written (by :class:`Strip` and ``--images``)."""
    return (Path(results_dir) / "images" / scene / f"{view}__{light or 'nolight'}" /
            f"{label.replace(' ', '_')}.png")


def product_path(results_dir: Path, request: StepStrip | Rows) -> Path:
    """Where a :class:`StepStrip` (``.npz``) or :class:`Rows` (``.csv``) product lies."""
    ext = "npz" if isinstance(request, StepStrip) else "csv"
    return Path(results_dir) / PRODUCTS / f"{request.name}.{ext}"


# -- the error strip ---------------------------------------------------------------------


def error_strip(truth: dict[str, np.ndarray], pom: dict[str, np.ndarray],
                map_shape: tuple[int, int],
                truth_picture: tuple[float, np.ndarray] | None = None) -> np.ndarray:
    """truth | method | UV error | silhouette, (H, 4W, 4) uint8 RGBA as
    :func:`study.core.buffers.save_png` writes it, for one render. ``truth_picture``:
    :func:`truth_picture_of` of ``truth``, where a group's renders share it. Each panel is
    quantized alone (:func:`study.core.buffers.rgba8` is elementwise; the silhouette's
    through a table of its four colors), so no float strip is made."""
    errs = metrics.error_images(truth, pom, map_shape, shadow=False)
    sil = _SILHOUETTE_RGBA8[errs["silhouette"].astype(np.intp)]
    exposure, picture = truth_picture if truth_picture is not None else truth_picture_of(truth)
    return np.concatenate(
        [picture, buffers_mod.rgba8(buffers_mod.picture(pom, exposure=exposure)),
         uv_error_panel(errs["uv_err"]), sil], axis=1)


def uv_error_panel(uv_err: np.ndarray) -> np.ndarray:
    """The strip's UV error panel, (H, W, 4) uint8: magma over 0 to 4 texels, from
    matplotlib's own uint8 table (``bytes=True``: the table's ``uint8(x * 255)``, which is
    :func:`study.core.buffers.rgba8` of its float colors)."""
    import matplotlib

    return matplotlib.colormaps["magma"](np.clip(uv_err / 4.0, 0, 1), bytes=True)


def truth_picture_of(truth: dict[str, np.ndarray]) -> tuple[float, np.ndarray]:
    """The exposure of the truth's strips and the truth's panel at it, (H, W, 4) uint8."""
    exposure = buffers_mod.exposure(truth)
    return exposure, buffers_mod.rgba8(buffers_mod.picture(truth, exposure=exposure))


_SILHOUETTE_RGBA8 = buffers_mod.rgba8(metrics.SILHOUETTE_COLORS[None])[0]  # (4, 4) uint8


# -- making them -------------------------------------------------------------------------

# (scene, view, light) -> (the setting, its jobs: objects with method, params_dict(),
# label and entry, like study.experiments.sweep.Job)
Index = dict[tuple[str, str, str | None], tuple[drive.Setting, list[Any]]]


@dataclass
class Made:
    """What :func:`make` did: products served from the cache, made now, not found in the
    plan (a request naming a setting or render the run has not), and its seconds."""

    served: int = 0
    made: int = 0
    missing: int = 0
    seconds: float = 0.0


class _Group:
    """One setting's truth and its strips' shared panel, loaded at most once."""

    def __init__(self, setting: drive.Setting, cache: Cache) -> None:
        self.setting, self.cache = setting, cache
        self._truth = self._picture = None

    @property
    def truth(self):
        if self._truth is None:
            self._truth = drive.truth_of(self.setting, self.cache)
        return self._truth

    @property
    def picture(self) -> tuple[float, np.ndarray]:
        if self._picture is None:
            self._picture = truth_picture_of(self.truth.buffers)
        return self._picture


def make(requests: list[Request], index: Index, cache: Cache, results_dir: Path) -> Made:
    """Every product of ``requests`` (each once) for the settings of ``index``, written under
    ``results_dir``: its bytes from the cache where a product of the same content key was
    made before (a file already holding them is left alone), else made now and stored."""
    t0 = time.perf_counter()
    done = Made()
    groups: dict[tuple, _Group] = {}

    def group(where: tuple[str, str, str | None]) -> _Group | None:
        if where not in index:
            return None
        if where not in groups:
            groups[where] = _Group(index[where][0], cache)
        return groups[where]

    for request in dict.fromkeys(requests):
        if isinstance(request, Strip):
            path = strip_path(results_dir, request.scene, request.view, request.light,
                              request.label)
            found = _strip_bytes(request, index, group, cache)
        elif isinstance(request, StepStrip):
            path = product_path(results_dir, request)
            found = _step_strip_bytes(request, group, cache)
        else:
            path = product_path(results_dir, request)
            found = _rows_bytes(request, group, cache)
        if found is None:
            done.missing += 1
            continue
        data, made = found
        done.made += made
        done.served += not made
        if not path.is_file() or path.read_bytes() != data:
            write_bytes_atomic(path, data)
    done.seconds = time.perf_counter() - t0
    return done


def _cached_bytes(cache: Cache, kind: str, inputs: Any, sources, compute: Callable[[], bytes]
                  ) -> tuple[bytes, bool]:
    """(the product's bytes, whether they were made now): from the cache by content key,
    else ``compute()`` and stored."""
    key = cache.key(kind, inputs, sources)
    found = cache.load_arrays(kind, key, required=("bytes",))
    if found is not None:
        cache.hits[kind] += 1
        return found["bytes"].tobytes(), False
    cache.misses[kind] += 1
    data = compute()
    cache.save_arrays(kind, key, {"bytes": np.frombuffer(data, np.uint8)})
    return data, True


def _method_sources(method: str) -> list:
    import pom_gl

    return [*PRODUCT_SOURCES, *pom_gl.method_info(method).sources]


def _strip_bytes(request: Strip, index: Index, group, cache: Cache):
    where = (request.scene, request.view, request.light)
    jobs = index.get(where, (None, []))[1]
    job = next((j for j in jobs if j.label == request.label), None)
    if job is None:
        return None
    g = group(where)
    inputs = {"setting": canonical(g.setting), "method": job.method, "params": job.params,
              "entry": job.entry}

    def compute() -> bytes:
        bufs, _ = drive.render_pom(g.setting, job.method, job.params_dict(), cache,
                                   volume=job.entry == "volume")
        shape = drive.depth_map(g.setting.scene, cache).shape
        return buffers_mod.png_bytes(error_strip(g.truth.buffers, bufs, shape, g.picture))

    return _cached_bytes(cache, "strip", inputs, _method_sources(job.method), compute)


def _step_strip_bytes(request: StepStrip, group, cache: Cache):
    from pom_gl import step_params

    g = group((request.scene, request.view, request.light))
    if g is None:
        return None
    inputs = {"setting": canonical(g.setting), "request": request}

    def compute() -> bytes:
        setting = g.setting
        truth = g.truth.buffers
        shape = drive.depth_map(setting.scene, cache).shape
        exposure = buffers_mod.exposure(truth)  # one exposure for the whole strip
        arrays = {"truth": buffers_mod.picture(truth, request.look, exposure)}
        for n in request.steps:
            params = step_params(request.method, n, shadow_steps=setting.shadows)
            bufs, _ = drive.render_pom(setting, request.method, params, cache)
            arrays[f"pom_{n}"] = buffers_mod.picture(bufs, request.look, exposure)
            for name, err in metrics.error_images(truth, bufs, shape).items():
                arrays[f"{name}_{n}"] = err
        out = io.BytesIO()
        np.savez(out, **arrays)
        return out.getvalue()

    return _cached_bytes(cache, "step_strip", inputs, _method_sources(request.method),
                         compute)


def _rows_bytes(request: Rows, group, cache: Cache):
    import pandas as pd

    found = [(where, group(where)) for where in request.settings]
    if any(g is None for _, g in found):
        return None
    sources = [s for _, method, _ in request.renders for s in _method_sources(method)]
    inputs = {"settings": [canonical(g.setting) for _, g in found], "request": request}

    def compute() -> bytes:
        rows = []
        for (scene, view, light), g in found:
            for label, method, params in request.renders:
                bufs, _ = drive.render_pom(g.setting, method, dict(params), cache)
                rows.append({"scene": scene, "view": view, "light": light, "label": label,
                             **drive.score(g.setting, g.truth, bufs, cache)})
        frame = pd.DataFrame(rows, columns=["scene", "view", "light", "label",
                                            *metrics.METRIC_COLUMNS])
        return frame.to_csv(index=False).encode()

    return _cached_bytes(cache, "product_rows", inputs, sources, compute)


def read_rows(path: Path):
    """A :class:`Rows` product's table as written (pandas 3 reads floats back exactly)."""
    import pandas as pd

    return pd.read_csv(path)


def read_step_strip(path: Path) -> dict[str, np.ndarray]:
    """A :class:`StepStrip` product's arrays."""
    with np.load(path, allow_pickle=False) as data:
        return {name: data[name] for name in data.files}
