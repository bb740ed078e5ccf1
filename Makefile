# Set-up and entry points.  `make test` and `make run` create the environment on first use.
#   make test    the test suite (serial and 2-rank MPI tests)
#   make run     the main job: options/n8.opts (1D, N = 8 ensemble) -> out/n8.h5
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.tsblister-installed
RUN_OPTS ?= options/n8.opts

# PETSc from its PyPI sdist: MPI from the mpich wheel (mpicc on PATH), BLAS/LAPACK from
# Debian's OpenBLAS, no Fortran.  pip caches the built wheels, so a second set-up is fast.
export PETSC_CONFIGURE_OPTIONS := --with-fc=0 --with-blaslapack-lib=-lopenblas --with-x=0 COPTFLAGS=-O2 CXXOPTFLAGS=-O2

.PHONY: env test run resume clean
env: $(STAMP)

$(STAMP): pyproject.toml Makefile
	@if ! dpkg -s libopenblas-dev >/dev/null 2>&1; then \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libopenblas-dev; fi
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip==26.3 setuptools wheel
	$(BIN)/pip install -q mpich==5.0.2 patchelf==0.19.3.0 numpy==2.4.6
	PATH=$(CURDIR)/$(BIN):$$PATH $(BIN)/pip install -q petsc==3.26.1
	PATH=$(CURDIR)/$(BIN):$$PATH PETSC_DIR=$$($(BIN)/python -c 'import petsc; print(petsc.get_petsc_dir())') \
	  $(BIN)/pip install -q petsc4py==3.26.1
	PATH=$(CURDIR)/$(BIN):$$PATH $(BIN)/pip install -q -e '.[test]'
	touch $@

test: $(STAMP)
	PATH=$(CURDIR)/$(BIN):$$PATH $(BIN)/python -m pytest -q tests

# The main job checkpoints to out/n8.ckpt; `make resume` continues it after Ctrl-C (status 3),
# a kill or a crash of the machine.
RUN = PATH=$(CURDIR)/$(BIN):$$PATH $(BIN)/mpiexec -n 2 $(BIN)/python -m tsblister \
	  -options_file $(RUN_OPTS) -blister_output out/n8.h5 -blister_checkpoint out/n8.ckpt

run: $(STAMP)
	mkdir -p out
	$(RUN)

resume: $(STAMP)
	$(RUN) -blister_restart out/n8.ckpt

clean:
	rm -rf $(VENV)
