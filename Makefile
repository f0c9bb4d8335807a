# mavkin: `make run` starts the service on the built-in simulator,
# `make test` runs lint and the whole test suite. Both create .venv first.
# `make bench` measures speed and writes docs/speed.md; `make docs` builds docs/ as a site.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
ARGS   ?=

.PHONY: run test lint format bench docs clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# setup.py and the C source too: an edit of the extension rebuilds it
BUILD := pyproject.toml setup.py kinematics/propagators.py \
	kinematics/accelbias_kf.py kinematics/navigation.py kinematics/scalar.py kinematics/eskf.py \
	service/mavlink/_framing.c \
	service/vehicle/_rows.c

$(VENV)/.installed: $(BUILD) | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(VENV)/.installed-dev: $(BUILD) | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@ $(VENV)/.installed

run: $(VENV)/.installed
	$(BIN)/mavkin run $(ARGS)

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# the tests with no clock in them two at a time, then those against real time (live
# services, links, browsers) one at a time; both always run, and either failing fails
test: lint
	$(BIN)/python -m pytest -n 2 --dist worksteal -m "not serial" $(PYTEST_ARGS); a=$$?; \
	$(BIN)/python -m pytest -m serial $(PYTEST_ARGS); b=$$?; \
	exit $$((a | b))

format: $(VENV)/.installed-dev
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

$(VENV)/.installed-bench: $(BUILD) | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	touch $@

bench: $(VENV)/.installed-bench
	$(BIN)/python bench/suite.py

# docs/ as a static site in site/ (strict: a broken link fails)
docs: $(VENV)/.installed-dev
	$(BIN)/mkdocs build --strict

clean:
	rm -rf site $(VENV) .pytest_cache .ruff_cache .hypothesis build kinematics/*.so service/mavlink/*.so \
		service/vehicle/*.so
