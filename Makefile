# Two commands do all the set-up on a fresh machine:
#   make book   - build the Jupyter Book into _build/html (offline after first set-up)
#   make test   - lint, the whole test suite, and the browser check of the built book
# Both create .venv from environment.txt when it is missing. For a course,
#   make book-student - the same book without the exercises' solutions, in _build/student/html

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
MATHJAX := .cache/npm/node_modules/mathjax
NOTEBOOKS := $(wildcard notebooks/*.md)
# Appendix pages with code cells are notebooks too (their launch buttons open the .ipynb).
BOOK_NOTEBOOKS := $(shell grep -l '^kernelspec:' book/*.md 2>/dev/null)
BOOK_SOURCES := $(NOTEBOOKS) $(wildcard book/*) $(shell find lib -name '*.py' 2>/dev/null)

.PHONY: venv book book-student test lint notebooks bench clean chromium

venv: $(STAMP)

$(STAMP): environment.txt pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r environment.txt
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $@

# MathJax 3 from the npm registry, copied into the site at build time (never committed).
$(MATHJAX)/package.json:
	mkdir -p .cache/npm
	npm install --silent --no-audit --no-fund --prefix .cache/npm mathjax@3.2.2

_build/html/index.html: $(STAMP) $(MATHJAX)/package.json $(BOOK_SOURCES)
	rm -rf _build/html _build/.doctrees
	$(BIN)/jupytext --to ipynb $(NOTEBOOKS) $(BOOK_NOTEBOOKS)  # launch buttons open these
	$(BIN)/jupyter-book build . --config book/_config.yml --toc book/_toc.yml \
		-W -n --keep-going
	test -f $@

book: _build/html/index.html

# The student edition: book/_config.yml with sphinx-exercise's hide_solutions switched on,
# written beside the output so the two editions share every other setting.
STUDENT := _build/student
$(STUDENT)/html/index.html: $(STAMP) $(MATHJAX)/package.json $(BOOK_SOURCES)
	rm -rf $(STUDENT)
	$(BIN)/python -m indoorloc.teaching.student_book book/_config.yml $(STUDENT)/_config.yml
	$(BIN)/jupyter-book build . --config $(STUDENT)/_config.yml --toc book/_toc.yml \
		--path-output $(STUDENT) -W -n --keep-going
	mv $(STUDENT)/_build/html $(STUDENT)/html
	rm -rf $(STUDENT)/_build $(STUDENT)/html/_sources  # the theme still copies notebooks there
	test -f $@

book-student: $(STUDENT)/html/index.html

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# The browser check needs Chromium and its driver; install Debian's when missing.
chromium:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null || \
		{ SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		  $$SUDO apt-get update -qq && \
		  DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq chromium chromium-driver >/dev/null; }

test: lint book chromium
	INDOORLOC_REQUIRE_BOOK=1 $(BIN)/python -m pytest -n 2

notebooks: $(STAMP)
	$(BIN)/jupytext --to ipynb $(NOTEBOOKS) $(BOOK_NOTEBOOKS)

bench: $(STAMP)
	$(BIN)/indoorloc bench --json

clean:
	rm -rf _build .pytest_cache .ruff_cache notebooks/*.ipynb book/*.ipynb
