# torsionkit: `make demo` and `make test` do all the set-up on a fresh machine.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# Deterministic, single-threaded numerics in tests and benchmarks.
export OPENBLAS_NUM_THREADS := 1
export OMP_NUM_THREADS := 1
export MKL_NUM_THREADS := 1
export PYTHONHASHSEED := 0

.PHONY: demo test lint docs bench clean venv system-deps

venv: $(STAMP)

$(STAMP): pyproject.toml
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "make: $(PYTHON) not found (set PYTHON=...)" >&2; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	$(BIN)/python -m torsionkit.nonlinear.warmup  # compile every kernel once (numba cache)
	@touch $(STAMP)

demo: $(STAMP) system-deps
	$(BIN)/torsionkit examples
	$(BIN)/torsionkit check compact-fwd
	$(BIN)/torsionkit check compact-fwd-modified
	$(BIN)/torsionkit info compact-fwd
	$(BIN)/torsionkit campbell compact-fwd --gears 3,neutral
	$(BIN)/torsionkit engine compact-fwd --rpm 2000 --load 0.5
	$(BIN)/torsionkit simulate compact-fwd --maneuver coast-idle-3 -o out/coast-idle-original --no-progress
	$(BIN)/torsionkit simulate compact-fwd-modified --maneuver coast-idle-3 -o out/coast-idle-modified --no-progress
	$(BIN)/torsionkit simulate compact-fwd --maneuver shift-2-3 -o out/shift-2-3 --no-progress
	$(BIN)/torsionkit hb compact-fwd --op drive-3 --rpm 1000:4000 --harmonics 32 --points 100 -o out/hb-drive-3.csv
	$(BIN)/torsionkit validate compact-fwd --test compact-fwd-runup-3 -o out/validation-runup-3
	$(BIN)/torsionkit identify-isolator compact-fwd-torsion-curve -o out/identified-isolator.toml
	$(BIN)/torsionkit screen compact-fwd-study -o out/screen

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks tools
	$(BIN)/ruff format --check src tests benchmarks tools

# The docs site (mkdocs, API reference by mkdocstrings, the gallery drawn on the bundled
# vehicles) in build/site; any warning is an error.
docs: $(STAMP)
	$(BIN)/python tools/gallery.py docs/gallery
	$(BIN)/mkdocs build --strict --quiet

# The report tests open the HTML in Debian's chromium and render the PDF with pdftoppm; WeasyPrint
# needs pango. Installed here when missing (as root, or with passwordless sudo).
system-deps:
	@if ! command -v chromium >/dev/null 2>&1 || ! command -v pdftoppm >/dev/null 2>&1 \
	    || ! ldconfig -p 2>/dev/null | grep -q libpangoft2; then \
	  echo "installing Debian's chromium, poppler-utils and pango (report tests)"; \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; else SUDO="sudo -n"; fi; \
	  ( $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq \
	      chromium poppler-utils libpango-1.0-0 libpangoft2-1.0-0 >/dev/null ) \
	    || echo "make: could not install chromium/poppler-utils; those tests will skip (and fail where CI is set)" >&2; \
	fi

# Two pytest workers (one per core), each taking whole test files (their module fixtures, such
# as the bundled study's screening, run once).
test: lint system-deps docs
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

BENCH_VENV := .venv-bench
BENCH_STAMP := $(BENCH_VENV)/.installed

# pyHarm-os (and its jax, notebook, ...) is a benchmark-only dependency: its own venv.
$(BENCH_STAMP): pyproject.toml
	$(PYTHON) -m venv $(BENCH_VENV)
	$(BENCH_VENV)/bin/python -m pip install --quiet --upgrade pip
	$(BENCH_VENV)/bin/python -m pip install --quiet -e . pyHarm-os
	touch $@

bench: $(STAMP) $(BENCH_STAMP)
	@for b in benchmarks/*.py; do \
		case $$b in *_pyharm.py) continue;; esac; \
		echo "== $$b"; $(BIN)/python $$b || exit 1; done
	@echo "== benchmarks/hb_pyharm.py"; $(BENCH_VENV)/bin/python benchmarks/hb_pyharm.py

clean:
	rm -rf $(VENV) $(BENCH_VENV) build dist src/*.egg-info .pytest_cache .ruff_cache
