# rths — quick start:  make demo   (runs the paper's El Centro 20 % + AMD test)
#                      make test   (the test suite)
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CORE := $(VENV)/.installed-core
# ground-motion records for the tests (JMA Kobe, JR Takatori): the workplace's shared folder
RECORDS ?= $(abspath $(firstword $(wildcard ../shared/ground_motions /work/shared/ground_motions)))
# the vRTHS benchmark's own .mat files (Case_1..4.mat, ElCentro.mat): the same shared folder
VRTHS ?= $(abspath $(firstword $(wildcard ../shared/benchmarks/vrths /work/shared/benchmarks/vrths)))

.PHONY: venv sysdeps demo demo-realtime test bench bench-vrths distant faults lint clean console-js \
	docs

# Installs go through uv (from PyPI, into the venv) where it installs: the same packages as
# pip resolves, in 30 s instead of 82 s (`make venv` on a fresh clone here); pip when uv
# cannot be had. --compile-bytecode: compiled at install, as pip does. Without it, where
# PYTHONDONTWRITEBYTECODE is set (as on CI's machine), every process the tests start would
# compile numpy, scipy, pydantic... from source again (measured: importing scipy.linalg,
# pydantic, zenoh and numpy 1.15 s instead of 0.50 s, median of 8).
INSTALL = { $(BIN)/pip install --quiet uv >/dev/null 2>&1 && \
	$(BIN)/uv pip install --quiet --compile-bytecode --python $(BIN)/python $(1); } || $(BIN)/pip install --quiet $(1)

# what the demo needs: the package and its core dependencies, no extras
$(CORE): pyproject.toml setup.py
	$(PY) -m venv $(VENV)
	$(call INSTALL,-e .)
	touch $(CORE)

# the tests' (pytest, the notebooks' kernel, pandas, mkdocs for the site...): the [test] extra
$(STAMP): $(CORE)
	$(call INSTALL,-e '.[test]')
	touch $(STAMP)

venv: $(STAMP)

# The paper's case, four OS processes over Zenoh on loopback, lockstep (deterministic).
# Each run gets a fresh folder runs/demo/<UTC time>/ (recordings are never overwritten), the
# newest linked as runs/demo/latest.
demo: $(CORE)
	@d=runs/demo/$$(date -u +%Y%m%dT%H%M%S)-$$$$; mkdir -p $$d && \
	$(BIN)/rths run examples/paper/elcentro20_amd.toml --pace afap \
		--out $$d/recording.mcap --summary $$d/summary.json; rc=$$?; \
	ln -sfn $$(basename $$d) runs/demo/latest && \
	$(BIN)/rths info $$d/recording.mcap && exit $$rc

# The same on the absolute 2 ms clock (the defaults ride out a shared VM's 20-100 ms stalls:
# late targets are dropped and held, counted in the summary).
demo-realtime: $(CORE)
	@d=runs/demo-realtime/$$(date -u +%Y%m%dT%H%M%S)-$$$$; mkdir -p $$d && \
	$(BIN)/rths run examples/paper/elcentro20_amd.toml --pace realtime \
		--out $$d/recording.mcap --summary $$d/summary.json; rc=$$?; \
	ln -sfn $$(basename $$d) runs/demo-realtime/latest && \
	$(BIN)/rths info $$d/recording.mcap && exit $$rc

# system packages the tests need: iproute2 for the network-namespace tests, Debian's chromium
# and its driver for the console's browser tests (Playwright drives /usr/bin/chromium; a
# browser download by `playwright install` is never used), BLAS and LAPACK for OpenSeesPy (the
# extra rths[opensees]); apt-get update once, if missing
SYSPKGS = $(if $(shell command -v ip),,iproute2) $(if $(wildcard /usr/bin/chromium),,chromium) \
	$(if $(wildcard /usr/bin/chromedriver),,chromium-driver) \
	$(shell ldconfig -p 2>/dev/null | grep -q 'libblas\.so\.3' || echo libblas3) \
	$(shell ldconfig -p 2>/dev/null | grep -q 'liblapack\.so\.3' || echo liblapack3)
sysdeps:
	@[ -z "$(strip $(SYSPKGS))" ] || { [ "$$(id -u)" = 0 ] && apt-get update -qq && \
		DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(SYSPKGS) >/dev/null; } || \
		echo "missing $(SYSPKGS): netns / console browser / OpenSees tests skip"

