"""The one place that picks Mitsuba's variant (and drjit's libLLVM).

Order: ``$POM_STUDY_VARIANT`` if set; ``cuda_ad_rgb`` where a CUDA device answers a probe;
``llvm_ad_rgb`` where a probe succeeds with ``DRJIT_LIBLLVM_PATH`` pointing at a libLLVM
that drjit supports; else ``scalar_rgb`` with a one-line notice saying why.

Every probe runs in a **subprocess**: drjit with an unsupported libLLVM (Debian 12's LLVM 15)
aborts the whole process with SIGABRT, which cannot be caught. The probe result is a cache
entry (kind ``variant``) keyed by the library files and package versions, kept in the cache
the command uses (``--cache-dir``; nowhere with ``--no-cache``), so later runs do not pay
for it.

Call :func:`mitsuba` to get the module with the variant set; never ``import mitsuba``
elsewhere before it, because ``DRJIT_LIBLLVM_PATH`` must be set before the import.
"""

from __future__ import annotations

import glob
import hashlib
import importlib.metadata
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from study.core.cache import CODE_SOURCES

if TYPE_CHECKING:
    from study.core.cache import Cache

SUPPORTED_LLVM_MIN = 16  # drjit 1.5 refuses < 15 and aborts on 15
LLVM_DIRS = ("/usr/lib/x86_64-linux-gnu", "/usr/lib/aarch64-linux-gnu", "/usr/lib64", "/usr/lib")
KNOWN_VARIANTS = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")

_PROBE_SCRIPT = r"""
import sys
import drjit as dr
import mitsuba as mi
import numpy as np
mi.set_variant(sys.argv[1])
# min/max kernels are what libLLVM 15 cannot compile ("Cannot select: fminimum").
x = dr.maximum(dr.minimum(dr.arange(mi.Float, 3) + 1.0, 2.5), 1.5)
assert abs(float(np.sum(np.asarray(x))) - 6.0) < 1e-5
scene = mi.load_dict({
    "type": "scene",
    "integrator": {"type": "direct"},
    "shape": {"type": "rectangle"},
    "light": {"type": "directional", "direction": [0, 0, -1]},
    "sensor": {
        "type": "perspective",
        "to_world": mi.ScalarTransform4f().look_at(origin=[0, 0, 3], target=[0, 0, 0], up=[0, 1, 0]),
        "film": {"type": "hdrfilm", "width": 8, "height": 8},
    },
})
img = np.asarray(mi.render(scene, spp=2))
assert np.isfinite(img).all() and img.max() > 0
print("ok")
"""


@dataclass(frozen=True)
class VariantChoice:
    """The chosen variant, the libLLVM it uses (or None) and why it was chosen."""

    name: str
    llvm_path: str | None
    reason: str

    def line(self) -> str:
        lib = f" (libLLVM: {self.llvm_path})" if self.llvm_path else ""
        return f"Mitsuba variant: {self.name}{lib}: {self.reason}"


def llvm_candidates() -> list[str]:
    """libLLVM files drjit could use, preferred first: ``$DRJIT_LIBLLVM_PATH``, then the
    highest supported version found in the system library folders."""
    found: list[tuple[int, str]] = []
    for folder in LLVM_DIRS:
        for path in glob.glob(os.path.join(folder, "libLLVM*.so*")):
            m = re.search(r"libLLVM[-.]?(\d+)", os.path.basename(path))
            if m and int(m.group(1)) >= SUPPORTED_LLVM_MIN:
                found.append((int(m.group(1)), path))
    found.sort(key=lambda item: (-item[0], len(item[1])))
    ordered = [p for _, p in found]
    env = os.environ.get("DRJIT_LIBLLVM_PATH")
    if env:
        ordered = [env] + [p for p in ordered if p != env]
    seen: set[str] = set()
    unique = []
    for p in ordered:
        real = os.path.realpath(p)
        if real not in seen:
            seen.add(real)
            unique.append(p)
    return unique


def probe(variant: str, llvm_path: str | None = None, timeout_s: float = 120.0) -> tuple[bool, str]:
    """Try ``variant`` in a fresh interpreter. Returns (works, one-line detail)."""
    env = dict(os.environ)
    if llvm_path:
        env["DRJIT_LIBLLVM_PATH"] = llvm_path
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE_SCRIPT, variant],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout_s,
        )
    except subprocess.TimeoutExpired:
        return False, f"probe of {variant} timed out after {timeout_s:.0f} s"
    if proc.returncode == 0 and proc.stdout.strip().endswith("ok"):
        return True, "probe passed"
    tail = (proc.stderr or proc.stdout).strip().splitlines()
    last = tail[-1] if tail else ""
    how = f"signal {-proc.returncode}" if proc.returncode < 0 else f"exit {proc.returncode}"
    return False, f"probe of {variant} failed ({how}): {last[:160]}"


