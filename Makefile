# Two commands do all of the setup on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test setup system samples bench clean rhino-wheel

setup: $(STAMP)

system:
	@bash scripts/setup_system.sh

$(STAMP): pyproject.toml constraints.txt scripts/setup_system.sh core/bimadapt/viewer/package-lock.json
	@bash scripts/setup_system.sh
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[samples,test]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/bimadapt demo --out out/demo

# the suite on TEST_WORKERS processes (pytest-xdist); each module's tests run on one worker (its
# module-scoped runs are made once); TEST_WORKERS=0 runs it serially
TEST_WORKERS ?= 2

test: $(STAMP)
	@bash scripts/setup_blender.sh
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadscope tests

samples: $(STAMP)
	$(BIN)/python scripts/make_samples.py

bench: $(STAMP)
	$(BIN)/bimadapt bench

rhino-wheel: $(STAMP)
	$(BIN)/python scripts/build_rhino_wheel.py

clean:
	rm -rf $(VENV) out
