# `make run` trains CCE REINFORCE on the Husky with the script's defaults (arrival reward),
# evaluates the policy on held-out test trials and draws its test paths;
# `make test` lints, builds the documentation (mkdocs build --strict, offline) and runs the
# tests; `make docs` serves the documentation at http://127.0.0.1:8000.
# Both create or refresh .venv first. torch==2.13.0 (CPU) is installed before the project
# because a bare `torch` requirement with no torch installed pulls a multi-GB CUDA build.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.cce-installed

.PHONY: run test docs lint bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check torch==2.13.0
	$(PY) -m pip install --quiet --disable-pip-version-check -e ".[all,docs,dev]"
	touch $(STAMP)

# One folder per `make run` (runs/<RUN_NAME>/), named once per invocation.
RUN_STAMP := husky-cce-$(shell date +%Y%m%d-%H%M%S)
RUN_NAME ?= $(RUN_STAMP)
RUN_DIR := runs/$(RUN_NAME)

run: $(STAMP)
	$(PY) -m algos.reinforce --save-model --run-name $(RUN_NAME)
	$(PY) examples/evaluate.py --run-dir $(RUN_DIR) --no-progress --figure $(RUN_DIR)/test_paths.png
	@echo
	@echo "The run: $(RUN_DIR)/ (summary.json, policy.pt, eval.json, test_paths.png, TensorBoard)"
	@echo "Next:"
	@echo "  $(VENV)/bin/tensorboard --logdir runs        # the learning curves"
	@echo "  $(PY) examples/evaluate.py --run-dir $(RUN_DIR) --env-id cce/HuskyUnevenArrival-v0"
	@echo "                                   # the same policy on held-out uneven terrain"
	@echo "  open $(RUN_DIR)/test_paths.png   # its paths on 3 of the held-out test trials"

# Material for MkDocs prints an end-of-life notice at every build; it is not about this site.
MKDOCS := NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs

# The tests run on TEST_WORKERS processes (pytest-xdist; CI's machines have 2 cores).
TEST_WORKERS ?= 2

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(MKDOCS) build --strict --quiet
	$(PY) -m pytest -n $(TEST_WORKERS)

docs: $(STAMP)
	$(MKDOCS) serve

bench: $(STAMP)
	$(PY) benchmarks/wrapper_overhead.py
	$(PY) benchmarks/env_speed.py
	$(PY) benchmarks/train_sps.py

clean:
	rm -rf $(VENV) runs site .pytest_cache .ruff_cache .hypothesis
