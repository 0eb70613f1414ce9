# catgrasp-jax: the two set-up commands of the README are `make demo` and
# `make test`.  Each creates or updates the virtual environment first.
VENV ?= .venv
PYTHON ?= python3
STAMP := $(VENV)/.catgrasp-installed

.PHONY: demo test lint bench bench-quick notebooks env clean

demo: $(STAMP)
	$(VENV)/bin/catgrasp demo --out out/demo

test: $(STAMP)
	$(VENV)/bin/python -m pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: $(STAMP)
	$(VENV)/bin/python benchmarks/bench_optimizers.py
	$(VENV)/bin/python benchmarks/bench_planning.py
	$(VENV)/bin/python benchmarks/bench_validation.py --batches 32 --parity 32 --mujoco-batch 32
	$(VENV)/bin/python benchmarks/bench_registration.py

notebooks: $(STAMP)
	$(VENV)/bin/python notebooks/build_notebooks.py --execute

env: $(STAMP)

$(STAMP): pyproject.toml scripts/setup_env.sh
	PYTHON=$(PYTHON) bash scripts/setup_env.sh $(VENV)
	@touch $(STAMP)

clean:
	rm -rf $(VENV) out .pytest_cache .hypothesis
