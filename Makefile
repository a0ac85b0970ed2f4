# taichitrack: `make demo` and `make test` work on a machine with only Python 3 and pip.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
SAMPLE := sample_data/tai-chi.h5
DEMO := out/demo

.PHONY: install demo test test-browser lint bench sample clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

# Track the shipped Tai-Chi sample (a copy of it: the sample itself is never modified).
demo: $(STAMP)
	rm -rf $(DEMO) && mkdir -p $(DEMO)
	cp $(SAMPLE) $(DEMO)/session.h5
	$(BIN)/taichitrack info $(DEMO)/session.h5
	$(BIN)/taichitrack track $(DEMO)/session.h5
	$(BIN)/taichitrack export $(DEMO)/session.h5 --csv $(DEMO)/tai-chi.csv --bvh $(DEMO)/tai-chi.bvh
	$(BIN)/taichitrack evaluate $(DEMO)/session.h5
	$(BIN)/taichitrack render $(DEMO)/session.h5 -o $(DEMO)/overlay.mp4
	$(BIN)/taichitrack report $(DEMO)/session.h5 -o $(DEMO)/report.html
	@echo "demo outputs in $(DEMO)/ (session.h5, tai-chi.csv, tai-chi.bvh, overlay.mp4, report.html)"

test: $(STAMP) lint
	$(BIN)/python -m pytest

# The report's headless-browser test; installs Debian's Chromium first (needs apt and root).
test-browser: $(STAMP)
	command -v chromium >/dev/null || apt-get install -y -q chromium
	$(BIN)/python -m pytest tests/test_visualise.py -k browser

lint: $(STAMP)
	$(BIN)/ruff check taichitrack tests benchmarks

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

# Rebuild the shipped sample (deterministic for a given seed).
sample: $(STAMP)
	rm -f $(SAMPLE).new
	$(BIN)/taichitrack simulate --motion tai-chi --seed 7 -o $(SAMPLE).new
	mv $(SAMPLE).new $(SAMPLE)

clean:
	rm -rf out .pytest_cache .ruff_cache
