#!/usr/bin/env bash
# The package as a user gets it: build the wheel from this tree, install it into a fresh
# virtual environment and, from a temporary folder (no repository in sight), run
# `pom-study grade relief`, `pom-study check` and `pom-study run --dry-run`.
# Called by `make test`. The wheel's cache lives in the temporary folder too.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkdir "$work/src"
tar -C "$root" --exclude=./.venv --exclude=./.cache --exclude=./results --exclude=./.git \
    --exclude=./build --exclude='*.egg-info' --exclude=__pycache__ -cf - . | tar -C "$work/src" -xf -
quiet() { "$@" 2>&1 | { grep -v '^WARNING: Location' || true; }; }  # this machine's pip config
quiet "$root/.venv/bin/python" -m pip wheel -q --no-deps -w "$work/dist" "$work/src"
"$root/.venv/bin/python" -m venv "$work/venv"
quiet "$work/venv/bin/python" -m pip install -q "$work"/dist/*.whl
cd "$work"
export POM_STUDY_CACHE="$work/cache"
pom="$work/venv/bin/pom-study"
"$pom" grade relief --out "$work/grade" | tail -n 1
"$pom" check --out "$work/check" | tail -n 2
"$pom" run --dry-run --results "$work/results" | tail -n 1
echo "wheel smoke test: grade, check and run --dry-run work from an installed wheel"
