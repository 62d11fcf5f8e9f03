# Every target does its own set-up: a fresh machine needs only Python 3.11 and make.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install demo stored test lint docs bench bench-busy soak pg-server clean chromium

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

# `make demo` needs the package alone, not the test and lint tools: a fresh clone is set up in
# a third of the time. Where the full set-up was done, that one is used.
DEMO_STAMP := $(VENV)/.installed-demo
$(DEMO_STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e .
	touch $(DEMO_STAMP)

DEMO_SETUP := $(if $(wildcard $(STAMP)),$(STAMP),$(DEMO_STAMP))

demo: $(DEMO_SETUP)
	$(VENV)/bin/gluedose reproduce --out gluedose-report

# The long sections of the report computed anew (`gluedose reproduce --full`) and stored in the
# package (src/gluedose/experiments/stored/reproduce.json) with their date, commit and code hash.
stored: $(DEMO_SETUP)
	$(VENV)/bin/gluedose reproduce --full --out gluedose-report-full
	$(VENV)/bin/gluedose reproduce --store-from gluedose-report-full

# The HMI's browser tests drive Debian's chromium (Playwright's own browser download cannot work
# here); installed once with apt-get, skipped when a chromium is already on the PATH.
chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "installing Debian's chromium for the HMI browser tests"; \
	  apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q \
	    --no-install-recommends chromium fonts-dejavu-core; }

# The historian's PostgreSQL tests start throwaway clusters of Debian's server: install it where
# it is missing (as root; no default cluster is created, nothing is left running).
pg-server:
	@ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || { \
	  mkdir -p /etc/postgresql-common && \
	  { [ -e /etc/postgresql-common/createcluster.conf ] || \
	    echo "create_main_cluster = false" > /etc/postgresql-common/createcluster.conf; } && \
	  apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q -o Dpkg::Options::=--force-confold postgresql; }

test: $(STAMP) chromium pg-server
	HYPOTHESIS_PROFILE=ci $(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks scripts
	$(VENV)/bin/mypy

# The documentation site (docs/ and the docstrings) into site/; --strict: any warning fails.
# The generated tables and figures come from the code first (scripts/docs_figures.py).
docs: $(STAMP)
	$(PY) scripts/docs_figures.py
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir site

bench: $(STAMP) chromium pg-server
	$(PY) -m pytest benchmarks --benchmark-only -q

# The busy-machine targets of the runtime (two CPU hogs beside it, both protocols, freezes,
# eight faults, memory of a 2 h lockstep run); about 30 min; results in benchmarks/results/.
bench-busy: $(STAMP)
	$(PY) benchmarks/busy_machine.py

# 24 h of plant time in lockstep at 10 ms with a fault every few minutes, both stores, then the
# historian's size and read-time benchmarks (a simulated year) and the PostgreSQL outage; long
# (about two hours on 2 cores): outside `make test`. Figures go to gluedose-soak/.
soak: $(STAMP) pg-server
	$(PY) benchmarks/historian_soak.py --out gluedose-soak
	$(PY) benchmarks/historian_size.py --out gluedose-soak
	$(PY) benchmarks/historian_outage.py --out gluedose-soak

clean:
	rm -rf $(VENV) gluedose-report gluedose-report-full .pytest_cache site docs/generated
