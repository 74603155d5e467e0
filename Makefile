# `make run` trains CCE REINFORCE on the Husky with the script's defaults (arrival reward);
# `make test` lints and runs the tests.
# Both create or refresh .venv first. torch==2.13.0 is installed before the project because
# it is the CPU build available on this machine's disk: a bare `torch` requirement with no
# torch installed pulls a multi-GB CUDA build.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.cce-installed

.PHONY: run test lint bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check torch==2.13.0
	$(PY) -m pip install --quiet --disable-pip-version-check -e ".[all,dev]"
	touch $(STAMP)

run: $(STAMP)
	$(PY) algos/reinforce.py

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest

bench: $(STAMP)
	$(PY) benchmarks/wrapper_overhead.py
	$(PY) benchmarks/env_speed.py
	$(PY) benchmarks/train_sps.py

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache .hypothesis
