"""tools/gpu_bench.sh and tools/gpu_bench.py on a machine without a GPU (this one): both
refuse in one line, the Python part runs on llvmpipe with --smoke, and the report's
performance section never shows a smoke run as GPU numbers."""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from study.report.document import Doc, Report
from study.report.sections import performance

ROOT = Path(__file__).resolve().parents[1]
NO_GPU = shutil.which("nvidia-smi") is None


def _tool():
    spec = importlib.util.spec_from_file_location("gpu_bench", ROOT / "tools" / "gpu_bench.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.skipif(not NO_GPU, reason="this machine has nvidia-smi")
def test_the_script_refuses_in_one_line_without_an_nvidia_gpu(tmp_path):
    proc = subprocess.run(["bash", str(ROOT / "tools" / "gpu_bench.sh"), "--out",
                           str(tmp_path / "gpu")], capture_output=True, text=True,
                          cwd=tmp_path, env={**os.environ, "PATH": "/usr/bin:/bin"})
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "no NVIDIA GPU here" in proc.stderr
    assert not (tmp_path / "gpu").exists()


def test_the_script_runs_its_python_part_with_smoke(tmp_path):
    # --smoke skips the GPU checks; POM_STUDY_PYTHON: an interpreter with the package, no
    # `make setup`
    env = {**os.environ, "POM_STUDY_PYTHON": sys.executable,
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.run(["bash", str(ROOT / "tools" / "gpu_bench.sh"), "--smoke", "--out",
                           str(tmp_path / "gpu"), "--cache-dir", str(tmp_path / "cache")],
                          capture_output=True, text=True, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "SMOKE TEST, not GPU numbers" in proc.stdout
    assert json.loads((tmp_path / "gpu" / "gpu_bench.json").read_text())["smoke"] is True


@pytest.mark.skipif(not NO_GPU, reason="this machine has nvidia-smi")
def test_the_script_refuses_a_gpu_without_nvidias_egl_library(tmp_path):
    # an nvidia-smi that lists a GPU, and no libEGL_nvidia: GL would fall back to llvmpipe
    fake = tmp_path / "bin" / "nvidia-smi"
    fake.parent.mkdir()
    fake.write_text("#!/bin/sh\necho 'GPU 0: Fake GPU (UUID: GPU-0)'\n")
    fake.chmod(0o755)
    env = {**os.environ, "PATH": f"{fake.parent}:/usr/sbin:/usr/bin:/sbin:/bin"}
    env.pop("__EGL_VENDOR_LIBRARY_FILENAMES", None)
    proc = subprocess.run(["bash", str(ROOT / "tools" / "gpu_bench.sh")], capture_output=True,
                          text=True, cwd=tmp_path, env=env)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "libEGL_nvidia.so.0" in proc.stderr


@pytest.mark.skipif(not NO_GPU, reason="on a GPU the tool runs; its refusal is of llvmpipe")
def test_the_python_part_refuses_llvmpipe_and_runs_on_it_with_smoke(tmp_path, capsys):
    gpu_bench = _tool()
    out = tmp_path / "results" / "gpu"
    cache = ["--cache-dir", str(tmp_path / "cache")]
    # GL on a software rasterizer: refused in one line, nothing written
    assert gpu_bench.main(["--out", str(out), *cache]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "software rasterizer" in err and "--smoke" in err
    assert not out.exists()
    # --smoke: the same code on llvmpipe, every built-in method timed on two small maps
    assert gpu_bench.main(["--smoke", "--out", str(out), *cache]) == 0
    printed = capsys.readouterr().out
    assert "SMOKE TEST, not GPU numbers" in printed and "pom default" in printed
    summary = json.loads((out / "gpu_bench.json").read_text())
    assert summary["smoke"] and summary["maps"] == [32, 64]
    assert "llvmpipe" in summary["gl_renderer"]
    import pom_gl

    for m in (32, 64):
        timed = {r["method"] for r in summary["frames"] if r["map"] == m}
        assert timed == set(pom_gl.list_methods())
    assert all(r["frame_wall_ms"] > 0 and r["frame_gpu_ms"] is None
               for r in summary["frames"])  # timer queries mean nothing on llvmpipe
    assert [t["map"] for t in summary["truths"]] == [32, 64]
    assert all(t["truth_s_per_view"] > 0 for t in summary["truths"])

    # the performance section: a smoke run is not GPU numbers; a GPU run's file is shown
    report = Report(results_dir=tmp_path / "results" / "quick",
                    report_dir=tmp_path / "report")
    doc = Doc()
    performance._perf_gpu(doc, report)
    assert "On a GPU: none measured yet" in doc.markdown()
    assert not (tmp_path / "report" / "data").exists()
    gpu = {**summary, "smoke": False, "gpu": "NVIDIA H100 80GB HBM3, 560.35",
           "frames": [{**r, "frame_gpu_ms": r["frame_wall_ms"]} for r in summary["frames"]]}
    (out / "gpu_bench.json").write_text(json.dumps(gpu))
    doc = Doc()
    performance._perf_gpu(doc, report)
    md = doc.markdown()
    assert "On a GPU: NVIDIA H100 80GB HBM3" in md and "| 32^2 map (ms) | 64^2 map (ms) |" in md
    assert "| pom default |" in md and "truth, 64^2 map" in md
    kept = tmp_path / "report" / "data" / "gpu_bench.json"
    assert json.loads(kept.read_text())["gpu"].startswith("NVIDIA H100")
