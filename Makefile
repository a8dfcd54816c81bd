# Two commands on a fresh machine: `make demo` (the main job) and `make test`. Both create .venv first.
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast lint benchmark system-deps clean-venv

# A new venv takes about 9 GB (PyPI's torch for lerobot's range is a CUDA build): say so before pip runs out.
NEED_GB := 10

$(STAMP): pyproject.toml
	@test -x $(PY) || { free=$$(df -Pk . | awk 'NR==2 {print int($$4 / 1048576)}'); test $$free -ge $(NEED_GB) || \
	  { echo "make: installing .venv needs about $(NEED_GB) GB free here, $$free GB is: free some disk space and rerun" >&2; exit 1; }; }
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# Native libraries: EGL for headless MuJoCo rendering, FFmpeg's for video decoding (--video datasets).
system-deps:
	@bash scripts/system_deps.sh

demo: $(STAMP)
	$(PY) pipelines/make_demos.py --defaults

# Test files are spread over TEST_WORKERS processes (each test runs on one torch thread).
TEST_WORKERS ?= 2

test: $(STAMP) system-deps
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

# Before a commit (under 3 minutes on 2 cores): every test but those marked slow, which start a process or train for
# more than a few seconds. `make test`, the whole suite, is what CI runs.
test-fast: $(STAMP) system-deps
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile -m "not slow"

lint: $(STAMP)
	$(PY) -m ruff check .

benchmark: $(STAMP)
	$(PY) benchmarks/make_demos.py

clean-venv:
	rm -rf $(VENV)
