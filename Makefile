# Every target sets up what it needs: a venv in .venv with the pinned tools, then the package
# (its C extension compiled from generated/) installed in development mode.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
DEPS_STAMP := $(VENV)/.deps-stamp
INSTALL_STAMP := $(VENV)/.install-stamp
NATIVE_SOURCES := $(wildcard generated/*/model.c generated/*/model.h) \
	pendulum/_csrc/simulate.c pendulum/_csrc/simulate.h pendulum/_csrc/simulate_block.h pendulum/_csrc/simulate_general.h pendulum/_csrc/simulate_lanes.h \
	pendulum/_csrc/vector_math.h pendulum/_csrc/isa_dispatch.h \
	pendulum/_build_native.py setup.py pyproject.toml

.PHONY: derive check-derive test test-slow run bench lint docs clean

# The build tools; every other requirement and pin is in pyproject.toml ([dev] extra).
$(DEPS_STAMP):
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "setuptools>=77" "cffi>=1.16" wheel
	touch $@

# Rebuilt whenever the generated C, the driver or the requirements change, so that
# `make derive` takes effect.
$(INSTALL_STAMP): $(DEPS_STAMP) $(NATIVE_SOURCES)
	$(PY) -m pip install --quiet --no-build-isolation -e ".[dev]"
	touch $@

derive: $(INSTALL_STAMP)
	$(PY) -m derive --out generated
	$(MAKE) --no-print-directory $(INSTALL_STAMP)

# A derive of every model takes ~80 s: the check is redone only when what it reads has changed,
# so that a warm `make test` starts at once. The stamp holds a digest of every file of derive/ and
# generated/ (names and contents: a deleted file counts) and of the install's time.
CHECK_STAMP := $(VENV)/.check-derive-stamp
CHECK_DIGEST = { find derive generated -type f -not -path '*__pycache__*' -print0 | sort -z | xargs -0 sha256sum; \
	stat -c %Y $(INSTALL_STAMP); } | sha256sum

check-derive: $(INSTALL_STAMP)
	@digest="$$($(CHECK_DIGEST))"; \
	if [ "$$digest" = "$$(cat $(CHECK_STAMP) 2>/dev/null)" ]; then \
		echo "check-derive: derive/ and generated/ unchanged since the last check"; \
	else \
		rm -f $(CHECK_STAMP) && $(PY) -m derive --check --out generated && echo "$$digest" > $(CHECK_STAMP); \
	fi

# The quick loop: every test but those marked slow, on every core (pytest-xdist; --dist loadscope
# keeps a module on one worker, so that its module fixtures are built once). `make test-slow` runs
# the rest (the sdist and wheel, derive determinism across hash seeds, ...); CI (.ci/run) runs both.
# TEST_WORKERS=0 runs in this process (a debugger, -x ordering).
TEST_WORKERS ?= auto
PYTEST_PARALLEL = $(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadscope

test: check-derive $(INSTALL_STAMP)
	$(PYTEST_PARALLEL) -m "not slow"

test-slow: check-derive $(INSTALL_STAMP)
	$(PYTEST_PARALLEL) -m slow

run: $(INSTALL_STAMP)
	$(VENV)/bin/pendulum reproduce --out out

# make bench BENCH_ARGS="--only points": the point API alone; --quick: smaller N
BENCH_ARGS ?=
bench: $(INSTALL_STAMP)
	$(PY) bench/run.py $(BENCH_ARGS)

# mypy reads the generated modules at the path a wheel has them (pyproject.toml: mypy_path)
TYPING := $(VENV)/typing/pendulum/_generated

lint: $(INSTALL_STAMP)
	$(VENV)/bin/ruff check derive pendulum tests bench docs
	$(VENV)/bin/ruff format --check derive pendulum tests bench docs
	rm -rf $(TYPING) && mkdir -p $(TYPING) && cp generated/pendulum/*.py $(TYPING)/
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports --no-cache

# The site, from the README, the derived equations, the notebooks and the docstrings
# (mkdocs.yml, docs/hooks/pages.py), into site/; --strict: a broken link or reference fails.
# The [docs] extra's requirements are installed beside the package, which is not rebuilt for them.
DOCS_STAMP := $(VENV)/.docs-stamp
$(DOCS_STAMP): $(INSTALL_STAMP) pyproject.toml
	$(PY) -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['optional-dependencies']['docs']))" > $(VENV)/docs-requirements.txt
	$(PY) -m pip install --quiet -r $(VENV)/docs-requirements.txt
	touch $@

docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict

clean:
	rm -rf $(VENV) build *.egg-info pendulum/_native*.so out site
