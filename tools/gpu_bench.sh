#!/usr/bin/env bash
# The GPU numbers of the report's performance section (docs/scaling.md), from a fresh
# checkout on a machine with an NVIDIA GPU:
#
#   bash tools/gpu_bench.sh [--out results/gpu] [--maps 1024 4096] ...   # tools/gpu_bench.py's options
#   bash tools/gpu_bench.sh --smoke                                         # no GPU: tests the script
#
# 1. Refuses, in one line, where no NVIDIA GPU answers (nvidia-smi) or NVIDIA's EGL vendor
#    library is missing, unless --smoke.
# 2. Points glvnd's EGL at NVIDIA's vendor file (10_nvidia.json; one is written to a temporary
#    file where libEGL_nvidia.so.0 is installed without it), so moderngl's EGL context is the
#    GPU's and not Mesa's llvmpipe; Mitsuba picks cuda_ad_rgb itself (study/core/variant.py:
#    a CUDA device that answers its probe; POM_STUDY_VARIANT overrides).
# 3. `make setup` (the .venv with the package, Debian's libLLVM 19; PYTHON=python3.12 picks the
#    interpreter; without network, PIP_NO_INDEX=1 PIP_FIND_LINKS=DIR installs from wheels), or
#    POM_STUDY_PYTHON=/path/to/python: an interpreter that already has the package.
# 4. Runs tools/gpu_bench.py, which checks GL_RENDERER and the variant again in the process
#    that measures, and writes <out>/gpu_bench.json and gpu_bench.csv.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
cd "$root"
smoke=0
for arg in "$@"; do [ "$arg" = "--smoke" ] && smoke=1; done
refuse() { echo "tools/gpu_bench.sh: $*" >&2; exit 2; }

if [ "$smoke" = 0 ]; then
  if ! command -v nvidia-smi >/dev/null 2>&1 || ! nvidia-smi -L 2>/dev/null | grep '^GPU' >/dev/null; then
    refuse "no NVIDIA GPU here (nvidia-smi lists none): run it on a machine with one, or with --smoke to test the script on this one"
  fi
  if [ -z "${__EGL_VENDOR_LIBRARY_FILENAMES:-}" ]; then
    for f in /usr/share/glvnd/egl_vendor.d/10_nvidia.json /etc/glvnd/egl_vendor.d/10_nvidia.json \
             /usr/local/nvidia/share/glvnd/egl_vendor.d/10_nvidia.json; do
      if [ -e "$f" ]; then export __EGL_VENDOR_LIBRARY_FILENAMES="$f"; break; fi
    done
  fi
  if [ -z "${__EGL_VENDOR_LIBRARY_FILENAMES:-}" ]; then
    ldconfig -p 2>/dev/null | grep 'libEGL_nvidia\.so\.0' >/dev/null \
      || refuse "NVIDIA's EGL library (libEGL_nvidia.so.0) is not installed: GL would run on Mesa's llvmpipe; install the driver's EGL part (Debian: libegl-nvidia0, or the container's graphics capability)"
    vendor=$(mktemp --suffix=.json)
    trap 'rm -f "$vendor"' EXIT
    printf '{"file_format_version": "1.0.0", "ICD": {"library_path": "libEGL_nvidia.so.0"}}\n' > "$vendor"
    export __EGL_VENDOR_LIBRARY_FILENAMES="$vendor"
  fi
  echo "EGL vendor: $__EGL_VENDOR_LIBRARY_FILENAMES; GPU: $(nvidia-smi --query-gpu=name,driver_version --format=csv,noheader | head -n 1)"
fi

if [ -n "${POM_STUDY_PYTHON:-}" ]; then
  python="$POM_STUDY_PYTHON"   # an interpreter that already has the package: no setup
else
  make setup
  python=.venv/bin/python
fi
export PYTHONUNBUFFERED=1
exec "$python" tools/gpu_bench.py "$@"
