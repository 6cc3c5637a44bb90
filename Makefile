# Two commands set everything up on a fresh machine: `make train` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: venv train test lint browser docs bench clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# torch first, from the pin: the CPU wheel on this machine (an open range pulls a CUDA build)
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

train: $(STAMP)
	$(PY) train.py $(ARGS)

test: $(STAMP) browser
	$(PY) -m pytest -q -n 2 $(ARGS)

# ruff (configured in pyproject.toml): lint, and the code formatted as `ruff format` writes it
lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .

# tests/test_report.py drives Debian's Chromium headless (through Playwright): installed here where it is missing
browser:
	@command -v chromium >/dev/null || (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null)

# the documentation site: API and configuration reference generated, every link checked
docs: $(STAMP)
	$(PY) -m mkdocs build --strict --site-dir site

bench: $(STAMP)
	$(PY) benchmarks/env_throughput.py
	$(PY) benchmarks/train_throughput.py
	$(PY) benchmarks/update_speed.py

clean:
	rm -rf $(VENV) outputs multirun site
