# Build and test mixed_coord in a plain virtual environment, ROS 2 Jazzy
# from PyPI wheels (no system ROS, no colcon):
#
#   make          same as `make venv`
#   make venv     .venv with the ROS wheels, mixed_coord (editable, [test])
#                 and the mixed_coord_msgs interfaces built into it (and
#                 tf2_msgs/TFMessage, which the wheels lack)
#   make lint     ruff check and ruff format --check (the rules are in pyproject.toml)
#   make test     lint, then run the test suite in that venv
#   make run      run the paper study (196 runs) into study-paper/ and print the claims
#   make clean    remove build outputs (msg build tree, caches)
#   make distclean  clean, and remove .venv too
#
# Needs Python >= 3.11 with its headers (python3-dev), make, and a C and C++
# compiler: the compiler is assumed, not installed. cmake is taken from PATH
# when it is new enough (>= 3.22), otherwise the `cmake` wheel from PyPI is
# installed into the venv, so nothing has to be installed by hand. The msg
# build uses CMake's Makefile generator (no ninja needed).
#
# Steps are tracked with stamp files inside .venv, so `make` is incremental:
# the Python step reruns when requirements-ros.txt, setup.py, setup.cfg or
# pyproject.toml change, the msg build when a .msg file, a msg package's
# CMakeLists.txt / package.xml or scripts/build_msgs.sh change. Removing
# .venv removes the stamps with it.

PYTHON ?= python3
VENV ?= .venv
PYTEST_ARGS ?=
# pytest-xdist workers of `make test` (0: one process); files are handed out whole, the ROS graph ones first
PYTEST_JOBS ?= 2

VENV_PY := $(VENV)/bin/python3
PIP := $(VENV_PY) -m pip
CMAKE_MIN := 3.22

# the interface packages scripts/build_msgs.sh builds (tf2_msgs only where no ROS install provides it)
MSG_PKGS := msg_defs/mixed_coord_msgs msg_defs/tf2_msgs
MSG_SRCS := $(foreach p,$(MSG_PKGS),$(wildcard $(p)/msg/*.msg) $(p)/CMakeLists.txt $(p)/package.xml)

STAMP_CREATED := $(VENV)/pyvenv.cfg
STAMP_PY := $(VENV)/.stamp-python
STAMP_CMAKE := $(VENV)/.stamp-cmake
STAMP_MSGS := $(VENV)/.stamp-msgs

.PHONY: all venv lint test run clean distclean
.DELETE_ON_ERROR:

all: venv

venv: $(STAMP_MSGS)

$(STAMP_CREATED):
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' \
	  || { echo "error: $(PYTHON) is older than Python 3.11 (set PYTHON=...)" >&2; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade pip

$(STAMP_PY): $(STAMP_CREATED) requirements-ros.txt setup.py setup.cfg pyproject.toml
	$(PIP) install -r requirements-ros.txt
	$(PIP) install -e '.[test]'
	@test -x $(VENV)/bin/mixed-coord \
	  || { echo "error: pip did not put the mixed-coord script into $(VENV)/bin (see setup.cfg)" >&2; exit 1; }
	touch $@

# cmake from PATH if it is new enough, else the PyPI wheel into the venv
# (its bin/ comes first on PATH in scripts/build_msgs.sh). After the Python
# step, so that two pip runs never share the venv under `make -j`.
$(STAMP_CMAKE): $(STAMP_PY)
	@if PATH="$(abspath $(VENV))/bin:$$PATH" cmake --version 2>/dev/null \
	    | $(VENV_PY) -c 'import re, sys; m = re.search(r"version (\d+)\.(\d+)", sys.stdin.read()); sys.exit(not m or tuple(map(int, m.groups())) < tuple(map(int, "$(CMAKE_MIN)".split("."))))'; then \
	  echo "using cmake: $$(PATH="$(abspath $(VENV))/bin:$$PATH" command -v cmake)"; \
	else \
	  echo "cmake >= $(CMAKE_MIN) not found: installing the cmake wheel into $(VENV)"; \
	  $(PIP) install 'cmake>=$(CMAKE_MIN)'; \
	fi
	touch $@

$(STAMP_MSGS): $(STAMP_PY) $(STAMP_CMAKE) $(MSG_SRCS) scripts/build_msgs.sh
	bash scripts/build_msgs.sh $(VENV)
	touch $@

# ruff comes with the [test] extra; it reads its configuration from pyproject.toml
lint: venv
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

test: venv lint
	$(VENV_PY) -m pytest -n $(PYTEST_JOBS) --dist loadfile --no-loadscope-reorder $(PYTEST_ARGS)

run: venv
	$(VENV)/bin/mixed-coord study paper --out study-paper --jobs 2

clean:
	rm -rf msg_defs/build build .pytest_cache .hypothesis .ruff_cache *.egg-info
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +
	rm -f $(STAMP_MSGS)

distclean: clean
	rm -rf $(VENV)
