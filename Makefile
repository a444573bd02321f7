# geoswarm: `make demo` and `make test` set everything up on a fresh machine.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
GEOSWARM := $(VENV)/bin/geoswarm
DEMO := out/demo

.PHONY: demo test test-fast wheel-smoke lint typecheck typecheck-strict generated clean venv

$(VENV)/.installed: pyproject.toml setup.py
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev,sweep,maps]'
	$(PY) -m compileall -q codegen runtime  # an editable install's modules, compiled once (start-up)
	touch $@

venv: $(VENV)/.installed

# The main job: generate the sincos potential, build it (host, and Cortex-M4 under qemu when installed),
# verify it, simulate the swarm, run online-DMD control, write the paper's figures and run a small sweep.
demo: venv
	mkdir -p $(DEMO)
	$(GEOSWARM) generate 'sin(x/a) + cos(y/a)' --coords x,y --param a --default a=2 --name sincos --out $(DEMO)/sincos --force
	$(GEOSWARM) build $(DEMO)/sincos --target host --precision double
	$(GEOSWARM) build $(DEMO)/sincos --target host --precision float
	$(GEOSWARM) verify $(DEMO)/sincos
	$(GEOSWARM) simulate $(DEMO)/sincos --head=0,0,'cos(pi/18)','sin(pi/18)' --followers 100 --d 0.1 --ts 0.1 --T 10 --out $(DEMO)/run --force
	$(GEOSWARM) generate '(x**2+y**2)/a' --coords x,y --param a --default a=20 --name elliptic --out $(DEMO)/elliptic --force
	$(GEOSWARM) control $(DEMO)/elliptic --head=0,0,1,0 --followers 10 --d 0.1 --ts 0.1 --T 10 --noise 1e-4 --out $(DEMO)/control --force
	$(GEOSWARM) figures --out $(DEMO)/figures --force
	$(GEOSWARM) sweep examples/sweep_sincos.toml --out $(DEMO)/sweep --workers 2 --resume
	$(GEOSWARM) map $(DEMO)/sincos --region x=-4:4,y=-4:4 --followers 20 --d 0.1 --ts 0.1 --workers 2 --out $(DEMO)/map --force
	@if command -v arm-none-eabi-gcc >/dev/null && command -v qemu-system-arm >/dev/null; then \
	  $(GEOSWARM) build $(DEMO)/sincos --target cortex-m4 --precision float --run; \
	else echo "arm-none-eabi-gcc/qemu-system-arm not found: skipping the Cortex-M4 build (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)"; fi

# Lint, types and layering first (fast, and a wrong-way import fails here), then the test suite.
test: venv lint
	$(PY) -m pytest

# The suite without the tests marked slow (wheel, Cortex-M4 under qemu, real Dask clusters, the figures):
# under a minute on two cores, for the edit-test loop. `make test` still runs everything.
test-fast: venv
	$(PY) -m pytest -m "not slow"

# The wheel, every command: build the wheel, install it with [sweep,maps] into a fresh venv in a temporary
# folder outside the repo, and run each geoswarm command once from there (.ci/wheel; about 2 min). CI runs it
# after `make test`.
wheel-smoke: venv
	PYTHON=$(CURDIR)/$(PY) .ci/wheel

lint: venv
	$(VENV)/bin/lint-imports
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(MAKE) --no-print-directory typecheck

# mypy cannot follow setuptools' editable-install finder for the package-dir mapping (codegen/ is
# geoswarm.codegen), so it reads the sources through a tree of links laid out as the installed package.
typecheck: venv
	mkdir -p $(VENV)/typecheck/geoswarm
	ln -sfn $(CURDIR)/codegen $(VENV)/typecheck/geoswarm/codegen
	ln -sfn $(CURDIR)/runtime $(VENV)/typecheck/geoswarm/runtime
	cd $(VENV)/typecheck && $(CURDIR)/$(VENV)/bin/mypy --config-file $(CURDIR)/pyproject.toml \
	  -p geoswarm.codegen -p geoswarm.runtime

# Informational: how far runtime/ is from `mypy --strict` (the count, and the errors per file); never fails.
typecheck-strict: typecheck
	@cd $(VENV)/typecheck && $(CURDIR)/$(VENV)/bin/mypy --config-file $(CURDIR)/pyproject.toml --strict \
	  -p geoswarm.runtime > strict.txt 2>&1; \
	grep -o '^geoswarm/[^:]*' strict.txt | sort | uniq -c | sort -rn; tail -n 1 strict.txt

# The one update switch for the checked-in generated/ folders (docs/generated_folder.md).
generated: venv
	$(PY) -m geoswarm.codegen.golden generated

clean:
	rm -rf out build generated/*/build
