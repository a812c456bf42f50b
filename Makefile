# jaxnav: two commands on a fresh machine, `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-$(shell cat pyproject.toml | cksum | cut -d' ' -f1)
OUT    ?= out

.PHONY: install demo test bench lint clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev,bench,ray]'
	@rm -f $(VENV)/.installed-*
	@touch $@

demo: install
	$(VENV)/bin/jaxnav demo --out $(OUT)

test: install
	$(PY) -m pytest -q -n 2 --dist loadfile

bench: install
	$(VENV)/bin/jaxnav bench astar --json
	$(VENV)/bin/jaxnav bench dwa --json

lint: install
	$(VENV)/bin/ruff check jaxnav tests experiments

clean:
	rm -rf $(OUT) .pytest_cache
