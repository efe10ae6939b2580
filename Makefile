# Set-up is implicit: every target creates .venv when it is missing and installs the package,
# its dependencies at the exact versions of requirements.lock (`make lock` regenerates that file).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
LOCK := requirements.lock
EXTRAS := dev,dask,fast,xarray
LOCK_VENV := .lock-venv

.PHONY: run paper test bench lint lock clean warm

# The package itself builds with the locked setuptools (no build isolation), so the install reads
# nothing beyond the lock file.
$(STAMP): pyproject.toml $(LOCK)
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r $(LOCK)
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(MAKE) --no-print-directory warm
	@touch $(STAMP)

## warm: compile the package's bytecode and the engine's kernels into numba's disk cache, so
## that the first run does not pay for compiling them (make does it at install)
# Short runs of the base case: one scenario (what `bluerov run` integrates), two and 64 (small
# and large batches of sweeps and tuning, whose arrays have other layouts, for which numba
# compiles apart); their figures also build matplotlib's font cache. Into a temporary folder.
warm:
	$(BIN)/python -m compileall -q bluerov_cli
	@tmp=$$(mktemp -d) && status=0 && \
	for samples in 1 2 64; do \
		$(BIN)/bluerov run configs/cases/1-30-0.1-fx-lv1.toml --duration 12 \
			--samples $$samples --out $$tmp/$$samples --quiet || status=$$?; \
	done; rm -rf $$tmp; exit $$status

## run: the paper's case study (Table 3 x {the paper's gains, ours} x {balanced, rapid}) into
## results/paper-study/
run: $(STAMP)
	$(BIN)/bluerov sweep configs/sweeps/paper.toml --out results/paper-study --force

## paper: the reproduction report results/paper/REPORT.md (case study, sensitivity study, transfer
## to the BlueROV2 Heavy with DP capability polars, report)
# One sweep runs the paper's Tables 4-5 gains and ours (configs/sweeps/paper.toml: objectives
# paper-balanced, paper-rapid, balanced, rapid), so Figures 8 and 14-21 show both.
# The sweep exits with 1 when a scenario diverges; its results are written all the same and the
# report names the scenario, so that exit code does not stop the report.
# The sensitivity study runs on every plant reading (operating point, still water, the snapshot at
# 450 s); the report compares each with the paper and heads Figures 9-13 and Table 6 with the one
# that agrees best.
# The transfer section: the base case on the paper's model and on the BlueROV2 Heavy at 1 and
# 0.5 m/s (configs/sweeps/transfer.toml, 256 scenarios of 600 s; on the Heavy the gains are
# re-tuned to the base case's bandwidth and phase margin), and the DP capability polar of each
# vehicle with the gains of a current it holds (the paper's base case; the Heavy's gains re-tuned
# at 0.5 m/s, as at 1 m/s it cannot hold station): every 10 deg (the base case's 20 deg off the
# heading and abeam on the grid), 8 speeds, 2 samples (576 scenarios each) of the base case's
# 600 s, the record the sweeps judge station keeping on (its last 100 s).
TRANSFER_CAPABILITY := paper-1-30-0.1-fx-lv1 heavy-0.5-30-0.1-tn-lv1
TRANSFER_POLAR := --direction-step 10 --speeds 8 --samples 2 --duration 600
paper: $(STAMP)
	$(BIN)/bluerov sweep configs/sweeps/paper.toml --out results/paper-study --force \
		|| test $$? -eq 1
	$(BIN)/bluerov sensitivity configs/cases/1-30-0.1-fx-lv1.toml --axis all --time-domain \
		--linearisation all --out results/paper-sensitivity --force
	$(BIN)/bluerov sweep configs/sweeps/transfer.toml --out results/paper-transfer --force \
		|| test $$? -eq 1
	for case in $(TRANSFER_CAPABILITY); do \
		$(BIN)/bluerov capability configs/cases/transfer/$$case.toml $(TRANSFER_POLAR) \
			--out results/paper-capability-$$case --force --quiet || exit $$?; \
	done
	$(BIN)/bluerov report results/paper-study results/paper-sensitivity results/paper-transfer \
		$(TRANSFER_CAPABILITY:%=results/paper-capability-%) --out results/paper --force

## test: the whole test suite
test: $(STAMP)
	$(BIN)/python -m pytest -q

## bench: benchmarks (figures printed and written to results/bench/)
bench: $(STAMP)
	$(BIN)/python tests/benchmarks/run_benchmarks.py

## lint: ruff
lint: $(STAMP)
	$(BIN)/ruff check bluerov_cli tests

## lock: resolve pyproject.toml's dependencies (extras dev, dask, fast, xarray) and build requirements
## afresh in a new environment, and write their exact versions to requirements.lock
lock:
	rm -rf $(LOCK_VENV)
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(LOCK_VENV)/bin/python -c 'import tomllib; print(*tomllib.load(open("pyproject.toml", \
		"rb"))["build-system"]["requires"], sep="\n")' > $(LOCK_VENV)/build-requirements.txt
	$(LOCK_VENV)/bin/python -m pip install --quiet -r $(LOCK_VENV)/build-requirements.txt \
		'.[$(EXTRAS)]'
	printf '%s\n' "# Exact versions that make installs, for $$($(LOCK_VENV)/bin/python -V): written" \
		"# by 'make lock' from pyproject.toml (dependencies, extras $(EXTRAS), build requirements)." \
		> $(LOCK).tmp
	$(LOCK_VENV)/bin/python -m pip freeze --all --exclude pip --exclude bluerov-cli >> $(LOCK).tmp
	mv $(LOCK).tmp $(LOCK)
	rm -rf $(LOCK_VENV)

## clean: remove the virtual environment, caches and run outputs
clean:
	rm -rf $(VENV) $(LOCK_VENV) build dist *.egg-info .pytest_cache .ruff_cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
	find results -mindepth 1 -maxdepth 1 ! -name README.md ! -name .gitignore ! -name paper \
		-exec rm -rf {} +
