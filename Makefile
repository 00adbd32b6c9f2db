# drake-push: `make demo` and `make test` each set up a fresh machine and run.
# Everything is installed into a virtual environment in the checkout (.venv), so it works with
# Debian's own (PEP 668 "externally managed") python3 as well as a pyenv / conda / Docker Python.
PYTHON ?= python3
VENV ?= .venv
VPY = $(VENV)/bin/python
PIP = $(VPY) -m pip
APT_PACKAGES = libegl1 libegl-mesa0 libusb-1.0-0 libtcmalloc-minimal4
# The slow tests also open a Meshcat replay in a real (headless) browser.
FULL_APT_PACKAGES = chromium
export MPLBACKEND = Agg

.PHONY: setup demo test test-full bench system-deps venv

system-deps:
	@missing=""; for p in $(APT_PACKAGES) $(EXTRA_APT_PACKAGES); do \
	  dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	$(PYTHON) -c "import ensurepip, venv" >/dev/null 2>&1 || missing="$$missing python3-venv"; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

$(VPY): | system-deps
	$(PYTHON) -m venv $(VENV)

venv: system-deps $(VPY)

setup: venv
	$(PIP) install -q -c constraints.txt -e ".[test,ray]"

demo: setup
	$(VENV)/bin/drake-push demo

test: setup
	$(VPY) -m pytest -q

test-full:
	$(MAKE) setup EXTRA_APT_PACKAGES="$(FULL_APT_PACKAGES)"
	$(VPY) -m pytest -q -m "slow or not slow"

bench: setup
	$(VPY) benchmarks/bench_closed_loop.py
	$(VPY) benchmarks/bench_descriptor.py
	$(VPY) benchmarks/bench_sensors.py
	$(VPY) benchmarks/bench_campaign.py
