# drake-push: `make demo` and `make test` each set up a fresh machine and run.
PYTHON ?= python3
PIP = $(PYTHON) -m pip
APT_PACKAGES = libegl1 libegl-mesa0 libusb-1.0-0
export MPLBACKEND = Agg

.PHONY: setup demo test test-full bench system-deps

system-deps:
	@missing=""; for p in $(APT_PACKAGES); do \
	  dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

setup: system-deps
	$(PIP) install -q -c constraints.txt -e ".[test,ray]"

demo: setup
	drake-push demo

test: setup
	$(PYTHON) -m pytest -q

test-full: setup
	$(PYTHON) -m pytest -q -m "slow or not slow"

bench: setup
	$(PYTHON) benchmarks/bench_closed_loop.py
	$(PYTHON) benchmarks/bench_descriptor.py
	$(PYTHON) benchmarks/bench_sensors.py
	$(PYTHON) benchmarks/bench_campaign.py
