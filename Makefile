# ashfall: the two-command quick start is `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: install demo test lint bench validate clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e ".[test]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/ashfall run sedov --out demo/sedov --overwrite
	$(VENV)/bin/ashfall plot demo/sedov --out demo/sedov

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/ruff format --check src tests benchmarks
	$(VENV)/bin/codespell src tests benchmarks docs README.md

# two pytest workers (one numba thread each): numba compiles each worker's kernels in parallel
TEST_WORKERS ?= 2

test: $(STAMP) lint
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

bench: $(STAMP)
	$(PY) benchmarks/run.py --out bench_results/bench.json

validate: $(STAMP)
	$(PY) -m ashfall.validation --out docs/validation --jobs 2

clean:
	rm -rf $(VENV) demo bench_results
