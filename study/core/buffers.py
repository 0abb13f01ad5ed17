"""The per-pixel record both renderers produce, and its file form.

A *buffers* dict maps the buffer names of docs/conventions.md to numpy arrays with row 0 at the top:

=================  ==========================  ==========================================
name               shape, dtype                meaning
=================  ==========================  ==========================================
``coverage``       (H, W) bool                 the pixel sees the heightfield
``uv``             (H, W, 2) float32           texture coordinate of the visible point
``t``              (H, W) float32              eye-to-point distance, world units
``normal``         (H, W, 3) float32           world-space shading normal
``visibility``     (H, W) float32              light visibility in [0, 1]
``radiance``       (H, W, 3) float32           shaded linear color
``fetches_view``   (H, W) float32              POM only: height fetches on the view ray
``fetches_light``  (H, W) float32              POM only: height fetches on the light ray
=================  ==========================  ==========================================

Uncovered pixels hold 0, never NaN. On disk: one multi-channel float32 EXR (channels
``coverage u v t nx ny nz visibility R G B fetches_view fetches_light``) and a JSON sidecar
with provenance, written atomically.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from study.core.cache import atomic_path, write_bytes_atomic, write_text_atomic

# buffer name -> EXR channel names, in the documented order
CHANNELS: dict[str, tuple[str, ...]] = {
    "coverage": ("coverage",),
    "uv": ("u", "v"),
    "t": ("t",),
    "normal": ("nx", "ny", "nz"),
    "visibility": ("visibility",),
    "radiance": ("R", "G", "B"),
    "fetches_view": ("fetches_view",),
    "fetches_light": ("fetches_light",),
}


class BufferError(ValueError):
    """A buffers dict or file does not follow the buffers record (docs/conventions.md)."""


def validate(buffers: dict[str, np.ndarray], where: str = "buffers") -> tuple[int, int]:
    """Check names, shapes and finiteness; return (H, W)."""
    if "coverage" not in buffers:
        raise BufferError(f"{where}: no 'coverage' buffer")
    h, w = buffers["coverage"].shape[:2]
    for name, arr in buffers.items():
        if name not in CHANNELS:
            raise BufferError(f"{where}: unknown buffer {name!r}; expected one of {list(CHANNELS)}")
        n = len(CHANNELS[name])
        want = (h, w) if n == 1 else (h, w, n)
        if arr.shape != want:
            raise BufferError(f"{where}: buffer {name!r} has shape {arr.shape}, expected {want}")
        if arr.dtype != bool and not np.isfinite(arr).all():
            raise BufferError(f"{where}: buffer {name!r} holds NaN or Inf")
    return h, w


def clean(buffers: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Cast to the record's dtypes and zero every uncovered pixel."""
    cov = np.asarray(buffers["coverage"]).astype(bool)
    out: dict[str, np.ndarray] = {"coverage": cov}
    for name, arr in buffers.items():
        if name == "coverage":
            continue
        a = np.nan_to_num(np.asarray(arr, dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
        mask = cov if a.ndim == 2 else cov[..., None]
        out[name] = np.where(mask, a, np.float32(0.0)).astype(np.float32)
    return out


def save_depth(folder: str | Path, depth: np.ndarray) -> Path:
    """``folder/depth.npy``: the exact float32 depth array a render sampled (docs/
    conventions.md: every command that writes buffers to ``--out`` writes it), atomic."""
    import io

    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(depth, np.float32))
    path = Path(folder) / "depth.npy"
    write_bytes_atomic(path, buf.getvalue())
    return path


def save(path: str | Path, buffers: dict[str, np.ndarray], meta: dict[str, Any]) -> Path:
    """Write ``path`` (.exr) and its sidecar ``path`` with .json; both atomic."""
    import OpenEXR

    path = Path(path).with_suffix(".exr")
    validate(buffers, str(path))
    channels: dict[str, np.ndarray] = {}
    for name, arr in buffers.items():
        names = CHANNELS[name]
        a = np.ascontiguousarray(arr, dtype=np.float32)
        if len(names) == 1:
            channels[names[0]] = a
        else:
            for i, c in enumerate(names):
                channels[c] = np.ascontiguousarray(a[..., i])
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with atomic_path(path) as tmp:
        OpenEXR.File(header, channels).write(str(tmp))
    write_text_atomic(path.with_suffix(".json"), json.dumps(meta, indent=1, sort_keys=True))
    return path


def load(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read an EXR written by :func:`save` and its sidecar."""
    from study.core.heightfield import open_exr

    path = Path(path).with_suffix(".exr")
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such buffers file")
    try:
        chans = open_exr(path, separate_channels=True).channels()
    except Exception as exc:  # noqa: BLE001
        raise BufferError(f"{path}: not a readable EXR ({exc})") from exc
    buffers: dict[str, np.ndarray] = {}
    for name, names in CHANNELS.items():
        if not all(c in chans for c in names):
            continue
        planes = [np.asarray(chans[c].pixels, dtype=np.float32) for c in names]
        buffers[name] = planes[0] if len(planes) == 1 else np.stack(planes, axis=-1)
    if "coverage" not in buffers:
        raise BufferError(f"{path}: no 'coverage' channel")
    buffers["coverage"] = buffers["coverage"] > 0.5
    side = path.with_suffix(".json")
    meta = json.loads(side.read_text()) if side.exists() else {}
    return buffers, meta


def to_arrays(buffers: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Buffers as plain arrays for the npz cache (coverage as uint8)."""
    return {k: (v.astype(np.uint8) if v.dtype == bool else v) for k, v in buffers.items()}


def from_arrays(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    out = dict(arrays)
    out["coverage"] = out["coverage"].astype(bool)
    return out


def srgb(linear: np.ndarray) -> np.ndarray:
    """Linear values in [0, 1] (clipped) to sRGB-encoded floats in [0, 1]."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def exposure(truth: dict[str, np.ndarray]) -> float:
    """One exposure for pictures compared with ``truth``: its covered radiance's 99th
    percentile maps to white (1 without radiance)."""
    if "radiance" not in truth or not truth["coverage"].any():
        return 1.0
    return 1.0 / max(float(np.percentile(truth["radiance"][truth["coverage"]], 99)), 1e-3)


def picture(buffers: dict[str, np.ndarray], kind: str = "shaded", exposure: float = 1.0
            ) -> np.ndarray:
    """A displayable (H, W, 3) float image in [0, 1] of a buffers dict, black where
    uncovered. ``kind``: ``"shaded"`` (sRGB radiance times ``exposure``; falls back to
    ``"uv"`` when there is no radiance), ``"uv"`` (u red, v green, darkened in shadow),
    ``"visibility"`` (gray)."""
    cov = buffers["coverage"][..., None]
    if kind == "shaded" and ("radiance" not in buffers or float(buffers["radiance"].max()) <= 0):
        kind = "uv"
    if kind == "shaded":
        img = srgb(buffers["radiance"] * exposure)
    elif kind == "visibility" and "visibility" in buffers:
        img = np.repeat(buffers["visibility"][..., None], 3, axis=-1) * 0.85 + 0.15
    else:
        uv = buffers["uv"]
        img = np.stack([uv[..., 0], uv[..., 1], np.full_like(uv[..., 0], 0.5)], -1)
        if "visibility" in buffers:
            img = img * (0.35 + 0.65 * buffers["visibility"][..., None])
    return np.where(cov, np.clip(img, 0.0, 1.0), 0.0)


def rgba8(image: np.ndarray) -> np.ndarray:
    """An (H, W, 3) float image in [0, 1] as the (H, W, 4) uint8 RGBA that
    ``matplotlib.image.imsave`` writes: each channel ``uint8(clip(x) * 255)`` (truncated),
    alpha 255, a NaN pixel transparent black. Elementwise, so panels quantized apart and
    put side by side equal the quantized whole."""
    image = np.clip(np.asarray(image, dtype=np.float64), 0, 1)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) image, got shape {image.shape}")
    rgba = np.empty((*image.shape[:2], 4), np.uint8)
    rgba[..., :3] = (np.nan_to_num(image) * 255).astype(np.uint8)
    rgba[..., 3] = 255
    rgba[np.isnan(image).any(axis=2)] = 0  # as imsave: a NaN pixel is transparent black
    return rgba


def png_bytes(image: np.ndarray) -> bytes:
    """The PNG file of an image: an (H, W, 3) float image in [0, 1] (quantized by
    :func:`rgba8`) or an (H, W, 4) uint8 RGBA one as it is, with matplotlib's Software text,
    at zlib level 1 (a third of the time of the default level)."""
    import io

    import matplotlib
    import PIL.Image
    import PIL.PngImagePlugin

    image = np.asarray(image)
    if image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 4:
        rgba = np.ascontiguousarray(image)
    else:
        rgba = rgba8(image)
    info = PIL.PngImagePlugin.PngInfo()
    info.add_text("Software", f"Matplotlib version{matplotlib.__version__}, "
                              "https://matplotlib.org/")
    out = io.BytesIO()
    PIL.Image.frombuffer("RGBA", (rgba.shape[1], rgba.shape[0]), rgba, "raw", "RGBA", 0,
                         1).save(out, format="png", pnginfo=info, dpi=(100, 100),
                                 compress_level=1)
    return out.getvalue()


def save_png(path: str | Path, image: np.ndarray) -> Path:
    """Write :func:`png_bytes` of ``image`` to ``path``, atomically."""
    path = Path(path)
    write_bytes_atomic(path, png_bytes(image))
    return path