VARIANT_SOURCES = CODE_SOURCES


def _check_choice(value: Any) -> None:
    """Schema of a cached probe result (raises on a bad one: it is probed again)."""
    from study.core.cache import BadEntry, require_keys

    require_keys(value, ("name", "llvm_path", "reason"), "variant probe")
    if value["name"] not in KNOWN_VARIANTS or not isinstance(value["reason"], str) or not \
            isinstance(value["llvm_path"], (str, type(None))):
        raise BadEntry(f"variant probe: not a choice: {value!r}")


def _fingerprint(paths: list[str]) -> str:
    parts = [sys.executable]
    for dist in ("mitsuba", "drjit"):
        try:
            parts.append(f"{dist}=={importlib.metadata.version(dist)}")
        except importlib.metadata.PackageNotFoundError:
            parts.append(f"{dist}==missing")
    for p in paths:
        try:
            st = os.stat(p)
            parts.append(f"{os.path.realpath(p)}:{st.st_size}:{int(st.st_mtime)}")
        except OSError:
            parts.append(f"{p}:missing")
    parts.append("cuda:" + str(os.path.exists("/dev/nvidia0")))
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]


def _cuda_present() -> bool:
    return os.path.exists("/dev/nvidia0") or os.path.exists("/dev/nvidiactl")


def select_variant(use_cache: bool = True, cache: Cache | None = None) -> VariantChoice:
    """Decide the variant without importing mitsuba in this process. The probe's result is
    kept in ``cache`` (default: the default cache; a disabled one keeps nothing)."""
    override = os.environ.get("POM_STUDY_VARIANT", "").strip()
    candidates = llvm_candidates()
    if override:
        if override not in KNOWN_VARIANTS:
            raise ValueError(
                f"POM_STUDY_VARIANT={override!r} is not a variant pom-study supports; "
                f"expected one of {', '.join(KNOWN_VARIANTS)}"
            )
        llvm = candidates[0] if override == "llvm_ad_rgb" and candidates else None
        return VariantChoice(override, llvm, "set by POM_STUDY_VARIANT")

    if not use_cache:
        return _probe_all(candidates)
    from study.core.cache import Cache, CacheError

    store = cache if cache is not None else Cache()
    key = store.key("variant", {"fingerprint": _fingerprint(candidates)}, VARIANT_SOURCES)
    cached = store.load_json("variant", key, validate=_check_choice)
    if cached is not None:
        return VariantChoice(cached["name"], cached["llvm_path"], cached["reason"])
    choice = _probe_all(candidates)
    try:
        store.save_json("variant", key, dict(choice.__dict__))
    except CacheError:
        pass  # a read-only cache: probe again next time (the products' writes will say so)
    return choice


def _probe_all(candidates: list[str]) -> VariantChoice:
    notes = []
    if _cuda_present():
        ok, detail = probe("cuda_ad_rgb")
        if ok:
            return VariantChoice("cuda_ad_rgb", None, "a CUDA device answered the probe")
        notes.append(detail)
    if not candidates:
        notes.append(
            f"no libLLVM >= {SUPPORTED_LLVM_MIN} found (install it: apt-get install -y libllvm19)"
        )
    for path in candidates:
        ok, detail = probe("llvm_ad_rgb", path)
        if ok:
            return VariantChoice("llvm_ad_rgb", path, "the llvm probe passed")
        notes.append(f"{path}: {detail}")
    return VariantChoice("scalar_rgb", None, "fallback, slow; " + "; ".join(notes))


_ACTIVE: VariantChoice | None = None


def active_variant(cache: Cache | None = None) -> VariantChoice:
    """The variant of this process, chosen once (and printed once to stderr). The first
    call decides; commands pass their cache so the probe's result is kept there."""
    global _ACTIVE
    if _ACTIVE is None:
        _ACTIVE = select_variant(cache=cache)
        if _ACTIVE.llvm_path:
            os.environ["DRJIT_LIBLLVM_PATH"] = _ACTIVE.llvm_path
        if _ACTIVE.name == "scalar_rgb" and "POM_STUDY_VARIANT" not in os.environ:
            print(f"pom-study notice: {_ACTIVE.line()}", file=sys.stderr)
    return _ACTIVE


def mitsuba():
    """The mitsuba module with the chosen variant set."""
    choice = active_variant()
    import mitsuba as mi  # noqa: PLC0415 - must follow DRJIT_LIBLLVM_PATH

    if mi.variant() != choice.name:
        try:
            mi.set_variant(choice.name)
        except (ImportError, RuntimeError) as exc:  # a variant this machine cannot run
            why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise ValueError(f"Mitsuba variant {choice.name} ({choice.reason}) does not work "
                             f"here: {why}; unset POM_STUDY_VARIANT to let pom-study choose"
                             ) from None
    return mi
