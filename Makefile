# The two commands of the README: `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEVSTAMP := $(VENV)/.installed-dev

.PHONY: demo test lint bench bench-quick clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e .
	touch $@

$(DEVSTAMP): $(STAMP) pyproject.toml
	$(BIN)/pip install -q -e '.[dev]'
	touch $@

demo: $(STAMP)
	$(BIN)/handtrack demo --out out/demo

# The report's browser test drives the system's Chromium: installed here when it is missing
# and this runs as root with apt (CI's fresh machine); if that cannot be, the test skips
# with its reason and the build goes on.
test: $(DEVSTAMP)
	@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get \
	  >/dev/null 2>&1 && { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get \
	  install -y -qq --no-install-recommends chromium; } >/dev/null 2>&1; } \
	  || echo "chromium is not installed: the report's browser test will skip"
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/pytest -q

# The benchmark suite on one thread (docs/benchmarks.md): about a minute, and the full run.
bench-quick: $(DEVSTAMP)
	OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 $(BIN)/handtrack bench --quick --out out/bench-quick

bench: $(DEVSTAMP)
	OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 $(BIN)/handtrack bench --out out/bench

clean:
	rm -rf $(VENV) out
