# geoswarm: `make demo` and `make test` set everything up on a fresh machine.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
GEOSWARM := $(VENV)/bin/geoswarm
DEMO := out/demo

.PHONY: demo test generated clean venv

$(VENV)/.installed: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $@

venv: $(VENV)/.installed

# The main job: generate the sincos potential, build it (host, and Cortex-M4 under qemu when installed),
# verify it, simulate the swarm, run online-DMD control and write the paper's figures.
demo: venv
	mkdir -p $(DEMO)
	$(GEOSWARM) generate 'sin(x/a) + cos(y/a)' --coords x,y --param a --default a=2 --name sincos --out $(DEMO)/sincos --force
	$(GEOSWARM) build $(DEMO)/sincos --target host --precision double
	$(GEOSWARM) build $(DEMO)/sincos --target host --precision float
	$(GEOSWARM) verify $(DEMO)/sincos
	$(GEOSWARM) simulate $(DEMO)/sincos --head=0,0,'cos(pi/18)','sin(pi/18)' --followers 100 --d 0.1 --ts 0.1 --T 10 --out $(DEMO)/run
	$(GEOSWARM) generate '(x**2+y**2)/a' --coords x,y --param a --default a=20 --name elliptic --out $(DEMO)/elliptic --force
	$(GEOSWARM) control $(DEMO)/elliptic --head=0,0,1,0 --followers 10 --d 0.1 --ts 0.1 --T 10 --noise 1e-4 --out $(DEMO)/control
	$(GEOSWARM) figures --out $(DEMO)/figures
	@if command -v arm-none-eabi-gcc >/dev/null && command -v qemu-system-arm >/dev/null; then \
	  $(GEOSWARM) build $(DEMO)/sincos --target cortex-m4 --precision float --run; \
	else echo "arm-none-eabi-gcc/qemu-system-arm not found: skipping the Cortex-M4 build (apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm)"; fi

test: venv
	$(PY) -m pytest

# The one update switch for the checked-in generated/ folders (DESIGN §6.4).
generated: venv
	$(PY) -m geoswarm.runtime.regenerate generated

clean:
	rm -rf out build generated/*/build
