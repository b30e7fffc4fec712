# Two entry points for a fresh machine; each sets itself up (virtual env + installs).
#   make test   - the test suite (what CI runs)
#   make demo   - the end-to-end smoke pipeline on the embedded defaults
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# Warp's compiled kernels (the MuJoCo Warp tests) are cached in the checkout, in an ignored folder:
# the first `make test` compiles them (about a minute on 2 cores), later runs load them
export WARP_CACHE_PATH ?= $(CURDIR)/.cache/warp

# the gpu extra (MuJoCo Warp) needs Python >= 3.11; on older Pythons its tests skip with the reason
$(STAMP): setup.py requirements-cpu.txt
	python3 -m venv $(VENV)
	$(PY) -m pip install -q -r requirements-cpu.txt
	$(PY) -m pip install -q -e ".[test,video,gpu]"
	touch $(STAMP)

.PHONY: install test demo bench
install: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q tests

demo: $(STAMP)
	$(PY) demo.py

bench: $(STAMP)
	$(PY) bench/env_throughput.py --robot g1 --num-envs 512 --threads 2
