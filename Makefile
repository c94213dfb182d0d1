# Fibres in a papermachine headbox: make targets (see README.md).
#   make run    - install what is missing, run the paper's headbox case end to end
#   make test   - install what is missing, run the test suite (real OpenFOAM, coarse mesh)
#   make faults - kill -9 / Ctrl-C the coarse case at random moments, check the recovery

PYTHON ?= python3
VENV   := .venv
VPY    := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
CASE   ?= cases/headbox.toml
SMOKE  ?= cases/smoke.toml
RUNS   ?= runs
NP     ?=
# test processes (pytest-xdist; one per core by default, 0: the suite in this process)
TEST_JOBS ?= auto
SWEEP  ?= sweeps/fibre_length.toml
SCHEDULER ?=
WORKERS ?=
SUDO   := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
NPARG  := $(if $(NP),--np $(NP),)
# the requirements of pyproject.toml that `python -m fibre_core.warmup` imports
KERNEL_DEPS = $(shell $(PYTHON) -c 'import shlex, tomllib; d = tomllib.load(open("pyproject.toml", "rb"))["project"]["dependencies"]; print(" ".join(shlex.quote(r) for r in d if r.split(">")[0].split("=")[0] in ("numpy", "numba", "tqdm")))')
export WM_PROJECT_DIR ?= /usr/share/openfoam
export OMP_NUM_THREADS ?= 1

.PHONY: setup openfoam test run mesh flow fibres smoke validate grid-study bench report check lint sensitivity mutations faults sweep

$(STAMP): pyproject.toml
	@echo "==> Python: creating $(VENV) and installing the dependencies of pyproject.toml"
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11), "Python >= 3.11 required"'
	$(PYTHON) -m venv $(VENV)
	@echo "==> Python: the fibre kernels' dependencies first, to compile the kernels beside the rest"
	$(VPY) -m pip install --quiet --disable-pip-version-check $(KERNEL_DEPS)
	@PYTHONPATH="$(CURDIR)" $(VPY) -m fibre_core.warmup --while-pid $$PPID >/dev/null 2>&1 &
	@$(VPY) -m pip freeze --disable-pip-version-check > $(VENV)/kernel-constraints.txt
	@echo "==> Python: the rest, keeping the kernels' numpy and numba (else the compile beside it is lost)"
	$(VPY) -m pip install --quiet --disable-pip-version-check -c $(VENV)/kernel-constraints.txt -e '.[test]' \
	  || $(VPY) -m pip install --quiet --disable-pip-version-check -e '.[test]'
	@touch $(STAMP)

setup: $(STAMP)

openfoam:
	@if command -v simpleFoam >/dev/null 2>&1 && command -v gmshToFoam >/dev/null 2>&1; then \
	  echo "==> OpenFOAM: found $$(command -v simpleFoam)"; \
	else \
	  echo "==> OpenFOAM: installing the Debian package openfoam (apt-get)"; \
	  $(SUDO) apt-get update -qq && $(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq openfoam; \
	fi

test: setup openfoam
	$(VPY) -m pytest -q -n $(TEST_JOBS) --dist loadfile

run: setup openfoam
	$(VPY) -m pipeline --runs $(RUNS) run --case $(CASE) $(NPARG)

mesh: setup
	$(VPY) -m pipeline --runs $(RUNS) mesh --case $(CASE)

flow: setup openfoam
	$(VPY) -m pipeline --runs $(RUNS) flow --case $(CASE) $(NPARG)

fibres: setup openfoam
	$(VPY) -m pipeline --runs $(RUNS) fibres --case $(CASE)

report: setup
	$(VPY) -m pipeline --runs $(RUNS) report --case $(CASE)

smoke: setup openfoam
	$(VPY) -m pipeline --runs $(RUNS) run --case $(SMOKE)

sensitivity: setup openfoam
	$(VPY) -m pipeline --runs $(RUNS) sensitivity --case $(CASE) $(NPARG)

validate: setup
	@echo "==> validate: the fibre model against theory (table below; figures in $(RUNS)/validation/)"
	$(VPY) -m pipeline --runs $(RUNS) validate all

grid-study: setup openfoam
	$(VPY) -m pipeline --runs $(RUNS) grid-study --case $(CASE) $(NPARG)

sweep: setup openfoam
	$(VPY) -m pipeline --runs $(RUNS) sweep $(SWEEP) $(if $(SCHEDULER),--scheduler $(SCHEDULER),) $(if $(WORKERS),--workers $(WORKERS),)

# bench needs the solved paper flow (runs/<case>/flow): the flow stage is run first and
# skips itself when it is up to date. flow_paper_case.py solves a scratch copy again.
BENCH_FLOW = $(RUNS)/$(shell $(VPY) -c 'import sys; from pipeline.config import load_case; print(load_case(sys.argv[1]).name)' $(CASE) 2>/dev/null || echo headbox)/flow

bench: setup openfoam
	@echo "==> bench: needs the flow of $(CASE) in $(BENCH_FLOW) (solved now if missing or stale)"
	$(VPY) -m pipeline --runs $(RUNS) flow --case $(CASE) $(NPARG) --quiet
	$(VPY) benchmarks/compile_time.py
	$(VPY) benchmarks/fibre_step.py
	$(VPY) benchmarks/fibre_3d.py
	$(VPY) benchmarks/chain_lanes.py
	$(VPY) benchmarks/interpolation.py --case-dir $(BENCH_FLOW)/case
	$(VPY) benchmarks/headbox_fibres.py --runs $(RUNS) --case $(CASE)
	$(VPY) benchmarks/time_step.py --runs $(RUNS) --case $(CASE)
	$(VPY) benchmarks/flow_paper_case.py $(NPARG)
	$(VPY) benchmarks/sweep_throughput.py

# break the physics on purpose in scratch copies; every mutation must be caught by the tests
mutations: setup
	$(VPY) tests/mutations.py

faults: setup openfoam
	$(VPY) tests/faults.py

check: setup
	$(VPY) -m pipeline check --case $(CASE)

lint: setup
	$(VPY) -m ruff check .
