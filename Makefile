# Set-up and the two commands of the README. Everything the project needs is
# installed from here: the Python packages into .venv, the Rust crates by cargo.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.f8stall-installed

.PHONY: all install run test test-fast test-rust test-python lint bench report report-quick

all: run

$(STAMP): pyproject.toml Cargo.toml $(wildcard crates/*/Cargo.toml)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[baselines,dev]'
	touch $(STAMP)

install: $(STAMP)
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .

# The main job on defaults: train the adaptive critic, then fly it through the
# stall-recovery protocol beside the linear, 2nd and 3rd-order laws.
run: install
	cargo run --release -p ac-train -- train --out runs/ac/policy.json
	cargo run --release -p ac-train -- eval --policy runs/ac/policy.json

# The last line checks the stubs python/f8stall/_native.pyi against the built module.
lint: install
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings
	$(VENV)/bin/ruff check python tests scripts
	$(VENV)/bin/ruff format --check python tests scripts
	$(PY) -m mypy.stubtest f8stall._native

test-rust:
	cargo test --workspace --release

test-python: install
	$(PY) -m pytest -q

# Everything but the tests marked slow (see [tool.pytest.ini_options] markers): no
# training, Ray, optimal control or cargo run beyond building the extension.
test-fast: install
	$(PY) -m pytest -q -m "not slow"

test: lint test-rust test-python

bench:
	cargo bench -p f8-plant

# The parsers of user files (policy, training config, env spec) fed random and mutated
# inputs: FUZZ_CASES per parser (tests/fuzz.rs in ac-train; stable Rust, no cargo-fuzz).
FUZZ_CASES ?= 20000
.PHONY: fuzz
fuzz:
	AC_TRAIN_FUZZ_CASES=$(FUZZ_CASES) cargo test -p ac-train --release --test fuzz -- --nocapture
