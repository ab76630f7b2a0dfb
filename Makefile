# The two set-up commands: `make run` and `make test`. Both create .venv/ when
# missing, install the pinned ROS 2 Jazzy wheels and build this ament_python
# package into the venv with colcon (so the venv is the ROS prefix:
# .venv/lib/gyro_loop/<executable>, .venv/share/gyro_loop/...).
VENV   := .venv
PY     := $(VENV)/bin/python
export AMENT_PREFIX_PATH := $(abspath $(VENV))
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export MPLBACKEND := Agg

.PHONY: run test test-fast lint install bench clean

$(VENV)/.requirements: requirements.txt
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	@touch $@

# The installed copy is removed first, so a module moved or deleted in the tree cannot linger there;
# it is rebuilt only when a file of the package changed, and its kernels are compiled once into the
# venv's numba cache (gyro_sim.loop.warmup, run outside the tree so that it imports the installed copy).
SOURCES := setup.py setup.cfg package.xml docs/datasheet.json $(shell find gyro_sim gyro_controller gyro_estimator config resource -type f -not -path '*/__pycache__/*')

install: $(VENV)/.installed

$(VENV)/.installed: $(VENV)/.requirements $(SOURCES)
	@rm -rf $(VENV)/colcon-build $(addprefix $(shell $(PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/,gyro_sim gyro_controller gyro_estimator gyro_loop-numba)
	@$(VENV)/bin/colcon --log-base $(VENV)/colcon-log build --paths . --merge-install \
	  --install-base $(VENV) --build-base $(VENV)/colcon-build \
	  --event-handlers console_direct- console_start_end- >/dev/null
	@cd $(VENV) && bin/python -m gyro_sim.loop.warmup
	@touch $@

run: install
	$(VENV)/lib/gyro_loop/gyro_reproduce --out out $(ARGS)

# -P: the tests import the installed copy (as the node processes they start do), whose kernels the
# install compiled; the tree's copy would compile them again (tens of seconds on a clean clone).
test: install
	$(PY) -P -m pytest $(PYTEST_ARGS)

# The tests that start no DDS participant and take under 4 s alone: the math, the tools, the bags.
test-fast: install
	$(PY) -P -m pytest -m "not ros and not slow" $(PYTEST_ARGS)

# ruff (rules in pyproject.toml) over everything, mypy --strict over the three packages.
lint: $(VENV)/.requirements
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy

bench: install
	$(PY) bench/loop.py
	$(PY) bench/estimator.py
	$(PY) bench/targets.py --long

clean:
	rm -rf $(VENV) build install log out
