# The two set-up commands are `make demo` and `make test`; each builds .venv from pyproject.toml
# when it is missing (or when pyproject.toml changed).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
DOCS_STAMP := $(VENV)/.installed-docs
PHYSICS_STAMP := $(VENV)/.installed-physics
CONFIG ?= configs/paper.yaml

.PHONY: demo test test-slow test-all docs docs-check zoo lint bench study robustness physics clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/slipbench synth $(CONFIG)
	$(VENV)/bin/slipbench compare $(CONFIG)

# Two tiers (docs/guide/reliability.md says what each guarantees): `make test` is the first
# (every module and command at least once, <= 5 min on 2 cores), `make test-slow` the second
# (end-to-end studies, the zoo's corners, Dask clusters, applied advice, fault campaigns,
# other CPUs' BLAS kernels, chromium, the MuJoCo plant); `make test-all` runs both.  Each runs
# on JOBS worker processes (pytest-xdist; the kernel is compiled once before they start) and
# prints its 20 slowest tests.
JOBS   ?= 2
PYTEST := $(PY) -m pytest -q -n $(JOBS) --durations=20

test: $(STAMP)
	$(PYTEST) -m "not slow"

# The second tier needs the physics extra (MuJoCo, for simulation.plant: mujoco); it is
# installed on first use only, so `make demo` and `make test` stay light (their MuJoCo tests
# skip without it).
$(PHYSICS_STAMP): $(STAMP) pyproject.toml constraints.txt
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev,physics]'
	touch $(PHYSICS_STAMP)

test-slow: $(PHYSICS_STAMP)
	$(PYTEST) -m slow

test-all: test test-slow

# The docs site (docs/_build/html), warnings as errors and nitpicky; the docs extra (and the
# physics extra, for the gallery's physics example) is installed on first use only, so
# `make demo` stays light.  ~30 s, plus the gallery's examples.
$(DOCS_STAMP): $(STAMP) pyproject.toml constraints.txt
	$(PY) -m pip install --quiet -c constraints.txt -e '.[dev,docs,physics]'
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	$(PY) -m sphinx -W --keep-going -n -b html docs docs/_build/html

# The built site: internal links and anchors resolve, nothing loads from the network, every
# public name has a page (and chromium renders the index where it is installed).
docs-check: $(DOCS_STAMP)
	$(PY) -m pytest -q tests/docs

# The whole robot zoo of `init` (100 robots; `make test` runs its 8 corners): ~10-16 min.
zoo: $(STAMP)
	SLIPBENCH_ZOO=1 $(PY) -m pytest -q tests/design/test_zoo.py

bench: $(STAMP)
	$(VENV)/bin/slipbench bench $(CONFIG) --json bench.json

# The tuning study of the README (56 designs x 20 runs x 5 controllers, ~80 s measured on 2
# cores): out/study/sweep/tuning_frontier.png and verdict.md.
study: $(STAMP)
	$(VENV)/bin/slipbench sweep configs/study.yaml --grid-file configs/study_grid.yaml \
		--compare --runs 20 --out out/study/sweep --force

# The slip-estimation study of the README (slipbench/studies/robustness.py):
# out/robustness/robustness.md, .json and mu_vs_delta.png (4 cases, robust syntheses and
# 100-run closed loops: minutes).
robustness: $(STAMP)
	$(VENV)/bin/slipbench robustness --runs 100 --out out/robustness

# The physics study of docs/guide/physics-verdict.md (issue 32): the paper design and the
# range [0, 0.25] x the kinematic, traction and MuJoCo plants x 7 terrains x 8 controllers,
# 10 runs a cell: out/physics/physics.md, .csv and .json (~45 min on the loaded 2-core machine,
# MuJoCo's cells nearly all of it; `slipbench physics` alone runs 1 run a cell).
physics: $(PHYSICS_STAMP)
	$(VENV)/bin/slipbench physics configs/paper.yaml --terrains all --runs 10 --out out/physics

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf out .pytest_cache .ruff_cache .hypothesis
	rm -rf docs/_build docs/auto_examples docs/api/generated docs/sg_execution_times.rst
