# Set-up is implicit: every target creates .venv when it is missing and installs the package.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: run paper test bench lint clean

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,dask,fast]'
	@touch $(STAMP)

## run: the paper's case study (Table 3 x {balanced, rapid}) into results/paper-study/
run: $(STAMP)
	$(BIN)/bluerov sweep configs/sweeps/paper.toml --out results/paper-study --force

## paper: the reproduction report results/paper/REPORT.md (case study, sensitivity study, report)
# The sweep exits with 1 when a scenario diverges; its results are written all the same and the
# report names the scenario, so that exit code does not stop the report.
paper: $(STAMP)
	$(BIN)/bluerov sweep configs/sweeps/paper.toml --out results/paper-study --force \
		|| test $$? -eq 1
	$(BIN)/bluerov sensitivity configs/cases/1-30-0.1-fx-lv1.toml --axis all --time-domain \
		--out results/paper-sensitivity --force
	$(BIN)/bluerov report results/paper-study results/paper-sensitivity --out results/paper \
		--force

## test: the whole test suite
test: $(STAMP)
	$(BIN)/python -m pytest -q

## bench: benchmarks (figures printed and written to results/bench/)
bench: $(STAMP)
	$(BIN)/python tests/benchmarks/run_benchmarks.py

## lint: ruff
lint: $(STAMP)
	$(BIN)/ruff check bluerov_cli tests

## clean: remove the virtual environment, caches and run outputs
clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache .ruff_cache
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
	find results -mindepth 1 -maxdepth 1 ! -name README.md ! -name .gitignore ! -name paper \
		-exec rm -rf {} +