# the console's plotting library from the npm registry (uPlot, MIT), shipped in the package
# with its licence: `make console-js` refreshes it (UPLOT_VERSION=x.y.z for another version)
UPLOT_VERSION ?= 1.6.32
VENDOR := rths/console/static/vendor
console-js:
	@t=$$(mktemp -d) && cd $$t && npm pack --silent uplot@$(UPLOT_VERSION) >/dev/null && \
		tar xzf uplot-$(UPLOT_VERSION).tgz && cd $(CURDIR) && \
		cp $$t/package/dist/uPlot.iife.min.js $$t/package/dist/uPlot.min.css $(VENDOR)/ && \
		cp $$t/package/LICENSE $(VENDOR)/uPlot.LICENSE && \
		echo "uPlot $(UPLOT_VERSION) (npm: uplot), MIT; refreshed by \`make console-js\`" \
			> $(VENDOR)/README && rm -rf $$t && echo "uPlot $(UPLOT_VERSION) -> $(VENDOR)"

# the project's own packages compiled to bytecode first: the tests start some hundreds of node
# processes, and where PYTHONDONTWRITEBYTECODE is set (as on CI's machine) each of them would
# compile every module of ours again from source (about 0.15 s of each process's start)
PKGS := rths rths_core rths_master rths_slave rths_slave_actuator rths_slave_table protocol \
	plant_emulators recordings
# Two phases: the tests that do not depend on real time on two workers (pytest-xdist, a
# module's tests on one worker), then the `serial` ones (tests/conftest.py SERIAL: realtime
# runs, watchdogs, latency bounds, the browser, the namespaces) alone; both always run, and
# either failing fails `make test`. TEST_WORKERS=0: all in one process.
TEST_WORKERS ?= 2
TEST_ENV = RTHS_RECORDS=$(RECORDS) RTHS_VRTHS=$(VRTHS)
test: venv sysdeps
	$(BIN)/python -m compileall -q -j 0 $(PKGS) >/dev/null
	@$(TEST_ENV) $(BIN)/pytest -q -m "not distant and not serial" -n $(TEST_WORKERS) \
		--dist loadfile; a=$$?; \
	$(TEST_ENV) $(BIN)/pytest -q -m "not distant and serial"; b=$$?; \
	echo "make test: parallel phase exit $$a, serial phase exit $$b"; \
	[ $$a -eq 0 ] && [ $$b -eq 0 ]

# the documentation site (mkdocs Material, the API reference from the docstrings) into
# build/site; --strict: a broken link or an unresolved reference fails (tests/test_docs.py too)
docs: venv
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# py-spy (the profiles of bench/cpu_bench.py) is the bench's own need, not the package's
bench: venv
	@[ -x $(BIN)/py-spy ] || $(BIN)/pip install --quiet py-spy || echo "no py-spy: no profiles"
	$(BIN)/python -m bench.run_bench

# the delay-tolerant coupling's acceptance runs, all of them, with their figures printed:
# 5, 10, 25 and 50 ms links (network namespaces + the delay proxy), the canary, the cut, STOP
# and the loopback run (about 6 min; make test runs all but 10 and 50 ms)
distant: venv sysdeps
	RTHS_RECORDS=$(RECORDS) $(BIN)/pytest -q -s -m "" tests/test_multihost_distant.py \
		tests/test_distant_zenoh.py tests/test_distant_stop.py

# the vRTHS benchmark's table: 5 controllers x 4 cases x 21 plants (12.5 min on 2 cores at rest)

bench-vrths: venv
	RTHS_VRTHS=$(VRTHS) $(BIN)/python -m bench.vrths

# the fault matrix (tests marked `fault`) 5 times at rest and 5 times beside a CPU hog: medians
# and worst cases per row; FAULTS_ARGS=--update-docs rewrites the table in docs/faults.md
faults: venv sysdeps
	RTHS_RECORDS=$(RECORDS) $(BIN)/python -m bench.faults $(FAULTS_ARGS)

lint: venv
	$(BIN)/ruff check .
	$(BIN)/pytest -q tests/test_layers.py

clean:
	rm -rf runs .pytest_cache
