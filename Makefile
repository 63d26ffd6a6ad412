# synchro_ros developer entry points (GNU make).
#   make demo   a shift on the live graph (twin + synchro_shift), recorded; prints the report
#   make test   the whole test suite (what CI runs through .ci/run)
#   make lint   the ament lint tests only
#   make run    the digital-twin node
#   make clean  remove build products (keeps the venv; `make distclean` removes it too)

VENV ?= .venv
PYTHON ?= python3
BIN := $(VENV)/bin
# Test isolation: loopback discovery only, and a domain id per run. Domain ids 1..100
# stay inside FastDDS's default port range; override with `make test ROS_DOMAIN_ID=7`.
ifndef ROS_DOMAIN_ID
ROS_DOMAIN_ID := $(shell echo $$(( $$$$ % 100 + 1 )))
endif
PYTEST_ARGS ?=
PYTEST_TIMEOUT ?= 300

TEST_ENV := AMENT_PREFIX_PATH=$(abspath $(VENV)) \
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST \
	ROS_DOMAIN_ID=$(ROS_DOMAIN_ID)

DEPS_STAMP := $(VENV)/.synchro_deps.stamp
WARM_UP := from synchro_ros.model.simulate import warm_up; warm_up()
INSTALL_STAMP := $(VENV)/.synchro_install.stamp
PACKAGE_SOURCES := $(shell find synchro_ros config foxglove resource launch -type f \
	\( -name '*.py' -o -name '*.yaml' -o -name '*.json' -o -path 'resource/*' \) \
	-not -path '*/__pycache__/*' 2>/dev/null)

# The one line to change when the demo changes.
DEMO_CMD ?= $(TEST_ENV) $(BIN)/python -m synchro_ros.ros.demo

.PHONY: all install demo run test lint clean distclean

all: install

install: $(INSTALL_STAMP)

# Serialise pip runs when several checkouts' make share one venv at the same time.
LOCK := $(shell command -v flock >/dev/null 2>&1 && echo flock $(VENV)/.pip.lock)

# Without ensurepip (Debian/Ubuntu without python3-venv): try virtualenv.
$(BIN)/python:
	$(PYTHON) -m venv $(VENV) || { \
	  echo "make: '$(PYTHON) -m venv' failed (no ensurepip?), trying virtualenv" >&2; \
	  rm -rf $(VENV); $(PYTHON) -m virtualenv $(VENV); } || { \
	  rm -rf $(VENV); \
	  echo "make: cannot create $(VENV): install python3-venv (or virtualenv)" >&2; \
	  exit 1; }

# Third-party requirements: only when the requirements files change.
$(DEPS_STAMP): requirements.txt requirements-dev.txt | $(BIN)/python
	$(LOCK) $(BIN)/python -m pip install --disable-pip-version-check --upgrade pip
	$(LOCK) $(BIN)/python -m pip install --disable-pip-version-check -r requirements-dev.txt
	touch $@

# The package itself, non-editable so data_files (package.xml, ament marker, config)
# are installed: only when its sources change.
$(INSTALL_STAMP): $(DEPS_STAMP) setup.py setup.cfg package.xml $(PACKAGE_SOURCES)
	$(LOCK) $(BIN)/python -m pip install --disable-pip-version-check --no-deps \
	  --no-build-isolation --force-reinstall .
	@# setuptools leaves these in the tree; a stale build/lib would leak deleted modules
	@# into the next wheel. (A colcon build/ keeps its build/<package>/ directories.)
	rm -rf build/lib build/bdist.* *.egg-info; rmdir build 2>/dev/null || true
	@# Compile the model kernel into numba's on-disk cache, for the source tree (tests,
	@# demo) and the installed copy (console scripts), about 30 s each the first time.
	$(BIN)/python -c "$(WARM_UP)" & pid=$$!; (cd / && $(abspath $(BIN))/python -c \
	  "$(WARM_UP)") && wait $$pid
	touch $@

demo: $(INSTALL_STAMP)
	$(DEMO_CMD)

run: $(INSTALL_STAMP)
	$(BIN)/synchro_twin

test: $(INSTALL_STAMP)
	$(TEST_ENV) $(BIN)/python -m pytest test -q -ra --timeout=$(PYTEST_TIMEOUT) \
	  $(PYTEST_ARGS)

lint: $(INSTALL_STAMP)
	$(TEST_ENV) $(BIN)/python -m pytest test -q -ra --timeout=$(PYTEST_TIMEOUT) \
	  -m 'flake8 or pep257 or linter' $(PYTEST_ARGS)

clean:
	rm -rf build install log *.egg-info .pytest_cache $(INSTALL_STAMP)
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune \
	  -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
