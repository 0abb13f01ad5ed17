# pom-study: two commands. `make study` runs the main job, `make test` the tests.
# Both set up what they need first (a .venv, the package, Debian's libLLVM 19 for drjit).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
PRESET ?= quick
# `make study PDF=1` also prints the report as report/index.pdf (headless Chromium)
PDF    ?=

.PHONY: study test bench setup clean lint

# The tuned step schedules first (results/tune/<method>), so the run's report shows them;
# the engines' schedules are POM's, so they are compared for pom only.
study: setup
	$(BIN)/pom-study tune --method pom --preset $(PRESET)
	$(BIN)/pom-study tune --method relief --preset $(PRESET) --no-engines
	$(BIN)/pom-study tune --method quadtree --preset $(PRESET) --no-engines
	$(BIN)/pom-study run --preset $(PRESET) $(if $(PDF),--pdf)

# The benchmark (run time against error, the study cold and warm): not part of `make test`.
bench: setup
	$(BIN)/pom-study bench --preset $(PRESET)

test: setup
	$(BIN)/python -m pytest -q
	$(BIN)/pom-study check
	bash tools/wheel_smoke.sh

setup: $(STAMP)

$(STAMP): pyproject.toml tools/setup_system.sh
	bash tools/setup_system.sh
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

lint: setup
	$(BIN)/ruff check .

clean:
	rm -rf results .cache
