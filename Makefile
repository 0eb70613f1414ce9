# catgrasp-jax: the two set-up commands of the README are `make demo` and
# `make test`.  Each creates or updates the virtual environment first.
# `make test-fast` is the developer's loop: every test not marked slow (no MJX or Warp compiles,
# no training, no notebooks), a few minutes on a 2-core CPU.
VENV ?= .venv
PYTHON ?= python3
STAMP := $(VENV)/.catgrasp-installed

.PHONY: demo test test-fast lint bench headline notebooks env clean

demo: $(STAMP)
	$(VENV)/bin/catgrasp demo --out out/demo

# the whole suite over TEST_WORKERS processes (pytest-xdist), each test file kept on one worker so that
# its module fixtures compile once; the compiled programs are shared through JAX's cache on disk
TEST_WORKERS ?= 2

test: $(STAMP)
	$(VENV)/bin/python -m pytest -n $(TEST_WORKERS) --dist loadfile

test-fast: $(STAMP)
	$(VENV)/bin/python -m pytest -m "not slow" -n $(TEST_WORKERS) --dist loadfile

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: $(STAMP)
	$(VENV)/bin/python benchmarks/bench_optimizers.py
	$(VENV)/bin/python benchmarks/bench_planning.py
	$(VENV)/bin/python benchmarks/bench_validation.py --batches 32 --parity 32 --mujoco-batch 32
	$(VENV)/bin/python benchmarks/bench_registration.py

# the README's table of headline figures, from benchmarks/results/*.json
headline: $(STAMP)
	$(VENV)/bin/python benchmarks/headline.py --write README.md

# executed notebooks into notebooks/out/ (ignored); `--out notebooks` replaces the committed copies
notebooks: $(STAMP)
	$(VENV)/bin/python notebooks/build_notebooks.py --execute

env: $(STAMP)

$(STAMP): pyproject.toml scripts/setup_env.sh
	PYTHON=$(PYTHON) bash scripts/setup_env.sh $(VENV)
	@touch $(STAMP)

clean:
	rm -rf $(VENV) out .pytest_cache .hypothesis
