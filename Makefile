# The README's two commands: `make demo` and `make test`. Both set up .venv from nothing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
BENCH_STAMP := $(VENV)/.installed-bench

.PHONY: demo test lint bench bench-smoke bench-learning clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# The CPU wheel of torch first, so the project's torch range installs nothing more.
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[dev,hebi]'
	# hebi-py declares numpy<2 but runs on the numpy 2 rerun-sdk needs (docs/hebi-daisy.md)
	$(BIN)/python -m pip install --quiet --no-deps hebi-py==2.16.1
	touch $(STAMP)

demo: $(STAMP)
	bash scripts/demo.sh

# two workers, a test file each at a time (its fixtures are built once), the 15 slowest listed;
# `pytest -n 0` runs serially
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile --durations=15

lint: $(STAMP)
	$(BIN)/ruff check coadapt_lab tests bench

# the speed benchmarks at their full budgets (bench/learning.py is the learning ones' helper)
bench: $(BENCH_STAMP)
	for b in bench/*.py; do case $$b in bench/learn*) ;; *) $(BIN)/python $$b || exit 1;; esac; done

# every benchmark once at its smallest options: a broken benchmark fails (CI runs it)
bench-smoke: $(BENCH_STAMP)
	bash bench/smoke.sh

# how well it learns, with verdicts (exit 3 below target): hours, not part of make test or CI
bench-learning: $(BENCH_STAMP)
	rc=0; for b in learn_pendulum learn_halfcheetah learn_to_walk; do $(BIN)/python bench/$$b.py || rc=1; done; exit $$rc

$(BENCH_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	touch $(BENCH_STAMP)

clean:
	rm -rf $(VENV) demo-lab
