# Two entry points: `make run` (set up if needed, run the main job) and
# `make test` (set up if needed, run the test suite). Both are idempotent: the
# virtual environment is rebuilt only when the files that define it change.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test reproduce bench bench-ros bench-recording bench-suite bench-fastloop venv clean browser

DEPS    := $(VENV)/.deps-installed
SOURCES := $(shell find pea_stage -name '*.py' -o -name '*.csv' -o -name '*.json') $(wildcard config/*.yaml) $(wildcard config/stages/*.yaml) $(wildcard config/controller/*.yaml)

venv: $(STAMP)

# Third-party packages: only when the pinned lists change.
$(DEPS): requirements.txt constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	touch $(DEPS)

# The package itself (a regular, non-editable install, so its console scripts land
# in $(BIN)): only when its sources or packaging change.
$(STAMP): $(DEPS) setup.py setup.cfg package.xml $(SOURCES)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation --force-reinstall .
	rm -rf build pea_stage.egg-info
	touch $(STAMP)

# The main job: the offline reproduction, then both published experiments through the
# ROS graph in lockstep (10 µm step, complex signal), recorded to MCAP, with the
# tables computed from the recordings and the plots; then the short benchmark: the
# robust NTSMC against the baselines on the realistic stage, from position alone;
# last, one real-time run of the fast loop (the stage node: 10 kHz on the wall clock,
# recorded) with its rate, lateness and RMSE beside the offline figure.
run: $(STAMP)
	$(BIN)/simulate --preset thesis --out-dir runs/offline
	PATH="$(CURDIR)/$(BIN):$$PATH" scripts/reproduce.sh -o runs/reproduce
	$(BIN)/benchmark suite --quick --workers 2 --out-dir runs/benchmark-quick --force
	$(BIN)/python scripts/bench_fastloop.py --duration 3 --out runs/fastloop.json

# The fast loop for 10 s, quiet, then beside a CPU hog (figures in runs/).
bench-fastloop: $(STAMP)
	$(BIN)/python scripts/bench_fastloop.py --duration 10 --out runs/fastloop_quiet.json
	$(BIN)/python scripts/bench_fastloop.py --duration 10 --hog --out runs/fastloop_hog.json

# All 14 published steps and the complex signal through the ROS graph (≈ 30 min).
reproduce: $(STAMP)
	PATH="$(CURDIR)/$(BIN):$$PATH" scripts/reproduce.sh --full -o runs/reproduce_full

# The sources byte-compiled first: the suite imports them in a few hundred subprocesses,
# which would each compile them again where PYTHONDONTWRITEBYTECODE is set. Two pytest
# processes side by side: the wall-clock tests, and the others (scripts/run_tests.sh).
test: $(STAMP) browser
	$(BIN)/python -m compileall -q pea_stage
	PYTHON=$(BIN)/python scripts/run_tests.sh

# Headless Chromium and its driver for test/test_html_report.py (Debian packages;
# installed only when missing, so a machine that has them never calls apt-get; without
# the recommended desktop packages, which headless Chromium does not use: 20 packages
# instead of 108).
browser:
	@test -x /usr/bin/chromium -a -x /usr/bin/chromedriver || { \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium chromium-driver; }

bench: $(STAMP)
	$(BIN)/python scripts/bench_core.py

# The whole benchmark suite (every law × stage × reference × rate), regenerating
# docs/benchmark (report.md, results.json, plots).
bench-suite: $(STAMP)
	$(BIN)/benchmark suite --out-dir docs/benchmark --workers 2 --force

bench-ros: $(STAMP)
	$(BIN)/python scripts/bench_ros.py

bench-recording: $(STAMP)
	PATH="$(CURDIR)/$(BIN):$$PATH" $(BIN)/python scripts/bench_recording.py --ros

clean:
	rm -rf $(VENV) build install log runs .pytest_cache
