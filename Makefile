# The README's two commands: `make demo` and `make test`. Both set up .venv from nothing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean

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

# two workers, a test file each at a time (its fixtures are built once); `pytest -n 0` runs serially
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

lint: $(STAMP)
	$(BIN)/ruff check coadapt_lab tests bench

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	for b in bench/*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) demo-lab
