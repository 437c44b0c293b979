# `make run`: set up .venv and run the paper reproduction. `make test`: set up and run the checks.
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
OUT    ?= runs/reproduce
# pytest workers (pytest-xdist): one per core; `make test TEST_WORKERS=0` runs in one process
TEST_WORKERS ?= auto

.PHONY: run test lint bench render-deps clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e ".[dev,bench,mujoco,sweep]"
	touch $(STAMP)

# a second `make run` replaces the first's study in $(OUT) (never a folder that holds no study)
run: $(STAMP)
	$(VENV)/bin/ihrl reproduce --out $(OUT) --overwrite

test: $(STAMP) lint
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist worksteal

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench: $(STAMP)
	$(VENV)/bin/ihrl bench grid --out runs/bench
	$(VENV)/bin/ihrl bench point-maze --out runs/bench

# Headless MuJoCo rendering (the hand's frame strips) needs EGL; training works without it.
EGL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri
render-deps:
	@dpkg -s $(EGL_PACKAGES) >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then apt-get install -y -q $(EGL_PACKAGES); \
	  else echo "run: sudo apt-get install -y $(EGL_PACKAGES)"; fi; }

clean:
	rm -rf $(VENV) runs
