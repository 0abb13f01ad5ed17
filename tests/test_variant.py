"""The one place that picks Mitsuba's variant."""

from __future__ import annotations

import subprocess
import sys

from study.core import variant


def test_wrong_libllvm_falls_back_without_crashing(tmp_path, monkeypatch) -> None:
    # A file that is not a shared library at all: drjit cannot load it. The probe runs in a
    # subprocess, so this process survives and the choice falls back to scalar_rgb with a
    # reason that names the path.
    bogus = tmp_path / "libLLVM-99.so"
    bogus.write_bytes(b"not a library")
    monkeypatch.setattr(variant, "llvm_candidates", lambda: [str(bogus)])
    monkeypatch.setattr(variant, "_cuda_present", lambda: False)
    monkeypatch.delenv("POM_STUDY_VARIANT", raising=False)
    choice = variant.select_variant(use_cache=False)
    assert choice.name == "scalar_rgb"
    assert str(bogus) in choice.reason and "failed" in choice.reason


def test_aborting_libllvm_is_survived(monkeypatch) -> None:
    # Debian 12's libLLVM 15 makes drjit abort the process (SIGABRT) when it compiles a
    # min/max kernel. Where it is installed, probing it must report failure, not kill us.
    path = "/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1"
    import os

    if not os.path.exists(path):
        path = "/nonexistent/libLLVM-15.so"
    ok, detail = variant.probe("llvm_ad_rgb", path)
    assert not ok and "failed" in detail


def test_override_is_respected_and_checked(monkeypatch) -> None:
    monkeypatch.setenv("POM_STUDY_VARIANT", "scalar_rgb")
    assert variant.select_variant(use_cache=False).name == "scalar_rgb"
    monkeypatch.setenv("POM_STUDY_VARIANT", "cuda_rgb_typo")
    try:
        variant.select_variant(use_cache=False)
    except ValueError as exc:
        assert "cuda_rgb_typo" in str(exc) and "llvm_ad_rgb" in str(exc)
    else:
        raise AssertionError("an unknown override must be refused")


def test_chosen_variant_imports_in_a_fresh_process() -> None:
    # The whole chain in a clean interpreter: choose, set DRJIT_LIBLLVM_PATH, import.
    code = (
        "from study.core.variant import mitsuba, active_variant\n"
        "mi = mitsuba()\n"
        "print(mi.variant(), active_variant().name)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    got, chosen = out.stdout.split()
    assert got == chosen and got in variant.KNOWN_VARIANTS
